"""The paper's x-y row, taken apart: a learning curve, two screw-pose distributions, input
ablations and the single-wrench ceiling (``forcealign xy-study``).

    <out>/models/<row>/                 one model per row, trained on a nested random subset
    <out>/models/<row>/eval-<task>/     its fastening trials on the uniform task and on the grid task
    <out>/study.json                    every number below (XyStudy), for the report, which
                                        also draws the wrench map's arrays (load_wrench_map)
    <out>/stages.json                   what each stage took and was made from (reruns reuse it)

Rows: the paper's method (its inputs, its training preset) on the first n samples of the
collection order for each size (the learning curve), and at ``ablation_size`` the same
method with fewer inputs. Every model is evaluated on the same trials twice: on the task
as it stands (the screw uniform over the envelope) and with the screw standing on one of
the training set's grid poses, the same noise (``fasten.tasks.on_training_grid``). The
ceiling is a leave-one-out nearest-neighbour estimate on the dense wrench map
(``learn.ceiling``). Every stage resumes: a model is retrained only when its data subset
or config changed (its evaluations are then run again), evaluations skip journalled trials.
"""

from __future__ import annotations

import hashlib
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from forcealign.data import load_dataset
from forcealign.data.dataset import Dataset
from forcealign.data.spec import DatasetSpec, StrictModel
from forcealign.evaluate import EvaluationSummary, evaluate
from forcealign.fasten import registry
from forcealign.fasten.tasks import PaperResult, TaskSpec, load_task, on_training_grid
from forcealign.learn import TrainingReport, load_training_config
from forcealign.learn.ceiling import Ceiling, SpacingRow, knn_ceiling, thinned_ceilings
from forcealign.learn.io import CARD_FILE
from forcealign.learn.report import REPORT_FILE
from forcealign.pipeline.stages import StageLog
from forcealign.pipeline.study_config import PAPER_INPUTS, Size, XyStudyConfig
from forcealign.provenance import recorded_scenario

STUDY_FILE, STAGES_FILE = "study.json", "stages.json"
class StudyRow(StrictModel):
    """One model: what it was trained on, its Table II row, and its Table III on both tasks."""

    label: str
    inputs: tuple[str, ...]
    samples: int  # rows of the training set it drew from (failed ones included)
    training: TrainingReport
    uniform: EvaluationSummary
    grid: EvaluationSummary


class XyStudy(StrictModel):
    data: str
    data_planned: int
    data_collected: int
    unseen: str | None
    uniform_task: str
    uniform_description: str
    row: Literal["xy", "xyt"]  # the paper's row the study takes apart: the screw-pose kind of its tasks
    paper: PaperResult | None  # that row of the paper's Table III, as the uniform task gives it
    grid_task: str
    grid_description: str
    config: XyStudyConfig
    curve: tuple[StudyRow, ...]
    ablations: tuple[StudyRow, ...]
    ceiling: Ceiling | None
    ceiling_noisy: Ceiling | None = None  # the same with sensor noise (config.ceiling_noise)
    ceiling_spacing: tuple[SpacingRow, ...] | None = None  # the same from sparser grids (every 2nd, 3rd, ... point)
    wrench_map: str | None


def run(
    *,
    data: Path,
    out: Path,
    study: XyStudyConfig | None = None,
    unseen: Path | None = None,
    wrench_map: Path | None = None,
    workers: int = 2,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
) -> XyStudy:
    """Run (or resume) the study of the grid dataset ``data`` into ``out``; writes ``study.json``.

    ``data`` may still be being collected: a subset is taken only once every one of its
    samples is in (``Dataset.held_prefix``), so a rerun finds the same rows; ``all`` is
    then the largest such subset, and a size not held yet is skipped with a message.
    """
    study = study or XyStudyConfig()
    say = log or (lambda _: None)
    dataset = load_dataset(data)
    uniform = _uniform_task(study.task, dataset.info.spec, data)
    grid = on_training_grid(uniform, dataset.info.spec)
    out.mkdir(parents=True, exist_ok=True)  # once the input is known to be good
    stages = StageLog(out, {"name": "xy-study", "data": str(data)}, STAGES_FILE)
    held = dataset.held_prefix(study.subset_seed)
    sizes = _sizes(study.sizes, held, say)

    def row(label: str, inputs: tuple[str, ...], size: int) -> StudyRow:
        subset = dataset.subset_of(size, study.subset_seed)
        model_dir = out / "models" / label
        report = _train(stages, study, subset, inputs, unseen, model_dir, label, progress)
        evaluations = {
            name: _evaluate(stages, study, task, model_dir, f"{label} {name}", workers, progress, say)
            for name, task in (("uniform", uniform), ("grid", grid))
        }
        return StudyRow(label=label, inputs=inputs, samples=size, training=report, **evaluations)

    curve = []
    for size in sizes:
        say(f"[xy-study] the paper's method on {size:,} samples")
        curve.append(row(f"n{size}", PAPER_INPUTS, size))
    ablations = []
    ablation_size = _sizes((study.ablation_size,), held, say)
    for name, inputs in study.ablations.items() if ablation_size else ():
        say(f"[xy-study] {name} on {ablation_size[0]:,} samples")
        ablations.append(row(f"n{ablation_size[0]}-{_slug(name)}", tuple(inputs), ablation_size[0]))

    ceiling = ceiling_noisy = spacing = None
    if wrench_map is not None:
        say(f"[xy-study] single-wrench ceiling on {wrench_map}")
        ceiling, ceiling_noisy, spacing = _ceilings(load_dataset(wrench_map), study)
    result = XyStudy(
        data=str(data),
        data_planned=dataset.info.counts.planned,
        data_collected=len(dataset),
        unseen=None if unseen is None else str(unseen),
        uniform_task=uniform.name,
        uniform_description=uniform.description,
        row="xyt" if uniform.screw_poses.kind == "xyt" else "xy",
        paper=uniform.paper,
        grid_task=grid.name,
        grid_description=grid.description,
        config=study,
        curve=tuple(curve),
        ablations=tuple(ablations),
        ceiling=ceiling,
        ceiling_noisy=ceiling_noisy,
        ceiling_spacing=spacing,
        wrench_map=None if wrench_map is None else str(wrench_map),
    )
    (out / STUDY_FILE).write_text(result.model_dump_json(indent=2) + "\n")
    return result


@dataclass(frozen=True, eq=False)
class WrenchMap:
    """The dense wrench map's probes, row by row, as the study's figures draw them."""

    wrench: np.ndarray  # (n, 6) settled F_So_W
    misalignment: np.ndarray  # (n, 3) dx, dy (m), dtheta (rad)


def load_wrench_map(study: XyStudy) -> WrenchMap | None:
    """The arrays of the study's wrench map (None: the study had none), for ``reports.xy_study``."""
    if study.wrench_map is None:
        return None
    arrays = load_dataset(Path(study.wrench_map)).arrays(["wrench", "misalignment"])
    return WrenchMap(wrench=arrays["wrench"], misalignment=arrays["misalignment"])


def _uniform_task(name: str | None, spec: DatasetSpec, data: Path) -> TaskSpec:
    """The task whose screws stand anywhere, of the kind the data's screw poses vary in (x-y or x-y-theta)."""
    kind = spec.screw_poses.kind
    if kind == "fixed":
        raise ValueError(f"{data}: its screw pose is fixed; the study takes a grid of x-y or x-y-theta screw poses")
    task = load_task(name or kind)
    if task.screw_poses.grid is not None:
        raise ValueError(f"task {task.name!r} stands its screws on a grid: the study's uniform task has none (e.g. {kind}), "
                         "and derives the grid from the data")
    if task.screw_poses.kind != kind:
        raise ValueError(f"task {task.name!r} varies the screw in {task.screw_poses.kind}, the data {data} in {kind}: "
                         f"give a task of the data's kind (e.g. {kind})")
    return task


def _sizes(sizes: tuple[Size, ...], held: int, say: Callable[[str], None]) -> list[int]:
    resolved = []
    for size in sizes:
        n = held if size == "all" else size
        if n > held:
            say(f"[xy-study] size {n:,} skipped: the dataset holds the first {held:,} samples of its order so far")
        elif n not in resolved:
            resolved.append(n)
    return resolved


def _slug(name: str) -> str:
    return "-".join("".join(c if c.isalnum() else " " for c in name.lower()).split())


def _ids_digest(subset: Dataset) -> str:
    return hashlib.sha256(np.ascontiguousarray(subset.sample_ids, dtype=np.int64).tobytes()).hexdigest()


def _train(stages: StageLog, study: XyStudyConfig, subset: Dataset, inputs: tuple[str, ...], unseen: Path | None,
           model_dir: Path, label: str, progress: bool) -> TrainingReport:
    overrides = [*study.training_overrides, f"ensemble={study.ensemble}", f"features.inputs=[{','.join(inputs)}]"]
    config = load_training_config(study.training, overrides=overrides)
    stage_inputs = {"sample_ids": _ids_digest(subset), "unseen": None if unseen is None else str(unseen),
                    "config": config.model_dump(mode="json")}
    sets = " ".join(f"--set {o}" for o in overrides)
    command = (f"forcealign train --data {subset.folder} --subset {len(subset)} --out {model_dir} "
               f"--preset {study.training} {sets}" + (f" --unseen {unseen}" if unseen else ""))
    name = f"train {label}"

    def work():
        if stages.unchanged(name, stage_inputs) and (model_dir / REPORT_FILE).is_file():
            return TrainingReport.model_validate_json((model_dir / REPORT_FILE).read_text()), False
        from forcealign.learn.train import train  # torch loads only when a model is trained

        # A model trained from other data or settings: it and the evaluations made with it go.
        shutil.rmtree(model_dir, ignore_errors=True)
        return train(subset, model_dir, config, unseen=unseen, task=label, progress=progress, log=None), True

    return stages.run(name, command, work, inputs=stage_inputs)


def _evaluate(stages: StageLog, study: XyStudyConfig, task: TaskSpec, model_dir: Path, name: str, workers: int,
              progress: bool, say: Callable[[str], None]) -> EvaluationSummary:
    folder = model_dir / f"eval-{task.name}"
    command = (f"forcealign evaluate --model {model_dir} --task {task.name} --trials {study.trials} "
               f"--seed {study.seed} --out {folder}")
    card = hashlib.sha256((model_dir / CARD_FILE).read_bytes()).hexdigest()
    inputs = {**task.trial_fields(), "fastening": study.fastening.model_dump(mode="json"), "model": card,
              "seed": study.seed, "trials": study.trials}
    stage = f"evaluate {name}"

    def work():
        done = folder.exists()
        chosen = registry.method("paper", model_dir, fastening=study.fastening)
        summary = evaluate(chosen.predictor, task, folder, trials=study.trials, workers=workers, seed=study.seed,
                           scenario=chosen.scenario, fastening=chosen.fastening, progress=progress, log=say)
        return summary, not done

    return stages.run(stage, command, work, inputs=inputs)


def _ceilings(
    wrench_map: Dataset, study: XyStudyConfig
) -> tuple[Ceiling, Ceiling | None, tuple[SpacingRow, ...] | None]:
    """The ceiling with exact readings, with sensor noise (if configured), and from sparser grids
    (each step only where at least 8 points per axis remain)."""
    arrays = wrench_map.arrays(["wrench", "misalignment"])
    wrench, misalignment = arrays["wrench"], arrays["misalignment"]
    clearance = recorded_scenario(wrench_map.info.scenario).fastener.clearance / 2
    exact = knn_ceiling(wrench, misalignment, clearance, study.ceiling_ks)
    noisy = None
    if study.ceiling_noise is not None:
        force, torque = study.ceiling_noise
        noisy = knn_ceiling(wrench, misalignment, clearance, study.ceiling_ks, noise_std=(force,) * 3 + (torque,) * 3)
    steps = tuple(n for n in (2, 3, 4, 6) if len(wrench) >= (8 * n) ** 2)
    return exact, noisy, thinned_ceilings(wrench, misalignment, clearance, steps) if steps else None
