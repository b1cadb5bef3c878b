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
    combines: tuple[str, ...] = Field((), description="the perturbations whose overrides this one applies at once")

    def at(self, level: Level) -> LevelOverrides:
        return self.realistic if level == "realistic" else self.twice


class CombinedEntry(BaseModel):
    """A YAML entry that is other perturbations at once (``combines``): each level applies
    every listed perturbation's overrides at that level, so they are drawn together per trial."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    description: str
    source: str = Field(min_length=1)
    combines: tuple[str, ...] = Field(min_length=2)


@cache
def perturbation_presets() -> dict[str, PerturbationPreset]:
    data = yaml.safe_load(PERTURBATIONS_FILE.read_text())["perturbations"]
    presets = {
        name: PerturbationPreset.model_validate({"name": name, **entry}) for name, entry in data.items() if "combines" not in entry
    }
    for name, entry in data.items():
        if "combines" not in entry:
            continue
        combined = CombinedEntry.model_validate(entry)
        unknown = [part for part in combined.combines if part not in presets]
        if unknown:
            raise ValueError(f"perturbation {name!r} combines {unknown[0]!r}, which is not a single perturbation of {PERTURBATIONS_FILE.name}")
        parts = [presets[part] for part in combined.combines]
        levels = {
            level: LevelOverrides(
                scenario=tuple(line for part in parts for line in part.at(level).scenario),
                task=tuple(line for part in parts for line in part.at(level).task),
            )
            for level in LEVELS
        }
        presets[name] = PerturbationPreset(
            name=name, description=combined.description, source=combined.source, combines=combined.combines, **levels
        )
    return presets


def load_perturbation(name: str) -> PerturbationPreset:
    presets = perturbation_presets()
    if name not in presets:
        raise ValueError(f"unknown perturbation {name!r}; the perturbations are: {', '.join(presets)}")
    return presets[name]
