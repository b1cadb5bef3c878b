"""The fastener presets of ``presets/fasteners.yaml``: a name for a head and its socket.

Light (yaml, pydantic, the scenario's models), so the CLI can check a name or a set of
dimensions before anything heavy loads.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict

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
