"""Feature schema and encoding: named dataset arrays in, one input matrix out.

Training code reads data only through :func:`gather`, so it works on a
``forcealign.data.Dataset`` (anything with ``arrays(names, only_ok=True)``) and on
a plain mapping of arrays alike.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np
from pydantic import BaseModel, ConfigDict

from forcealign.learn.errors import SchemaMismatchError
from forcealign.scenario import SCAN_COLUMNS, SCAN_DIRECTIONS


class FeatureSpec(BaseModel):
    """One named array per sample: ``width`` columns with their names and units."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    width: int
    columns: tuple[str, ...]
    units: tuple[str, ...]


def _spec(name: str, columns: Sequence[str], units: Sequence[str]) -> FeatureSpec:
    return FeatureSpec(name=name, width=len(columns), columns=tuple(columns), units=tuple(units))


# The arrays a probe records (control.record.ProbeResult), with their units.
FEATURES: dict[str, FeatureSpec] = {
    spec.name: spec
    for spec in (
        _spec("wrench", ["fx", "fy", "fz", "tx", "ty", "tz"], ["N"] * 3 + ["N m"] * 3),
        _spec("q", [f"q{i}" for i in range(1, 8)], ["rad"] * 7),
        _spec("tip_position", ["x", "y", "z"], ["m"] * 3),
        _spec("tip_quaternion", ["w", "x", "y", "z"], ["1"] * 4),
        _spec("screw_pose", ["x", "y", "theta"], ["m", "m", "rad"]),
        _spec("estimated_pose", ["x", "y", "theta"], ["m", "m", "rad"]),
        _spec("misalignment", ["dx", "dy", "dtheta"], ["m", "m", "rad"]),
        _spec("misalignment_E", ["dx_E", "dy_E", "dtheta"], ["m", "m", "rad"]),
        _spec("scan", SCAN_COLUMNS, ["m"] + ["m", "m", "N"] * SCAN_DIRECTIONS),
    )
}
# What a model can be trained to predict: the misalignment in W (the paper's) or in
# the estimate's frame E, the frame a scan reads the head in.
Target = Literal["misalignment", "misalignment_E"]  # in W (the paper's), or in the estimate's frame E
TARGETS: tuple[Target, ...] = get_args(Target)


@runtime_checkable
class SupportsArrays(Protocol):
    """What training needs from a dataset (``forcealign.data.Dataset`` satisfies it)."""

    def arrays(self, names: list[str], only_ok: bool = True) -> dict[str, np.ndarray]: ...


FeatureSource = SupportsArrays | Mapping[str, Any]


def gather(source: FeatureSource, names: Sequence[str]) -> tuple[dict[str, np.ndarray], int]:
    """The named arrays as float64 (N, width), rows with any non-finite value dropped.

    Returns the arrays and how many rows were dropped. A dataset already drops
    failed probes (``only_ok``); the finiteness filter is for plain mappings,
    where a failed probe is a row of NaN.
    """
    raw = source.arrays(list(names), only_ok=True) if isinstance(source, SupportsArrays) else source
    differences = []
    arrays: dict[str, np.ndarray] = {}
    for name in names:
        if name not in raw:
            differences.append(f"{name}: missing")
            continue
        array = np.asarray(raw[name], dtype=np.float64)
        width = FEATURES[name].width
        if array.ndim != 2 or array.shape[1] != width:
            differences.append(f"{name}: shape {array.shape}, expected (N, {width})")
            continue
        arrays[name] = array
    if not differences and len({a.shape[0] for a in arrays.values()}) > 1:
        differences.append("row counts differ: " + ", ".join(f"{n} {a.shape[0]}" for n, a in arrays.items()))
    if differences:
        raise SchemaMismatchError(differences, context="dataset arrays")
    finite_by_name = {name: np.isfinite(a).all(axis=1) for name, a in arrays.items()}
    finite = np.logical_and.reduce(list(finite_by_name.values()))
    if len(finite) and not finite.any():
        empty = [name for name, ok in finite_by_name.items() if not ok.any()]
        hint = " (a scan is recorded only when the probe protocol sets probe.scan)" if "scan" in empty else ""
        raise SchemaMismatchError([f"{name}: no finite row in {len(finite)}{hint}" for name in empty], context="dataset arrays")
    return {name: a[finite] for name, a in arrays.items()}, int((~finite).sum())


def mean_quaternion(quaternions: np.ndarray) -> np.ndarray:
    """Sign-invariant mean: principal eigenvector of sum(q q^T) (Markley et al. 2007)."""
    _, vectors = np.linalg.eigh(quaternions.T @ quaternions)
    mean = vectors[:, -1]
    return mean if mean[np.argmax(np.abs(mean))] > 0 else -mean


def tool_yaw(quaternions: np.ndarray) -> np.ndarray:
    """Heading of the tool frame's x axis in the world xy plane, from wxyz quaternions."""
    w, x, y, z = (quaternions[..., k] for k in range(4))
    return np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


@dataclass(frozen=True)
class InputEncoder:
    """Raw named arrays -> the network's input columns, in a fixed order.

    ``reference_quaternion`` is fitted on the training split (quaternion
    encoding only) and travels with the model.
    """

    inputs: tuple[str, ...]
    orientation_encoding: str
    reference_quaternion: tuple[float, float, float, float] | None = None

    @classmethod
    def fit(cls, inputs: Sequence[str], orientation_encoding: str, arrays: Mapping[str, np.ndarray]) -> InputEncoder:
        reference = None
        if "tip_quaternion" in inputs and orientation_encoding == "quaternion":
            w, x, y, z = (float(v) for v in mean_quaternion(arrays["tip_quaternion"]))
            reference = (w, x, y, z)
        return cls(tuple(inputs), orientation_encoding, reference)

    @property
    def specs(self) -> list[FeatureSpec]:
        """The raw arrays this encoder consumes."""
        return [FEATURES[name] for name in self.inputs]

    @property
    def columns(self) -> list[str]:
        """Names of the encoded columns, e.g. ``wrench.fx`` or ``tip_quaternion.yaw``."""
        names = []
        for spec in self.specs:
            if spec.name == "tip_quaternion" and self.orientation_encoding != "quaternion":
                encoded = ["yaw"] if self.orientation_encoding == "yaw" else ["sin_yaw", "cos_yaw"]
            else:
                encoded = list(spec.columns)
            names += [f"{spec.name}.{c}" for c in encoded]
        return names

    def check(self, features: Mapping[str, Any]) -> None:
        """Raise :class:`SchemaMismatchError` unless every input is present with its width."""
        differences = []
        for spec in self.specs:
            if spec.name not in features:
                differences.append(f"{spec.name}: missing")
                continue
            width = np.shape(features[spec.name])[-1:] or (1,)
            if width[0] != spec.width:
                columns = ", ".join(spec.columns)
                differences.append(f"{spec.name}: width {width[0]}, model expects {spec.width} ({columns})")
        if differences:
            raise SchemaMismatchError(differences)

    def encode(self, features: Mapping[str, Any]) -> np.ndarray:
        """(..., width) arrays -> (..., n_columns) float64; one sample or a batch."""
        self.check(features)
        parts = []
        for name in self.inputs:
            value = np.asarray(features[name], dtype=np.float64)
            if name == "tip_quaternion":
                value = self._orientation(value)
            parts.append(value)
        return np.concatenate(parts, axis=-1)

    def _orientation(self, quaternions: np.ndarray) -> np.ndarray:
        if self.orientation_encoding == "quaternion":
            reference = np.asarray(self.reference_quaternion)
            return quaternions * np.where(quaternions @ reference < 0.0, -1.0, 1.0)[..., None]
        yaw = tool_yaw(quaternions)[..., None]
        return yaw if self.orientation_encoding == "yaw" else np.concatenate([np.sin(yaw), np.cos(yaw)], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {
            "inputs": list(self.inputs),
            "orientation_encoding": self.orientation_encoding,
            "reference_quaternion": None if self.reference_quaternion is None else list(self.reference_quaternion),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> InputEncoder:
        reference = data["reference_quaternion"]
        return cls(tuple(data["inputs"]), data["orientation_encoding"], None if reference is None else tuple(reference))
