"""Per-column standardisation, fitted on the training split and stored with the model."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

# A column that barely varies on the training split (a joint the task never
# moves, a quaternion component pinned near 0) keeps unit scale: dividing by
# its tiny std would turn numerical noise into large inputs.
MIN_STD = 1e-9


@dataclass(frozen=True)
class Normaliser:
    mean: np.ndarray
    std: np.ndarray

    @classmethod
    def fit(cls, values: np.ndarray) -> Normaliser:
        std = values.std(axis=0)
        return cls(values.mean(axis=0), np.where(std > MIN_STD, std, 1.0))

    def apply(self, values: np.ndarray) -> np.ndarray:
        return (values - self.mean) / self.std

    def invert(self, values: np.ndarray) -> np.ndarray:
        return values * self.std + self.mean

    def to_dict(self) -> dict[str, list[float]]:
        # JSON floats round-trip float64 exactly (repr), so a loaded model normalises bit for bit.
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Normaliser:
        return cls(np.asarray(data["mean"], dtype=np.float64), np.asarray(data["std"], dtype=np.float64))

    @classmethod
    def identity(cls, width: int) -> Normaliser:
        return cls(np.zeros(width), np.ones(width))
