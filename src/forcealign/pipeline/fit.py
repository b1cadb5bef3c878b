"""``forcealign fit``: scan and turn's two models for one fastener, from one command.

It collects the scan sets (``scan-coarse`` and ``scan-fine`` of ``presets/datasets.yaml``,
domain-randomised as shipped) with the fastener's head and socket, trains the coarse and
the fine model (training preset ``scan``), fastens a short check on the x-y-theta task
with them, and writes ``fit.json``: the card that says what the models were fitted for
and how the check went. Every stage resumes (collections skip stored samples; a model
whose data did not change is not trained again), so rerunning the same command finishes
an interrupted fit. The models refuse, in one line, a scenario with another fastener
(``forcealign.fasten.scenarios.check_fastener``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict

from forcealign.data import collect, preset
from forcealign.data.info import read_info
from forcealign.data.storage import write_text_atomic
from forcealign.errors import RunError
from forcealign.fasten import registry
from forcealign.learn import load_training_config
from forcealign.parallel import Backend
from forcealign.pipeline.fasteners import FitConfig, fastener_overrides
from forcealign.pipeline.stage_runs import evaluation_stage, train_stage
from forcealign.pipeline.stages import StageLog

CARD_FILE = "fit.json"
SETS: tuple[Literal["scan-coarse"], Literal["scan-fine"]] = ("scan-coarse", "scan-fine")
CHECK_TASK = "xyt"


class FitCheck(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    task: str
    trials: int
    success_rate: float
    mean_realignments: float | None
    max_peak_force: float | None


class FitCard(BaseModel):
    """``fit.json``: the fastener, the data and models made for it, and the check."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    format: Literal["forcealign.fastener-fit"] = "forcealign.fastener-fit"
    format_version: Literal[1] = 1
    config: FitConfig
    datasets: dict[str, int]  # rows of each scan set
    models: dict[str, str]  # role -> folder, relative to the card
    check: FitCheck | None
    stage_seconds: dict[str, float]  # the compute of the run that did each stage's work

    def describe(self) -> str:
        fastener = self.config.fastener
        lines = [
            f"fitted for {self.config.fastener_name}: head {fastener.head_across_flats * 1e3:g} mm across flats, "
            f"{fastener.head_height * 1e3:g} mm high; socket {fastener.socket_across_flats * 1e3:g} mm"
            + (f", {fastener.socket_chamfer * 1e3:g} mm entry chamfer" if fastener.socket_chamfer > 0.0 else ""),
            "scan sets: " + ", ".join(f"{name} {rows:,}" for name, rows in self.datasets.items()),
        ]
        if self.check is not None:
            check = self.check
            realign = "-" if check.mean_realignments is None else f"{check.mean_realignments:.2f}"
            lines.append(f"check on {check.task}: {check.success_rate:.1%} of {check.trials} trials, {realign} re-alignments")
        lines.append(f"compute: {sum(self.stage_seconds.values()) / 60:.1f} min (" + ", ".join(
            f"{name} {seconds:.0f} s" for name, seconds in self.stage_seconds.items()) + ")")
        return "\n".join(lines)


def run(
    *, config: FitConfig, out: Path, workers: int = 2, backend: Backend = "process", address: str | None = None,
    progress: bool = True, log: Callable[[str], None] | None = None,
) -> FitCard:
    """Fit (or finish fitting) ``config`` into ``out``; returns the card it wrote."""
    say = log or (lambda _: None)
    out.mkdir(parents=True, exist_ok=True)
    stages = StageLog(out, {"name": "fit", **config.model_dump(mode="json", exclude={"check_trials"})}, file="fit-stages.json")
    overrides = fastener_overrides(config.fastener)
    rows: dict[str, int] = {}
    for name in SETS:
        spec = preset(name, config.scale).with_overrides(overrides)
        folder = out / "data" / name
        say(f"[collect] {name}: {spec.sample_count:,} scans into {folder}")

        def collected(spec=spec, folder=folder):
            report = collect(spec, folder, workers=workers, backend=backend, address=address, progress=progress)
            return report, report.simulated > 0

        report = stages.run(f"collect {name}", None, collected)
        if not report.complete:
            raise RunError(f"{folder}: the collection is incomplete ({report.failed} probes failed); rerun the same command to resume")
        rows[name] = read_info(folder).counts.ok
    epochs = [] if config.epochs is None else [f"epochs={config.epochs}"]
    training = load_training_config("scan", overrides=[*epochs, f"ensemble={config.ensemble}"])
    models = {}
    for name in SETS:
        say(f"[train] {out / name}")
        train_stage(stages, f"train {name}", None, out / "data" / name, out / name, training, task=name, progress=progress)
        models[name] = name
    check = None
    if config.check_trials:
        method = registry.method("scan-turn", out / SETS[0], out / SETS[1])
        say(f"[check] {config.check_trials} {CHECK_TASK} trials into {out / 'check'}")
        summary = evaluation_stage(stages, "check", None, method, CHECK_TASK, out / "check", trials=config.check_trials,
                                   workers=workers, seed=0, progress=progress, log=None)
        check = FitCheck(task=summary.task, trials=summary.trials, success_rate=summary.success_rate,
                         mean_realignments=summary.mean_realignments, max_peak_force=summary.max_peak_force)
    card = FitCard(
        config=config, datasets=rows, models=models, check=check,
        stage_seconds={name: float(entry["seconds"]) for name, entry in stages.stages.items()},
    )
    write_text_atomic(out / CARD_FILE, json.dumps(card.model_dump(mode="json"), indent=2) + "\n")
    return card


def read_card(out: Path) -> FitCard:
    return FitCard.model_validate_json((out / CARD_FILE).read_text())
