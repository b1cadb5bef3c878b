"""``forcealign reproduce``: collect -> train -> evaluate for the paper's three tasks, then one report.

    <out>/data/<preset>/       Table I datasets (train and unseen per task)
    <out>/models/<task>/       trained ensembles, loss curves (Table II, Figure 4)
    <out>/evaluations/<task>/  fastening trials and their summary (Table III)
    <out>/xy-study/            the x-y row taken apart (pipeline.xy_study), where the scale asks for it
    <out>/figures/             figure2.png, figure3.png, figure4.png (and the study's figures)
    <out>/recordings/          Meshcat recordings of one successful and one failed fastening
    <out>/report.md, report.html, reproduce.json

Every stage resumes: collection and evaluation skip what their journals hold,
training and figures are reused when their inputs are unchanged, so rerunning
the same command after an interruption finishes the job without redoing it.
"""

from __future__ import annotations

import platform
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Literal

from forcealign.data import CollectReport, collect, preset
from forcealign.data.info import read_info
from forcealign.evaluate import EvaluationSummary, evaluate, read_results, training_scenario
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.episode import FasteningSimulator
from forcealign.fasten.predictors import learned_predictor
from forcealign.fasten.records import TrialResult
from forcealign.fasten.tasks import TaskSpec, load_task, make_trial
from forcealign.learn import TrainingReport, load_training_config, train
from forcealign.learn.train import REPORT_FILE
from forcealign.pipeline.xy_study import XyStudy
from forcealign.pipeline.xy_study import run as run_xy_study
from forcealign.reports.figures import loss_figure, probe_figures
from forcealign.visualization import local_meshcat
from forcealign.reports.report import render_html, render_markdown
from forcealign.reports.reproduction_report import Recording, Reproduction, build_report
from forcealign.pipeline.scales import ReproduceScale, load_scale
from forcealign.pipeline.stages import StageLog

TASKS = ("fixed", "xy", "xyt")
SEED = 0
Backend = Literal["process", "ray"]


def reproduce(
    scale: str | ReproduceScale = "demo",
    out_dir: str | Path = "report",
    workers: int = 2,
    backend: Backend = "process",
    address: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
) -> Reproduction:
    """Run (or resume) the whole reproduction into ``out_dir`` and write ``report.md`` / ``report.html``.

    ``backend`` and ``address`` choose where the datasets are collected (a Ray
    cluster for the ``paper`` scale); training and the fastening evaluation run
    locally, the evaluation on ``workers`` processes.
    """
    chosen = load_scale(scale) if isinstance(scale, str) else scale
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stages = StageLog(out, chosen.model_dump(mode="json", exclude={"description"}))
    say = log or (lambda _: None)
    flags = f"--workers {workers} --backend {backend}" + (f" --address {address}" if address else "")

    collected: dict[str, CollectReport] = {}
    trained: dict[str, TrainingReport] = {}
    summaries: dict[str, EvaluationSummary] = {}
    for name in TASKS:
        task = load_task(name)
        for dataset in (task.datasets.train, task.datasets.unseen):
            say(f"[collect] {dataset} at scale {chosen.dataset_scale(dataset):g}")
            collected[dataset] = _collect(stages, chosen, dataset, out, workers, backend, address, progress, flags)
        say(f"[train] {name}")
        trained[name] = _train(stages, chosen, task, out, progress)
        say(f"[evaluate] {name}: {chosen.trials} trials")
        summaries[name] = _evaluate(stages, chosen, task, out, workers, progress, say)

    study = None
    if chosen.xy_study is not None:
        study = _xy_study(stages, chosen, out, collected, workers, backend, address, progress, flags, say)

    figures = out / "figures"
    probe_scenario = preset(load_task(TASKS[0]).datasets.train).with_overrides(list(chosen.overrides)).scenario_config()
    say("[figures] 2 (one probe), 3 (x sweep), 4 (loss curves)")
    stages.run(
        "figures 2-3",
        None,
        lambda: (None, _probe_figures(stages, probe_scenario, figures)),
        inputs=probe_scenario.model_dump(mode="json"),
    )
    stages.run("figure 4", None, lambda: (loss_figure(_model_dirs(out), figures / "figure4.png"), True))
    say("[recordings] one successful and one failed fastening")
    recordings = stages.run("recordings", None, lambda: (_record(out, summaries), True))

    reproduction = Reproduction(
        scale=chosen,
        out_dir=out,
        command=f"forcealign reproduce --scale {chosen.name} --out {out} {flags}",
        versions=_versions(),
        stages=stages.stages,
        collected=collected,
        trained=trained,
        summaries=summaries,
        recordings=recordings,
        study=study,
    )
    blocks = build_report(reproduction)
    (out / "report.md").write_text(render_markdown(blocks))
    (out / "report.html").write_text(render_html(blocks, out, f"forcealign reproduction ({chosen.name})"))
    say(f"wrote {out / 'report.md'} and {out / 'report.html'}")
    return reproduction


def _collect(stages, scale, name, out, workers, backend, address, progress, flags) -> CollectReport:
    spec = preset(name, scale.dataset_scale(name)).with_overrides(list(scale.overrides))
    folder = out / "data" / name
    sets = "".join(f" --set {o}" for o in scale.overrides)
    command = f"forcealign collect --preset {name} --scale {scale.dataset_scale(name):g}{sets} --out {folder} {flags}"

    def work():
        report = collect(spec, folder, workers=workers, backend=backend, address=address, progress=progress)
        return report, report.simulated > 0

    return stages.run(f"collect {name}", command, work)


def _train(stages, scale, task: TaskSpec, out, progress) -> TrainingReport:
    data, unseen = out / "data" / task.datasets.train, out / "data" / task.datasets.unseen
    model_dir = out / "models" / task.name
    overrides = scale.training_overrides(task.training)
    config = load_training_config(task.training, overrides=overrides)
    inputs = {"train": _identity(data), "unseen": _identity(unseen), "config": config.model_dump(mode="json")}
    sets = "".join(f" --set {o}" for o in overrides)
    command = f"forcealign train --data {data} --unseen {unseen} --out {model_dir} --preset {task.training}{sets}"
    name = f"train {task.name}"

    def work():
        if stages.unchanged(name, inputs) and (model_dir / REPORT_FILE).is_file():
            return TrainingReport.model_validate_json((model_dir / REPORT_FILE).read_text()), False
        return train(data, model_dir, config, unseen=unseen, task=task.name, progress=progress, log=None), True

    return stages.run(name, command, work, inputs=inputs)


def _xy_study(stages, scale, out, collected, workers, backend, address, progress, flags, say) -> XyStudy:
    """Collect the study's grid set and wrench map (unless a task already did) and run the study."""
    chosen = scale.xy_study
    for name in filter(None, (chosen.dataset, chosen.wrench_map)):
        if name not in collected:
            say(f"[collect] {name} at scale {scale.dataset_scale(name):g}")
            collected[name] = _collect(stages, scale, name, out, workers, backend, address, progress, flags)
    config = chosen.study
    overrides = [f"epochs={scale.epochs[config.training]}"] if config.training in scale.epochs else []
    config = config.model_copy(update={"training_overrides": (*config.training_overrides, *overrides)})
    say(f"[xy-study] {chosen.dataset}: sizes {', '.join(map(str, config.sizes))}, {config.trials} trials per model and task")
    return run_xy_study(
        data=out / "data" / chosen.dataset, out=out / "xy-study", study=config,
        unseen=out / "data" / load_task("xy").datasets.unseen,
        wrench_map=None if chosen.wrench_map is None else out / "data" / chosen.wrench_map,
        workers=workers, progress=progress, log=say,
    )


def _identity(folder: Path) -> dict:
    """What a training run read: the dataset's spec and how many rows it held."""
    info = read_info(folder)
    return {"spec": info.spec.model_dump(mode="json"), "counts": info.counts.model_dump(mode="json")}


def _evaluate(stages, scale, task: TaskSpec, out, workers, progress, say) -> EvaluationSummary:
    model_dir, folder = out / "models" / task.name, out / "evaluations" / task.name
    command = (
        f"forcealign evaluate --model {model_dir} --task {task.name} --trials {scale.trials} "
        f"--workers {workers} --out {folder} --seed {SEED}"
    )

    def work():
        before = len(read_results(folder)) if folder.exists() else 0
        summary = evaluate(model_dir, task, folder, trials=scale.trials, workers=workers, seed=SEED,
                           progress=progress, log=say)
        return summary, before < scale.trials

    return stages.run(f"evaluate {task.name}", command, work)


def _probe_figures(stages: StageLog, scenario, figures: Path) -> bool:
    paths = (figures / "figure2.png", figures / "figure3.png")
    if stages.unchanged("figures 2-3", scenario.model_dump(mode="json")) and all(p.is_file() for p in paths):
        return False
    probe_figures(scenario, *paths)
    return True


def _model_dirs(out: Path) -> dict[str, Path]:
    return {name: out / "models" / name for name in TASKS}


def _pick(out: Path, summaries: dict[str, EvaluationSummary]) -> dict[str, tuple[str, TrialResult]]:
    """A success that needed a re-alignment if there is one (it shows the whole loop), and a failure
    that is not a solver crash if there is one, searched from the hardest task down."""
    results = {name: sorted(read_results(out / "evaluations" / name).values(), key=lambda r: r.trial_id)
               for name in TASKS}
    trials = {name: [r for r in results[name] if r.trial_id < summaries[name].trials] for name in TASKS}
    picked: dict[str, tuple[str, TrialResult]] = {}
    for wanted in (lambda r: r.success and r.attempts > 1, lambda r: r.success):
        found = next(((n, r) for n in TASKS for r in trials[n] if wanted(r)), None)
        if found and "success" not in picked:
            picked["success"] = found
    for wanted in (lambda r: not r.success and r.status == "ok", lambda r: not r.success):
        found = next(((n, r) for n in reversed(TASKS) for r in trials[n] if wanted(r)), None)
        if found and "failure" not in picked:
            picked["failure"] = found
    return picked


def _record(out: Path, summaries: dict[str, EvaluationSummary]) -> list[Recording]:
    """Replay the picked trials with a Meshcat recording attached (localhost only) and save each as static HTML."""
    recordings = []
    for role, (name, evaluated) in _pick(out, summaries).items():
        model_dir = out / "models" / name
        scenario = training_scenario(model_dir)
        meshcat = local_meshcat()
        simulator = FasteningSimulator(scenario, FasteningConfig(), learned_predictor(str(model_dir)), meshcat=meshcat)
        trial = make_trial(load_task(name), evaluated.trial_id, SEED, scenario.scene.screw_pose)
        replayed = simulator.run(trial)
        path = out / "recordings" / f"fastening_{role}.html"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(meshcat.StaticHtml())
        recordings.append(Recording(role, name, path, evaluated, replayed))
    return recordings


def _versions() -> dict[str, str]:
    found = {"python": platform.python_version(), "machine": f"{platform.machine()}, {platform.system()}"}
    for package in ("forcealign", "drake", "torch", "numpy"):
        try:
            found[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            found[package] = "not installed"
    return found
