"""Named dataset presets (the paper's Table I) read from ``presets/datasets.yaml``."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import yaml
from pydantic import Field

from forcealign.data.errors import SpecError
from forcealign.data.spec import DatasetSpec, StrictModel, parse_spec

PRESETS_FILE = Path(__file__).parents[1] / "presets" / "datasets.yaml"


class _PresetEntry(StrictModel):
    paper_hours: float | None = Field(None, ge=0.0)
    spec: dict


@dataclass(frozen=True)
class PresetSummary:
    name: str
    description: str
    samples: int
    paper_hours: float | None  # Table I's collection time (32 parallel simulations)
    core_seconds: float | None  # samples x the per-sample cost given to list_presets
    wall_seconds: float | None  # core_seconds spread over the given worker count


@cache
def _entries(path: Path = PRESETS_FILE) -> dict[str, _PresetEntry]:
    data = yaml.safe_load(path.read_text())
    try:
        return {name: _PresetEntry.model_validate(entry) for name, entry in data["presets"].items()}
    except (KeyError, TypeError, ValueError) as exc:
        raise SpecError(f"{path}: malformed presets file: {exc}") from exc


def preset_names() -> list[str]:
    return list(_entries())


def preset(name: str, scale: float = 1.0) -> DatasetSpec:
    """The named preset's spec, shrunk by ``scale`` (see :meth:`DatasetSpec.scaled`)."""
    entries = _entries()
    if name not in entries:
        raise SpecError(f"unknown dataset preset {name!r}; the presets are: {', '.join(entries)}")
    spec = parse_spec({"name": name, **entries[name].spec}, f"{PRESETS_FILE}:{name}")
    return spec.scaled(scale)


def list_presets(sample_cost_s: float | None = None, workers: int = 1) -> list[PresetSummary]:
    """Every preset with its sample count and, given a measured per-sample cost in
    core-seconds (:func:`forcealign.data.cost.measure_sample_cost`), its compute time."""
    if workers < 1:
        raise SpecError(f"workers = {workers} must be >= 1")
    summaries = []
    for name, entry in _entries().items():
        spec = preset(name)
        core = None if sample_cost_s is None else spec.sample_count * sample_cost_s
        summaries.append(
            PresetSummary(
                name=name,
                description=spec.description,
                samples=spec.sample_count,
                paper_hours=entry.paper_hours,
                core_seconds=core,
                wall_seconds=None if core is None else core / workers,
            )
        )
    return summaries
