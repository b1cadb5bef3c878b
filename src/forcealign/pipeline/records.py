"""What a reproduction produced, as one record for the report (``reports.reproduction_report``):
every number, every trial and every probe a table or figure shows, so the report renders
without reading a dataset or running a simulation. The probes the figures show are stored
as JSON under ``<out>/figures/`` beside the figures drawn from them."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcealign.control.record import ProbeResult
from forcealign.data import CollectReport
from forcealign.data.storage import write_text_atomic
from forcealign.evaluate import EvaluationSummary
from forcealign.fasten.records import TrialResult
from forcealign.learn import TrainingReport
from forcealign.pipeline.robustness import Row
from forcealign.pipeline.scales import ReproduceScale
from forcealign.pipeline.xy_study import WrenchMap, XyStudy
from forcealign.scenario import FastenerConfig

# ProbeResult's fields that are tuples: JSON reads them back as lists.
_TUPLE_FIELDS = frozenset(f.name for f in dataclasses.fields(ProbeResult) if str(f.type).startswith("tuple"))


def write_probes(path: Path, probes: Sequence[ProbeResult]) -> Path:
    """Finished probes as a JSON list (NaN where a probe recorded none)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, json.dumps([p.to_dict() for p in probes]) + "\n")
    return path


def read_probes(path: Path) -> list[ProbeResult]:
    probes = []
    for entry in json.loads(path.read_text()):
        fields: dict[str, Any] = {k: tuple(v) if k in _TUPLE_FIELDS else v for k, v in entry.items()}
        probes.append(ProbeResult(**fields))
    return probes


@dataclass(frozen=True)
class Recording:
    role: str  # "success" or "failure"
    task: str
    path: Path
    evaluated: TrialResult  # as the evaluation recorded it
    replayed: TrialResult  # the recording's run of the same trial
    method: str = "paper"


@dataclass(frozen=True)
class FigureData:
    """What the simulated figures show: Figure 2's probe, Figure 3's sweep, Figure 4's loss
    curves and, with scan and turn, the scan figure's probes with the fastener they met."""

    probe: ProbeResult  # Figure 2: one probe of a misaligned screw
    sweep: list[ProbeResult]  # Figure 3: probes along sweep_axis
    sweep_axis: str
    loss_curves: dict[str, list[dict[str, Any]]]  # Figure 4: task -> each member's {"member", "train", "val"}
    scans: list[ProbeResult] | None = None
    fastener: FastenerConfig | None = None  # the scan scenario's: the head's and socket's outlines


@dataclass(frozen=True)
class Reproduction:
    scale: ReproduceScale
    out_dir: Path
    command: str
    versions: dict[str, str]
    stages: dict[str, dict[str, Any]]  # reproduce.json's stages
    collected: dict[str, CollectReport]
    trained: dict[str, TrainingReport]  # by task (the paper's models), and scan-coarse, scan-fine
    methods: dict[str, dict[str, EvaluationSummary]]  # method -> task -> Table III row
    results: dict[str, dict[str, list[TrialResult]]]  # method -> task -> the trials its row counts
    recordings: list[Recording]
    figures: FigureData
    ablation: dict[str, EvaluationSummary] = field(default_factory=dict)  # variant -> x-y-theta row
    study: XyStudy | None = None
    study_wrench_map: WrenchMap | None = None  # the study's wrench map, for its figures
    robustness: list[Row] = field(default_factory=list)  # both methods in perturbed cells

    @property
    def summaries(self) -> dict[str, EvaluationSummary]:
        """The paper's method, by task."""
        return self.methods["paper"]
