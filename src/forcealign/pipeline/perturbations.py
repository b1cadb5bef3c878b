"""The perturbations of ``presets/perturbations.yaml``, each at a realistic level and at twice it.

``forcealign robustness`` (``pipeline.robustness``) runs them; they live apart so that
the CLI can check a perturbation's or a level's name before the study loads.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field

PERTURBATIONS_FILE = Path(__file__).parents[1] / "presets" / "perturbations.yaml"
Level = Literal["realistic", "twice"]
LEVELS: tuple[Level, ...] = ("realistic", "twice")


class LevelOverrides(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    scenario: tuple[str, ...] = ()
    task: tuple[str, ...] = ()


class PerturbationPreset(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    description: str
    source: str = Field(min_length=1, description="where the realistic level comes from")
    realistic: LevelOverrides
    twice: LevelOverrides

    def at(self, level: Level) -> LevelOverrides:
        return self.realistic if level == "realistic" else self.twice


@cache
def perturbation_presets() -> dict[str, PerturbationPreset]:
    data = yaml.safe_load(PERTURBATIONS_FILE.read_text())["perturbations"]
    return {name: PerturbationPreset.model_validate({"name": name, **entry}) for name, entry in data.items()}


def load_perturbation(name: str) -> PerturbationPreset:
    presets = perturbation_presets()
    if name not in presets:
        raise ValueError(f"unknown perturbation {name!r}; the perturbations are: {', '.join(presets)}")
    return presets[name]
