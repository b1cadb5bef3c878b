"""``forcealign reproduce``: collect -> train -> evaluate for the paper's three tasks, then one report.

    <out>/data/<preset>/                 Table I datasets (train and unseen per task), the scan sets
    <out>/models/<task>/                 the paper's trained ensembles, loss curves (Table II, Figure 4)
    <out>/models/scan-coarse, scan-fine/ scan and turn's two scan models
    <out>/evaluations/<task>/            the paper's method: fastening trials and their summary (Table III)
    <out>/evaluations/<task>-scan-turn/  scan and turn on the same trials
    <out>/evaluations/ablation/<variant>/ scan and turn without its fine model, without its turn
    <out>/xy-study/                      the x-y row taken apart (pipeline.xy_study), where the scale asks for it
    <out>/figures/                       figure2-4.png, the scan, offsets and descents figures, the study's
    <out>/recordings/                    Meshcat recordings of fastening trials, both methods
    <out>/report.md, report.html, reproduce.json

Every stage resumes: collection and evaluation skip what their journals hold,
training and figures are reused when their inputs are unchanged, so rerunning
the same command after an interruption finishes the job without redoing it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Literal

from forcealign.data import CollectReport, collect, preset
from forcealign.data.info import read_info
from forcealign.evaluate import EvaluationSummary, evaluate, read_results, summarise_first, training_scenario
from forcealign.fasten import registry
from forcealign.fasten.config import FasteningConfig, StrategyName
from forcealign.fasten.episode import FasteningSimulator
from forcealign.fasten.records import TrialResult
from forcealign.fasten.tasks import TaskSpec, load_task, make_trial
from forcealign.learn import TrainingReport, load_training_config, train
from forcealign.learn.train import REPORT_FILE
from forcealign.pipeline.scales import ReproduceScale, ScanTurnScale, load_scale
from forcealign.pipeline.stages import StageLog
from forcealign.pipeline.xy_study import XyStudy
from forcealign.pipeline.xy_study import run as run_xy_study
from forcealign.provenance import package_versions
from forcealign.reports.figures import loss_figure
from forcealign.reports.plots import plot_scans, plot_sweep, plot_wrench_series
from forcealign.reports.report import render_html, render_markdown
from forcealign.reports.reproduction_report import Recording, Reproduction, build_report
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.sim.episode import ProbeRequest, ProbeSimulator
from forcealign.sim.sweep import sweep
from forcealign.visualization import local_meshcat, write_recording

TASKS = ("fixed", "xy", "xyt")
SEED = 0
Backend = Literal["process", "ray"]
# Figure 2 shows "a misaligned screw"; 3 mm in x is a miss by twice the per-side clearance.
FIGURE2_MISALIGNMENT = PlanarPose(x=0.003)
# Figure 3's sweep: the training range in x, 11 points as the small sets' grids.
FIGURE3_RANGE, FIGURE3_STEPS = (-0.015, 0.015), 11
# The scan figure: a centred bit turned off the head, small and large offsets, a turned and offset one.
SCAN_FIGURE_MISALIGNMENTS = (
    PlanarPose(theta=math.radians(20.0)),
    PlanarPose(x=0.003),
    PlanarPose(x=-0.002, y=-0.006, theta=math.radians(-10.0)),
    PlanarPose(x=0.009, y=0.007, theta=math.radians(25.0)),
)
ABLATION_VARIANTS: dict[str, tuple[bool, list[str]]] = {  # variant -> (fine model used, strategy overrides)
    "coarse-only": (False, []),
    "no-turn": (True, ["turn=false"]),
}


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

    methods: dict[StrategyName, dict[str, EvaluationSummary]] = {"paper": summaries}
    ablation: dict[str, EvaluationSummary] = {}
    scan_scenario = None
    if chosen.scan_turn is not None:
        scan = chosen.scan_turn
        for dataset in scan.datasets():
            say(f"[collect] {dataset} at scale {chosen.dataset_scale(dataset):g}")
            collected[dataset] = _collect(stages, chosen, dataset, out, workers, backend, address, progress, flags)
        for role, (data, unseen) in (("coarse", (scan.coarse, scan.coarse_unseen)), ("fine", (scan.fine, scan.fine_unseen))):
            say(f"[train] scan-{role}")
            trained[f"scan-{role}"] = _train_model(stages, chosen, f"scan-{role}", data, unseen, scan.training, out, progress)
        scan_scenario = training_scenario(out / "models" / "scan-coarse")
        methods["scan-turn"] = {}
        for name in TASKS:
            say(f"[evaluate] {name}, scan and turn: {chosen.trials} trials")
            methods["scan-turn"][name] = _evaluate_scan_turn(stages, chosen, load_task(name), out, workers, progress, say)
        if scan.ablation_trials > 0:
            ablation = _ablation(stages, chosen, scan, out, workers, progress, say)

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
    if scan_scenario is not None:
        say("[figures] one scan over the head's outline")
        stages.run(
            "scan figure",
            None,
            lambda: (None, _scan_figure(stages, scan_scenario, figures / "scans.png")),
            inputs=scan_scenario.model_dump(mode="json"),
        )
    say("[recordings] fastening trials of each method")
    results = _trial_results(out, methods)
    recordings = stages.run("recordings", None, lambda: (_record(out, results, scan_scenario), True))

    reproduction = Reproduction(
        scale=chosen,
        out_dir=out,
        command=f"forcealign reproduce --scale {chosen.name} --out {out} {flags}",
        versions=package_versions(),
        stages=stages.stages,
        collected=collected,
        trained=trained,
        methods=methods,
        results=results,
        ablation=ablation,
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
    return _train_model(stages, scale, task.name, task.datasets.train, task.datasets.unseen, task.training, out, progress)


def _train_model(stages, scale, model: str, train_set: str, unseen_set: str, training: str, out, progress) -> TrainingReport:
    """Train ``<out>/models/<model>`` on two collected datasets, unless it was, from the same inputs."""
    data, unseen = out / "data" / train_set, out / "data" / unseen_set
    model_dir = out / "models" / model
    overrides = scale.training_overrides(training)
    config = load_training_config(training, overrides=overrides)
    inputs = {"train": _identity(data), "unseen": _identity(unseen), "config": config.model_dump(mode="json")}
    sets = "".join(f" --set {o}" for o in overrides)
    command = f"forcealign train --data {data} --unseen {unseen} --out {model_dir} --preset {training}{sets}"
    name = f"train {model}"

    def work():
        if stages.unchanged(name, inputs) and (model_dir / REPORT_FILE).is_file():
            return TrainingReport.model_validate_json((model_dir / REPORT_FILE).read_text()), False
        return train(data, model_dir, config, unseen=unseen, task=model, progress=progress, log=None), True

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


def _evaluation_folder(out: Path, method: str, task: str) -> Path:
    return out / "evaluations" / (task if method == "paper" else f"{task}-{method}")


def _run_evaluation(stages, stage, command, factory, task: TaskSpec, folder, trials, workers, progress, say,
                    scenario: ScenarioConfig | None = None, fastening: FasteningConfig | None = None) -> EvaluationSummary:
    """One evaluation as a stage: it did work if the folder lacked some of the ``trials``."""

    def work():
        before = len(read_results(folder)) if folder.exists() else 0
        summary = evaluate(factory, task, folder, trials=trials, workers=workers, seed=SEED, scenario=scenario,
                           fastening=fastening, progress=progress, log=say)
        return summary, before < trials

    return stages.run(stage, command, work)


def _evaluate(stages, scale, task: TaskSpec, out, workers, progress, say) -> EvaluationSummary:
    model_dir, folder = out / "models" / task.name, _evaluation_folder(out, "paper", task.name)
    command = (
        f"forcealign evaluate --model {model_dir} --task {task.name} --trials {scale.trials} "
        f"--workers {workers} --out {folder} --seed {SEED}"
    )
    return _run_evaluation(stages, f"evaluate {task.name}", command, model_dir, task, folder, scale.trials, workers,
                           progress, say)


def _scan_predictor(out: Path, strategy, fine: bool = True):
    models = out / "models"
    return registry.predictor_for(
        strategy, str((models / "scan-coarse").resolve()), str((models / "scan-fine").resolve()) if fine else None
    )


def _evaluate_scan_turn(stages, scale, task: TaskSpec, out, workers, progress, say) -> EvaluationSummary:
    """Scan and turn on the paper's method's trials (same seed and count) of ``task``."""
    models, folder = out / "models", _evaluation_folder(out, "scan-turn", task.name)
    strategy = registry.load("scan-turn")
    command = (
        f"forcealign evaluate --strategy scan-turn --model {models / 'scan-coarse'} --fine-model {models / 'scan-fine'} "
        f"--task {task.name} --trials {scale.trials} --workers {workers} --out {folder} --seed {SEED}"
    )
    return _run_evaluation(stages, f"evaluate {task.name} scan-turn", command, _scan_predictor(out, strategy), task, folder,
                           scale.trials, workers, progress, say, scenario=training_scenario(models / "scan-coarse"),
                           fastening=FasteningConfig(strategy=strategy.config))


def _ablation(stages, scale, scan: ScanTurnScale, out, workers, progress, say) -> dict[str, EvaluationSummary]:
    """What each ingredient of scan and turn buys, on the first ``ablation_trials`` x-y-theta
    trials: the full strategy and the paper's method are those trials of the main
    evaluations; each variant leaves one ingredient out."""
    task = load_task("xyt")
    trials = min(scan.ablation_trials, scale.trials)
    rows = {
        "scan and turn": summarise_first(_evaluation_folder(out, "scan-turn", "xyt"), task, trials),
        "the paper's method": summarise_first(_evaluation_folder(out, "paper", "xyt"), task, trials),
    }
    scenario = training_scenario(out / "models" / "scan-coarse")
    for variant, (fine, overrides) in ABLATION_VARIANTS.items():
        strategy = registry.load("scan-turn", overrides=overrides)
        say(f"[ablation] {variant}: {trials} x-y-theta trials")
        rows[variant] = _run_evaluation(
            stages, f"ablation {variant}", None, _scan_predictor(out, strategy, fine), task,
            out / "evaluations" / "ablation" / variant, trials, workers, progress, say, scenario=scenario,
            fastening=FasteningConfig(strategy=strategy.config),
        )
    return rows


def _probe_figures(stages: StageLog, scenario: ScenarioConfig, figures: Path) -> bool:
    paths = (figures / "figure2.png", figures / "figure3.png")
    if stages.unchanged("figures 2-3", scenario.model_dump(mode="json")) and all(p.is_file() for p in paths):
        return False
    simulator = ProbeSimulator(scenario)  # built once for both figures
    plot_wrench_series(simulator.run(ProbeRequest(FIGURE2_MISALIGNMENT)), paths[0])
    plot_sweep(sweep(simulator, "x", *FIGURE3_RANGE, FIGURE3_STEPS), "x", paths[1])
    return True


def _scan_figure(stages: StageLog, scenario: ScenarioConfig, path: Path) -> bool:
    if stages.unchanged("scan figure", scenario.model_dump(mode="json")) and path.is_file():
        return False
    simulator = ProbeSimulator(scenario)
    plot_scans([simulator.run(ProbeRequest(m)) for m in SCAN_FIGURE_MISALIGNMENTS], scenario.fastener, path)
    return True


def _model_dirs(out: Path) -> dict[str, Path]:
    return {name: out / "models" / name for name in TASKS}


def _trial_results(out: Path, methods: dict[str, dict[str, EvaluationSummary]]) -> dict[str, dict[str, list[TrialResult]]]:
    """method -> task -> the trials each summary counts, by trial id: read once, for the
    recordings and the report's figures."""
    return {
        method: {
            task: sorted((r for r in read_results(_evaluation_folder(out, method, task)).values() if r.trial_id < s.trials),
                         key=lambda r: r.trial_id)
            for task, s in summaries.items()
        }
        for method, summaries in methods.items()
    }


def _pick(results: dict[str, dict[str, list[TrialResult]]]) -> list[tuple[str, str, str, TrialResult]]:
    """(method, role, task, trial) to record: for each method a success that needed a
    re-alignment if there is one (it shows the whole loop), and a failure that is not a
    solver crash if there is one, searched from the hardest task down."""
    picked = []
    for method, trials in results.items():
        for role, wanted_in_order, order in (
            ("success", (lambda r: r.success and r.attempts > 1, lambda r: r.success), TASKS),
            ("failure", (lambda r: not r.success and r.status == "ok", lambda r: not r.success), tuple(reversed(TASKS))),
        ):
            for wanted in wanted_in_order:
                found = next(((n, r) for n in order for r in trials.get(n, []) if wanted(r)), None)
                if found:
                    picked.append((method, role, *found))
                    break
    return picked


def _record(out: Path, results, scan_scenario: ScenarioConfig | None) -> list[Recording]:
    """Replay the picked trials with a Meshcat recording attached (localhost only) and save each as static HTML."""
    recordings = []
    for method, role, name, evaluated in _pick(results):
        strategy = registry.load(method)
        if method == "paper":
            model_dir = out / "models" / name
            scenario, factory = training_scenario(model_dir), registry.predictor_for(strategy, str(model_dir))
        else:
            scenario, factory = scan_scenario, _scan_predictor(out, strategy)
        meshcat = local_meshcat()
        simulator = FasteningSimulator(scenario, FasteningConfig(strategy=strategy.config), factory(), meshcat=meshcat)
        replayed = simulator.run(make_trial(load_task(name), evaluated.trial_id, SEED, scenario.scene.screw_pose))
        path = write_recording(meshcat, out / "recordings" / f"fastening_{method}_{role}.html")
        recordings.append(Recording(role, name, path, evaluated, replayed, method))
    return recordings
