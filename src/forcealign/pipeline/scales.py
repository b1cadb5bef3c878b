"""How much of the paper a reproduction redoes: the presets of ``presets/reproduce.yaml``."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from forcealign.pipeline.perturbations import Level, load_perturbation
from forcealign.pipeline.study_config import XyStudyConfig

SCALES_FILE = Path(__file__).parents[1] / "presets" / "reproduce.yaml"


class XyStudyScale(BaseModel):
    """The x-y study (``pipeline.xy_study``) of a reproduction: which grid set, which wrench map."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    dataset: str = Field("unfixed-xy-xyt-l9", description="grid x-y dataset preset, collected at the scale's factor")
    wrench_map: str | None = Field("wrench-map-xy", description="dense wrench-map preset for the ceiling; None: none")
    study: XyStudyConfig = XyStudyConfig()


class ScanTurnScale(BaseModel):
    """Scan and turn in a reproduction: its scan datasets (collected at the scale's
    factors), its two models, the same trials as the paper's method on every task, and
    the ablation on the x-y-theta task."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    coarse: str = Field("scan-coarse", description="dataset preset of the coarse scan model")
    coarse_unseen: str = Field("scan-coarse-s", description="its held-out set (Table II's unseen loss)")
    fine: str = Field("scan-fine", description="dataset preset of the fine scan model (near the head)")
    fine_unseen: str = Field("scan-fine-s", description="its held-out set")
    training: str = Field("scan", description="training preset of both scan models")
    ablation_trials: int = Field(
        100, ge=0, le=100_000, description="x-y-theta trials per ablation variant (the first N of the task's); 0: none"
    )

    def datasets(self) -> tuple[str, str, str, str]:
        return (self.coarse, self.coarse_unseen, self.fine, self.fine_unseen)


class RobustnessScale(BaseModel):
    """The robustness rows of a reproduction: both methods' x-y-theta models, on the same
    trials, in perturbed cells of ``presets/perturbations.yaml`` (``pipeline.robustness``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    perturbations: tuple[str, ...] = Field(("realistic-cell",), min_length=1, description="perturbation presets, one row each")
    level: Level = "realistic"
    trials: int = Field(100, ge=1, le=100_000, description="trials per row")


class ReproduceScale(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str
    description: str = ""
    datasets: dict[str, float] = Field(default_factory=dict, description="dataset preset -> scale in (0, 1]")
    epochs: dict[str, int] = Field(default_factory=dict, description="training preset -> epochs")
    overrides: tuple[str, ...] = Field(
        (), description="scenario overrides for every dataset, and so for the fastening (it runs in the model's scenario)"
    )
    ensemble: int = Field(3, ge=1, le=64, description="networks per model: 2+ gives the spread OOD flag")
    trials: int = Field(200, ge=1, le=100_000)
    xy_study: XyStudyScale | None = Field(None, description="the x-y row taken apart; None: not run")
    scan_turn: ScanTurnScale | None = Field(None, description="scan and turn beside the paper's method; None: not run")
    robustness: RobustnessScale | None = Field(None, description="both methods in perturbed cells (needs scan_turn); None: not run")

    @model_validator(mode="after")
    def _robustness_needs_both_methods(self) -> ReproduceScale:
        if self.robustness is not None:
            if self.scan_turn is None:
                raise ValueError(f"scale {self.name!r}: robustness rows compare both methods, so they need scan_turn")
            for name in self.robustness.perturbations:
                load_perturbation(name)
        return self

    def dataset_scale(self, preset: str) -> float:
        return self.datasets.get(preset, 1.0)

    def training_overrides(self, preset: str) -> list[str]:
        epochs = [f"epochs={self.epochs[preset]}"] if preset in self.epochs else []
        return [*epochs, f"ensemble={self.ensemble}"]


@cache
def _entries() -> dict[str, dict]:
    return dict(yaml.safe_load(SCALES_FILE.read_text())["scales"])


def scale_names() -> list[str]:
    return list(_entries())


def load_scale(name: str) -> ReproduceScale:
    entries = _entries()
    if name not in entries:
        raise ValueError(f"unknown reproduce scale {name!r}; the scales are: {', '.join(entries)}")
    return ReproduceScale.model_validate({"name": name, **entries[name]})
