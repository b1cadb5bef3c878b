"""The fastener presets of ``presets/fasteners.yaml`` (a name for a head and its socket),
and what ``forcealign fit`` is asked to fit (:class:`FitConfig`).

Light (yaml, pydantic, the scenario's models), so the CLI can check a name, a set of
dimensions or a fit's sizes before anything heavy loads.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field

from forcealign.scenario import FastenerConfig

FASTENERS_FILE = Path(__file__).parents[1] / "presets" / "fasteners.yaml"


class FastenerPreset(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    description: str
    fastener: FastenerConfig


@cache
def fastener_presets() -> dict[str, FastenerPreset]:
    data = yaml.safe_load(FASTENERS_FILE.read_text())["fasteners"]
    return {name: FastenerPreset.model_validate({"name": name, **entry}) for name, entry in data.items()}


def load_fastener(name: str) -> FastenerPreset:
    presets = fastener_presets()
    if name not in presets:
        raise ValueError(f"unknown fastener {name!r}; the fasteners are: {', '.join(presets)}")
    return presets[name]


def fastener_overrides(fastener: FastenerConfig) -> list[str]:
    """The scenario overrides that give a scenario ``fastener`` (every field, so none is left to a default)."""
    return [f"fastener.{field}={value!r}" for field, value in fastener.model_dump().items()]


class FitConfig(BaseModel):
    """What is fitted, and at what size."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    fastener_name: str = Field(min_length=1, description="the preset's name, or 'custom' for dimensions given")
    fastener: FastenerConfig
    scale: float = Field(1.0, gt=0.0, le=1.0, description="every scan set's counts shrunk by this (1: the shipped sizes)")
    epochs: int | None = Field(None, ge=1, le=100_000, description="training epochs (default: the scan preset's)")
    ensemble: int = Field(3, ge=1, le=20)
    check_trials: int = Field(20, ge=0, le=10_000, description="x-y-theta trials fastened with the models (seed 0)")
