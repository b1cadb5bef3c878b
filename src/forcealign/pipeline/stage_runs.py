"""The stages more than one pipeline runs (``reproduce``, ``fit``): training a model and an
evaluation, each resumable through a :class:`forcealign.pipeline.stages.StageLog`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from forcealign.data.info import read_info
from forcealign.evaluate import EvaluationSummary, evaluate, read_results
from forcealign.fasten import registry
from forcealign.fasten.tasks import TaskSpec
from forcealign.learn import TrainingConfig, TrainingReport
from forcealign.learn.report import REPORT_FILE
from forcealign.pipeline.stages import StageLog


def dataset_identity(folder: Path) -> dict:
    """What a training run read: the dataset's spec and how many rows it held."""
    info = read_info(folder)
    return {"spec": info.spec.model_dump(mode="json"), "counts": info.counts.model_dump(mode="json")}


def train_stage(
    stages: StageLog, name: str, command: str | None, data: Path, model_dir: Path, config: TrainingConfig, *,
    unseen: Path | None = None, task: str, progress: bool,
) -> TrainingReport:
    """Train ``model_dir`` on ``data`` (and ``unseen``), unless it was, from the same inputs."""
    inputs = {"train": dataset_identity(data), "unseen": None if unseen is None else dataset_identity(unseen),
              "config": config.model_dump(mode="json")}

    def work():
        if stages.unchanged(name, inputs) and (model_dir / REPORT_FILE).is_file():
            return TrainingReport.model_validate_json((model_dir / REPORT_FILE).read_text()), False
        from forcealign.learn.train import train  # torch loads only when a model is trained

        return train(data, model_dir, config, unseen=unseen, task=task, progress=progress, log=None), True

    return stages.run(name, command, work, inputs=inputs)


def evaluation_stage(
    stages: StageLog, name: str, command: str | None, method: registry.Method, task: TaskSpec | str, folder: Path, *,
    trials: int, workers: int, seed: int, progress: bool, log: Callable[[str], None] | None,
) -> EvaluationSummary:
    """One evaluation as a stage: it did work if the folder lacked some of the ``trials``."""

    def work():
        before = len(read_results(folder)) if folder.exists() else 0
        summary = evaluate(method.predictor, task, folder, trials=trials, workers=workers, seed=seed, scenario=method.scenario,
                           fastening=method.fastening, progress=progress, log=log)
        return summary, before < trials

    return stages.run(name, command, work)
