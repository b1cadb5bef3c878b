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
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict
from scipy.spatial import cKDTree


class CeilingRow(BaseModel):
    """One k: leave-one-out errors of the x-y estimate (mm), and the share of estimates that fit."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    k: int
    rmse_dx_mm: float
    rmse_dy_mm: float
    median_error_mm: float  # of the x-y error's length
    p90_error_mm: float
    within_clearance: float  # share of samples whose x-y error is under the clearance


class Ceiling(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    inputs: tuple[str, ...]
    samples: int
    spacing_mm: float  # median distance to the nearest other sample's misalignment
    clearance_mm: float
    rows: tuple[CeilingRow, ...]

    @property
    def best(self) -> CeilingRow:
        return min(self.rows, key=lambda r: r.median_error_mm)


def knn_ceiling(
    inputs: np.ndarray,
    misalignments: np.ndarray,
    clearance: float,
    ks: tuple[int, ...] = (1, 2, 4, 8, 16),
    names: tuple[str, ...] = ("wrench",),
) -> Ceiling:
    """Leave-one-out k-NN of the x-y misalignment (m) from ``inputs`` (N, d), for each k.

    ``clearance`` (m) is the radial play the bit allows (0.75 mm for the paper's head
    and socket). Inputs are standardised per column, so newtons and newton-metres weigh
    alike; neighbours are averaged with equal weight.
    """
    inputs, xy = np.asarray(inputs, float), np.asarray(misalignments, float)[:, :2]
    if len(inputs) != len(xy) or len(inputs) < 2:
        raise ValueError(f"{len(inputs)} inputs for {len(xy)} misalignments: need as many, and at least 2")
    if not ks or min(ks) < 1 or max(ks) >= len(inputs):
        raise ValueError(f"ks = {ks}: each k must be in [1, {len(inputs) - 1}]")
    scale = inputs.std(axis=0)
    standard = (inputs - inputs.mean(axis=0)) / np.where(scale > 0, scale, 1.0)
    # k + 1 neighbours: the first is the sample itself (distance 0), left out.
    _, index = cKDTree(standard).query(standard, k=max(ks) + 1)
    neighbours = index[:, 1:]
    spacing, _ = cKDTree(xy).query(xy, k=2)
    rows = []
    for k in ks:
        error = xy[neighbours[:, :k]].mean(axis=1) - xy
        length = np.linalg.norm(error, axis=1)
        rmse = np.sqrt((error**2).mean(axis=0))
        rows.append(
            CeilingRow(
                k=k,
                rmse_dx_mm=float(rmse[0] * 1e3),
                rmse_dy_mm=float(rmse[1] * 1e3),
                median_error_mm=float(np.median(length) * 1e3),
                p90_error_mm=float(np.quantile(length, 0.9) * 1e3),
                within_clearance=float((length < clearance).mean()),
            )
        )
    return Ceiling(
        inputs=names,
        samples=len(xy),
        spacing_mm=float(np.median(spacing[:, 1]) * 1e3),
        clearance_mm=clearance * 1e3,
        rows=tuple(rows),
    )
