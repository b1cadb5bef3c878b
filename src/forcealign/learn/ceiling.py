"""How much one settled wrench can tell: the best single-wrench estimator on a dense sample.

Any method that reads one settled wrench (the paper's included) maps it to one estimate,
so wherever two misalignments settle to the same wrench it must miss one of them. On a
dense sample (the ``wrench-map-xy`` grid: 0.5 mm over the whole noise range, one screw
pose, the rotation matched) a leave-one-out k-nearest-neighbour regression in the
standardised wrench space measures that ambiguity directly: each sample is estimated
from the misalignments of the samples whose wrenches look most like its own. With k
chosen for the smallest error it is the best such estimator we build, and its share of
estimates that land inside the socket's clearance bounds a single wrench's success.

Its own floor is the sample's spacing (a neighbour is at least one grid step away), so
the spacing must be well below the clearance; 0.5 mm against 0.75 mm per side is.

A simulated wrench is exact, and the differences that tell two misalignments apart can
be far below what a wrist sensor resolves. With ``noise_std`` the left-out sample's
wrench is read with seeded Gaussian noise (the reference samples stay exact, as a
model's training data would), which says how much of the information survives a
real sensor.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict
from scipy.spatial import cKDTree


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CeilingRow(_Record):
    """One k: leave-one-out errors of the x-y estimate (mm), and the share of estimates that fit."""

    k: int
    rmse_dx_mm: float
    rmse_dy_mm: float
    median_error_mm: float  # of the x-y error's length
    p90_error_mm: float
    within_clearance: float  # share of samples whose x-y error is under the clearance


class Ceiling(_Record):
    inputs: tuple[str, ...]
    noise_std: tuple[float, ...] | None  # per input column, in its units; None: exact readings
    samples: int
    spacing_mm: float  # median distance to the nearest other sample's misalignment
    clearance_mm: float
    rows: tuple[CeilingRow, ...]

    @property
    def best(self) -> CeilingRow:
        return min(self.rows, key=lambda r: r.median_error_mm)


class SpacingRow(_Record):
    """The best k's errors when only every ``step``-th grid point per axis is known."""

    spacing_mm: float
    references: int
    best: CeilingRow


def knn_ceiling(
    inputs: np.ndarray,
    misalignments: np.ndarray,
    clearance: float,
    ks: tuple[int, ...] = (1, 2, 4, 8, 16),
    names: tuple[str, ...] = ("wrench",),
    noise_std: tuple[float, ...] | None = None,
    seed: int = 0,
) -> Ceiling:
    """Leave-one-out k-NN of the x-y misalignment (m) from ``inputs`` (N, d), for each k.

    ``clearance`` (m) is the radial play the bit allows (0.75 mm for the paper's head
    and socket). Inputs are standardised per column, so newtons and newton-metres weigh
    alike; neighbours are averaged with equal weight. ``noise_std`` (one per column) adds
    noise to each query, drawn from ``seed``.
    """
    inputs, xy = np.asarray(inputs, float), np.asarray(misalignments, float)[:, :2]
    if len(inputs) != len(xy) or len(inputs) < 2:
        raise ValueError(f"{len(inputs)} inputs for {len(xy)} misalignments: need as many, and at least 2")
    if not ks or min(ks) < 1 or max(ks) >= len(inputs):
        raise ValueError(f"ks = {ks}: each k must be in [1, {len(inputs) - 1}]")
    if noise_std is not None and len(noise_std) != inputs.shape[1]:
        raise ValueError(f"noise_std has {len(noise_std)} values for {inputs.shape[1]} input columns")
    queries = inputs
    if noise_std is not None:
        queries = inputs + np.random.default_rng(seed).standard_normal(inputs.shape) * np.asarray(noise_std)
    standard = _standardiser(inputs)
    # k + 1 neighbours, and the sample itself left out wherever it comes (with noise it
    # need not be the nearest).
    _, index = cKDTree(standard(inputs)).query(standard(queries), k=max(ks) + 1)
    own = index == np.arange(len(index))[:, None]
    keep = ~own
    keep[~own.any(axis=1), -1] = False  # no self among them: drop the farthest instead
    neighbours = index[keep].reshape(len(index), max(ks))
    rows = [_row(k, xy[neighbours[:, :k]].mean(axis=1) - xy, clearance) for k in ks]
    return Ceiling(
        inputs=names,
        noise_std=None if noise_std is None else tuple(float(v) for v in noise_std),
        samples=len(xy),
        spacing_mm=_spacing_mm(xy),
        clearance_mm=clearance * 1e3,
        rows=tuple(rows),
    )


def thinned_ceilings(
    inputs: np.ndarray,
    misalignments: np.ndarray,
    clearance: float,
    steps: tuple[int, ...] = (2, 3, 4, 6),
    ks: tuple[int, ...] = (1, 2, 4, 8),
) -> tuple[SpacingRow, ...]:
    """The ceiling with a sparser sample: on an x-y grid map, every ``step``-th point per axis is
    kept as the reference and the others are estimated from it. Step 3 on the 0.5 mm map is the
    1.5 mm spacing of the paper's 21^3 grid; it says how much of the ceiling a grid of that
    spacing can reach, however well a model interpolates between its neighbours."""
    inputs, xy = np.asarray(inputs, float), np.asarray(misalignments, float)[:, :2]
    index = np.column_stack([np.unique(xy[:, a], return_inverse=True)[1] for a in (0, 1)])
    standard = _standardiser(inputs)(inputs)
    rows = []
    for step in steps:
        reference = (index % step == 0).all(axis=1)
        if reference.sum() <= max(ks) or reference.all():
            raise ValueError(f"step {step} keeps {reference.sum()} of {len(xy)} points: too few or all of them")
        _, found = cKDTree(standard[reference]).query(standard[~reference], k=max(ks))
        known, target = xy[reference], xy[~reference]
        candidates = [_row(k, known[found[:, :k]].mean(axis=1) - target, clearance) for k in ks]
        rows.append(SpacingRow(spacing_mm=_spacing_mm(known), references=int(reference.sum()),
                               best=min(candidates, key=lambda r: r.median_error_mm)))
    return tuple(rows)


def _standardiser(inputs: np.ndarray):
    """Per-column z-scores with the sample's own statistics (a constant column is left unscaled)."""
    mean, scale = inputs.mean(axis=0), inputs.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    return lambda values: (values - mean) / scale


def _spacing_mm(xy: np.ndarray) -> float:
    """Median distance from each misalignment to its nearest other one, in mm."""
    distances, _ = cKDTree(xy).query(xy, k=2)
    return float(np.median(distances[:, 1]) * 1e3)


def _row(k: int, error: np.ndarray, clearance: float) -> CeilingRow:
    length = np.linalg.norm(error, axis=1)
    rmse = np.sqrt((error**2).mean(axis=0))
    return CeilingRow(
        k=k,
        rmse_dx_mm=float(rmse[0] * 1e3),
        rmse_dy_mm=float(rmse[1] * 1e3),
        median_error_mm=float(np.median(length) * 1e3),
        p90_error_mm=float(np.quantile(length, 0.9) * 1e3),
        within_clearance=float((length < clearance).mean()),
    )
