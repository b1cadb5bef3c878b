"""Typed dataset specs: which screw poses, which misalignments, how they are sampled.

All values are SI (m, rad). Screw-pose ranges are offsets from the scenario's nominal
screw pose (``scene.screw_pose``) in the world frame W; misalignment ranges are the
pose estimate's error in W (estimate = true + (dx, dy, dtheta)), as in
:mod:`forcealign.sim.episode`. The defaults are the paper's (section III-A): a
10 cm x 10 cm screw envelope, +-15 mm and +-30 deg misalignments.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import ClassVar, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

from forcealign.data.errors import SpecError
from forcealign.overrides import read_mapping
from forcealign.scenario import ScenarioConfig, load_scenario

# The paper's screw envelope is 10 cm x 10 cm around the nominal pose.
ENVELOPE_HALF_WIDTH = 0.05
# A hexagon repeats every 60 deg: +-60 deg already covers every relative angle twice.
ANGLE_LIMIT = math.pi / 3
# Beyond 5 cm the bit misses a 14.3 mm head by several head widths; nothing to learn there.
MISALIGNMENT_LIMIT = 0.05
MAX_COUNT = 1000

Counts = tuple[int, int, int]
Range = tuple[float, float]


class StrictModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def check_range(name: str, value: Range, limit: float, unit: str) -> Range:
    low, high = value
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"{name} = {value} must be finite")
    if low > high:
        raise ValueError(f"{name} = {value}: low must not exceed high")
    if low < -limit or high > limit:
        raise ValueError(f"{name} = {value} must lie within [{-limit:.6g}, {limit:.6g}] {unit}")
    return value


class RangedModel(StrictModel):
    """A model whose (low, high) fields are bounded: ``_range_limits`` maps each such
    field to its (limit, unit), and errors name it as ``<_section>.<field>``."""

    _section: ClassVar[str] = ""
    _range_limits: ClassVar[dict[str, tuple[float, str]]] = {}

    @field_validator("*")
    @classmethod
    def _bounded_ranges(cls, value, info: ValidationInfo):
        bound = cls._range_limits.get(info.field_name or "")
        return value if bound is None else check_range(f"{cls._section}.{info.field_name}", value, *bound)


def _check_counts(value: Counts) -> Counts:
    if any(n < 1 or n > MAX_COUNT for n in value):
        raise ValueError(f"counts = {value}: each count must be an integer in [1, {MAX_COUNT}]")
    return value


class PoseSetSpec(RangedModel):
    """True screw poses. ``kind`` says which axes vary: none, x-y, or x-y-theta."""

    _section = "screw_poses"
    _range_limits = {
        "x_range": (ENVELOPE_HALF_WIDTH, "m"),
        "y_range": (ENVELOPE_HALF_WIDTH, "m"),
        "theta_range": (ANGLE_LIMIT, "rad"),
    }

    kind: Literal["fixed", "xy", "xyt"] = "fixed"
    counts: Counts = Field((1, 1, 1), description="x, y, theta: grid points per axis, or their product for random")
    x_range: Range = Field((-ENVELOPE_HALF_WIDTH, ENVELOPE_HALF_WIDTH), description="m, offset from scene.screw_pose")
    y_range: Range = Field((-ENVELOPE_HALF_WIDTH, ENVELOPE_HALF_WIDTH), description="m, offset from scene.screw_pose")
    theta_range: Range = Field((-math.pi / 6, math.pi / 6), description="rad, offset from scene.screw_pose")

    @field_validator("counts")
    @classmethod
    def _counts_in_range(cls, value: Counts) -> Counts:
        return _check_counts(value)

    @model_validator(mode="after")
    def _counts_match_kind(self) -> PoseSetSpec:
        varied = {"fixed": (), "xy": (0, 1), "xyt": (0, 1, 2)}[self.kind]
        for axis, name in enumerate(("x", "y", "theta")):
            if axis not in varied and self.counts[axis] != 1:
                raise ValueError(
                    f"screw_poses.counts = {self.counts}: kind {self.kind!r} keeps the screw {name} fixed, "
                    f"so its count must be 1"
                )
        return self

    @property
    def varied_axes(self) -> tuple[bool, bool, bool]:
        return {"fixed": (False,) * 3, "xy": (True, True, False), "xyt": (True,) * 3}[self.kind]

    @property
    def ranges(self) -> tuple[Range, Range, Range]:
        return (self.x_range, self.y_range, self.theta_range)


class MisalignmentSetSpec(RangedModel):
    """Errors of the pose estimate, in W: estimate = true + (dx, dy, dtheta)."""

    _section = "misalignments"
    _range_limits = {
        "dx_range": (MISALIGNMENT_LIMIT, "m"),
        "dy_range": (MISALIGNMENT_LIMIT, "m"),
        "dtheta_range": (ANGLE_LIMIT, "rad"),
    }

    counts: Counts = Field((1, 1, 1), description="dx, dy, dtheta: grid points per axis, or their product for random")
    dx_range: Range = Field((-0.015, 0.015), description="m")
    dy_range: Range = Field((-0.015, 0.015), description="m")
    dtheta_range: Range = Field((-math.pi / 6, math.pi / 6), description="rad")

    @field_validator("counts")
    @classmethod
    def _counts_in_range(cls, value: Counts) -> Counts:
        return _check_counts(value)

    @property
    def ranges(self) -> tuple[Range, Range, Range]:
        return (self.dx_range, self.dy_range, self.dtheta_range)


class DatasetSpec(StrictModel):
    """Everything that decides a dataset's sample plan and its simulation.

    ``grid``: the product of ``np.linspace`` points between each axis' bounds (one
    point: the middle), for the paper's large sets. ``random``: the product of the
    counts, drawn uniformly and independently (every screw pose gets its own
    misalignments), for the small sets. Either way the plan is screw-pose major.
    """

    name: str = Field("custom", min_length=1, max_length=100)
    description: str = ""
    sampling: Literal["grid", "random"] = "grid"
    seed: int = Field(0, ge=0, lt=2**32, description="drives random sampling only")
    screw_poses: PoseSetSpec = PoseSetSpec()
    misalignments: MisalignmentSetSpec = MisalignmentSetSpec()
    scenario: str | None = Field(None, description="scenario YAML path; None: the scenario defaults")
    overrides: tuple[str, ...] = Field((), description="scenario overrides, section.field=value")

    @property
    def pose_count(self) -> int:
        return math.prod(self.screw_poses.counts)

    @property
    def misalignment_count(self) -> int:
        return math.prod(self.misalignments.counts)

    @property
    def sample_count(self) -> int:
        return self.pose_count * self.misalignment_count

    def scaled(self, scale: float) -> DatasetSpec:
        """Shrink every varied axis' count by ``scale`` (rounded, at least 1).

        Each axis shrinks, so the sample count falls by about scale**(number of
        varied axes): scale 0.5 turns fixed-xyt-s's 11^3 into 6^3.
        """
        if not (0.0 < scale <= 1.0):
            raise SpecError(f"scale = {scale} must be in (0, 1]: it shrinks a preset for a quick run")
        if scale == 1.0:
            return self

        def shrink(counts: Counts) -> Counts:
            return tuple(max(1, math.floor(n * scale + 0.5)) for n in counts)  # type: ignore[return-value]

        return self.model_copy(
            update={
                "name": f"{self.name}@{scale:g}",
                "screw_poses": self.screw_poses.model_copy(update={"counts": shrink(self.screw_poses.counts)}),
                "misalignments": self.misalignments.model_copy(update={"counts": shrink(self.misalignments.counts)}),
            }
        )

    def with_overrides(self, overrides: list[str]) -> DatasetSpec:
        """This spec with more scenario overrides appended (later ones win)."""
        return parse_spec({**self.model_dump(), "overrides": [*self.overrides, *overrides]}, f"spec {self.name!r}")

    def scenario_config(self) -> ScenarioConfig:
        """The scenario every sample runs in; bad overrides raise :class:`SpecError`."""
        try:
            return load_scenario(self.scenario, list(self.overrides))
        except (ValidationError, ValueError, OSError) as exc:
            raise SpecError(f"dataset spec {self.name!r}: scenario {self.scenario or '(defaults)'} with "
                            f"overrides {list(self.overrides)} is invalid: {exc}") from exc


def parse_spec(data: object, source: str) -> DatasetSpec:
    """Validate a spec mapping; ``source`` names it in the error."""
    if not isinstance(data, dict):
        raise SpecError(f"{source}: a dataset spec must be a mapping, got {type(data).__name__}")
    try:
        return DatasetSpec.model_validate(data)
    except ValidationError as exc:
        raise SpecError(f"{source}: invalid dataset spec: {_explain(exc)}") from exc


def load_spec(path: str | Path) -> DatasetSpec:
    """Read a custom spec from YAML. A relative ``scenario`` path is taken from the spec's folder."""
    path = Path(path)
    try:
        data = read_mapping(path, "dataset spec")
    except ValueError as exc:
        raise SpecError(str(exc)) from None
    spec = parse_spec(data, str(path))
    if spec.scenario is not None and not Path(spec.scenario).is_absolute():
        spec = spec.model_copy(update={"scenario": str((path.parent / spec.scenario).resolve())})
    return spec


def _explain(exc: ValidationError) -> str:
    # "field.path: message" per problem, on one line, which reads better than pydantic's default.
    problems = []
    for error in exc.errors():
        where = ".".join(str(part) for part in error["loc"]) or "(spec)"
        problems.append(f"{where}: {error['msg']}")
    return "; ".join(problems)
