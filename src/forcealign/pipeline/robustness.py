"""``forcealign robustness``: both methods under each perturbation, at a realistic level and at twice it.

Each row is an ordinary evaluation (``forcealign.evaluate``: parallel and resumable)
of one method on the trials of one task, in the method's training scenario with the
perturbation's overrides (``presets/perturbations.yaml``). Both methods run the same
trials with the same seeds (a method with its own ``MethodSetup.trials`` the first that
many of them), and the perturbation's per-trial draws depend only on
(perturbation seed, trial), so the two meet the same cell on every trial. Rerunning
the same command resumes. After each finished row the rows so far are written to
``robustness.json`` and handed to ``on_rows``, where the command draws the table
(``robustness.md``) and the figure of success against level (``robustness.png``) with
``reports.robustness.write_report``.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from forcealign.data.storage import write_text_atomic
from forcealign.evaluate import EvaluationSummary, evaluate
from forcealign.fasten import registry
from forcealign.fasten.config import ReferenceName
from forcealign.fasten.tasks import TaskSpec, load_task
from forcealign.overrides import apply_dotted
from forcealign.pipeline.perturbations import LEVELS, Level, PerturbationPreset, load_perturbation

ROWS_FILE = "robustness.json"
Method = Literal["paper", "scan-turn"]


@dataclass(frozen=True)
class MethodSetup:
    """A method as the study runs it: its models (or, to check the study itself, a
    reference predictor and the strategy's default scenario), and scenario and strategy
    overrides for its rows only (a fix under test). ``registry.method`` decides the rest."""

    name: Method
    model: Path | None = None
    fine_model: Path | None = None
    overrides: tuple[str, ...] = ()
    strategy_overrides: tuple[str, ...] = ()
    reference: ReferenceName | None = None
    oracle_error: tuple[float, float] = (0.0, 0.0)  # the oracle reference's spread (fasten.predictors.OraclePredictor)
    trials: int | None = None  # per realistic row, where this method runs fewer or more than the study's ``trials``

    @property
    def reference_label(self) -> str:
        """What answers in place of a model, for the table ("" for a model)."""
        if self.reference == "oracle":
            far, near = (1e3 * spread for spread in self.oracle_error)
            return f"oracle, {far:.1f} / {near:.1f} mm" if (far, near) != (0.0, 0.0) else "oracle"
        return self.reference or ""


@dataclass(frozen=True)
class Row:
    perturbation: str
    level: Level
    method: Method
    summary: EvaluationSummary
    reference: str = ""  # MethodSetup.reference_label: a reference predictor in the model's place

    def to_dict(self) -> dict:
        return {"perturbation": self.perturbation, "level": self.level, "method": self.method, "reference": self.reference,
                "summary": self.summary.model_dump(mode="json")}


def row_setup(method: MethodSetup, preset: PerturbationPreset, level: Level, task: str | TaskSpec, seed: int = 0) -> tuple[registry.Method, TaskSpec]:
    """The method (scenario, fastening config, predictor factory) and the task one row evaluates."""
    overrides = preset.at(level)
    chosen = registry.method(
        method.name, method.model, method.fine_model, reference=method.reference, oracle_error=method.oracle_error,
        strategy_overrides=method.strategy_overrides,
        # The cells follow the trials' seed: another --seed draws other trials in other cells.
        scenario_overrides=[*method.overrides, *overrides.scenario, f"perturbation.seed={seed}"],
    )
    spec = load_task(task) if isinstance(task, str) else task
    if overrides.task:
        spec = TaskSpec.model_validate(apply_dotted(spec.model_dump(mode="json"), list(overrides.task), "noise.tail_fraction=0.05"))
    return chosen, spec


def run(
    *,
    out: Path,
    methods: list[MethodSetup],
    perturbations: list[str],
    levels: tuple[Level, ...] = LEVELS,
    task: str | TaskSpec = "xyt",
    trials: int = 200,
    twice_trials: int = 100,
    workers: int = 2,
    seed: int = 0,
    progress: bool = True,
    log: Callable[[str], None] = print,
    on_rows: Callable[[list[Row]], object] | None = None,
) -> list[Row]:
    """Every (perturbation, level, method) row, each in ``out/<perturbation>/<level>/<method>``.
    After each row, the rows so far go to ``out/robustness.json`` and to ``on_rows``."""
    presets = [load_perturbation(name) for name in perturbations]
    rows = []
    for preset in presets:
        for level in levels:
            for method in methods:
                chosen, spec = row_setup(method, preset, level, task, seed)
                folder = out / preset.name / level / method.name
                count = (trials if method.trials is None else method.trials) if level == "realistic" else twice_trials
                log(f"{preset.name} ({level}), {method.name}: {count} trials into {folder}")
                summary = evaluate(chosen.predictor, spec, folder, trials=count, workers=workers, seed=seed, scenario=chosen.scenario,
                                   fastening=chosen.fastening, progress=progress, log=log)
                rows.append(Row(preset.name, level, method.name, summary, method.reference_label))
                write_rows(out, rows)
                if on_rows is not None:
                    on_rows(list(rows))
    return rows


def write_rows(out: Path, rows: list[Row]) -> Path:
    """The finished rows as ``out/robustness.json``."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / ROWS_FILE
    write_text_atomic(path, json.dumps([row.to_dict() for row in rows], indent=2) + "\n")
    return path
