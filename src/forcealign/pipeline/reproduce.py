"""``forcealign reproduce``: collect -> train -> evaluate for the paper's three tasks, then one report.

    <out>/data/<preset>/                 Table I datasets (train and unseen per task), the scan sets
    <out>/models/<task>/                 the paper's trained ensembles, loss curves (Table II, Figure 4)
    <out>/models/scan-coarse, scan-fine/ scan and turn's two scan models
    <out>/evaluations/<task>/            the paper's method: fastening trials and their summary (Table III)
    <out>/evaluations/<task>-scan-turn/  scan and turn on the same trials
    <out>/evaluations/ablation/<variant>/ scan and turn without its fine model, without its turn
    <out>/xy-study/                      the x-y row taken apart (pipeline.xy_study), where the scale asks for it
    <out>/figures/                       figure2.json, figure3.json, scans.json: the probes those figures show
                                         (the report draws its figures beside them)
    <out>/recordings/                    Meshcat recordings of fastening trials, both methods
    <out>/reproduce.json                 the stage log

:func:`run` returns everything the report shows as one :class:`Reproduction`;
``reports.reproduction_report.write_report`` draws the figures (figure2-4.png, the scan,
offsets and descents figures, the study's) and writes ``report.md`` and ``report.html``.

Every stage resumes: collection and evaluation skip what their journals hold,
training and the figures' probes are reused when their inputs are unchanged, so
rerunning the same command after an interruption finishes the job without redoing it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from forcealign.control.record import ProbeResult
from forcealign.data import CollectReport, collect, preset
from forcealign.evaluate import EvaluationSummary, read_results, summarise_first
from forcealign.fasten import registry
from forcealign.fasten.records import TrialResult
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.fasten.tasks import TaskSpec, load_task, make_trial
from forcealign.learn import TrainingReport, load_training_config
from forcealign.learn.plots import CURVES_JSON
from forcealign.parallel import Backend
from forcealign.pipeline.records import FigureData, Recording, Reproduction, read_probes, write_probes
from forcealign.pipeline.robustness import MethodSetup, Row
from forcealign.pipeline.robustness import run as run_robustness
from forcealign.pipeline.scales import ReproduceScale, RobustnessScale, ScanTurnScale, XyStudyScale, load_scale
from forcealign.pipeline.stage_runs import evaluation_stage, train_stage
from forcealign.pipeline.stages import StageLog
from forcealign.pipeline.xy_study import XyStudy, load_wrench_map
from forcealign.pipeline.xy_study import run as run_xy_study
from forcealign.provenance import package_versions
from forcealign.scenario import PlanarAxis, PlanarPose, ScenarioConfig
from forcealign.sim import engines
from forcealign.sim.episode import ProbeRequest, SimulatedRobot
from forcealign.sim.sweep import sweep
from forcealign.visualization import head_top, local_meshcat, write_recording

TASKS = ("fixed", "xy", "xyt")
SEED = 0
# Figure 2 shows "a misaligned screw"; 3 mm in x is a miss by twice the per-side clearance.
FIGURE2_MISALIGNMENT = PlanarPose(x=0.003)
# Figure 3's sweep: the training range in x, 11 points as the small sets' grids.
FIGURE3_AXIS: PlanarAxis = "x"
FIGURE3_RANGE, FIGURE3_STEPS = (-0.015, 0.015), 11
# The scan figure: a centred bit turned off the head, small and large offsets, a turned and offset one.
SCAN_FIGURE_MISALIGNMENTS = (
    PlanarPose(theta=math.radians(20.0)),
    PlanarPose(x=0.003),
    PlanarPose(x=-0.002, y=-0.006, theta=math.radians(-10.0)),
    PlanarPose(x=0.009, y=0.007, theta=math.radians(25.0)),
)
# The figures' probes, under <out>/figures/.
FIGURE2_DATA, FIGURE3_DATA, SCAN_FIGURE_DATA = "figure2.json", "figure3.json", "scans.json"
ABLATION_VARIANTS: dict[str, tuple[bool, list[str]]] = {  # variant -> (fine model used, strategy overrides)
    "coarse-only": (False, []),
    "no-turn": (True, ["turn=false"]),
}


@dataclass(frozen=True)
class RunContext:
    """What every stage of one reproduction shares: its stage log, scale, folder and how it runs."""

    stages: StageLog
    scale: ReproduceScale
    out: Path
    workers: int
    backend: Backend
    address: str | None
    progress: bool
    log: Callable[[str], None]
    flags: str  # the command's --workers, --backend and --address, as a stage's command repeats them

    @classmethod
    def start(cls, scale: str | ReproduceScale, out: Path, workers: int, backend: Backend, address: str | None, progress: bool,
              log: Callable[[str], None] | None) -> RunContext:
        """Open (or reopen) ``out`` for ``scale``: a folder holding another scale is refused."""
        chosen = load_scale(scale) if isinstance(scale, str) else scale
        out.mkdir(parents=True, exist_ok=True)
        return cls(
            stages=StageLog(out, chosen.model_dump(mode="json", exclude={"description"})), scale=chosen, out=out,
            workers=workers, backend=backend, address=address, progress=progress, log=log or (lambda _: None),
            flags=f"--workers {workers} --backend {backend}" + (f" --address {address}" if address else ""),
        )

    @property
    def command(self) -> str:
        return f"forcealign reproduce --scale {self.scale.name} --out {self.out} {self.flags}"


def run(
    *,
    scale: str | ReproduceScale,
    out: str | Path,
    workers: int = 2,
    backend: Backend = "process",
    address: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
) -> Reproduction:
    """Run (or resume) the whole reproduction into ``out``; everything its report shows comes back.

    ``backend`` and ``address`` choose where the datasets are collected (a Ray
    cluster for the ``paper`` scale); training and the fastening evaluation run
    locally, the evaluation on ``workers`` processes.
    """
    ctx = RunContext.start(scale, Path(out), workers, backend, address, progress, log)
    collected: dict[str, CollectReport] = {}
    trained: dict[str, TrainingReport] = {}
    methods = {"paper": _paper_method(ctx, collected, trained)}
    ablation: dict[str, EvaluationSummary] = {}
    scan_scenario = None
    if ctx.scale.scan_turn is not None:
        methods["scan-turn"], ablation, scan_scenario = _scan_and_turn(ctx, ctx.scale.scan_turn, collected, trained)
    robustness = [] if ctx.scale.robustness is None else _robustness(ctx, ctx.scale.robustness)
    study = None if ctx.scale.xy_study is None else _xy_study(ctx, ctx.scale.xy_study, collected)
    figures = _figure_data(ctx, scan_scenario)
    ctx.log("[recordings] fastening trials of each method")
    results = _trial_results(ctx.out, methods)
    recordings = ctx.stages.run("recordings", None, lambda: (_record(ctx.out, results), True))
    return Reproduction(
        scale=ctx.scale, out_dir=ctx.out, command=ctx.command, versions=package_versions(), stages=ctx.stages.stages,
        collected=collected, trained=trained, methods=methods, results=results, recordings=recordings, figures=figures,
        ablation=ablation, study=study, study_wrench_map=None if study is None else load_wrench_map(study), robustness=robustness,
    )


def _paper_method(ctx: RunContext, collected: dict[str, CollectReport], trained: dict[str, TrainingReport]) -> dict[str, EvaluationSummary]:
    """Each task's two datasets, its model and its evaluation (Tables I-III); fills ``collected`` and ``trained``."""
    summaries = {}
    for name in TASKS:
        task = load_task(name)
        datasets, training = task.reproduced()
        for dataset in (datasets.train, datasets.unseen):
            collected[dataset] = _collect(ctx, dataset)
        ctx.log(f"[train] {name}")
        trained[name] = _train_model(ctx, name, datasets.train, datasets.unseen, training)
        ctx.log(f"[evaluate] {name}: {ctx.scale.trials} trials")
        summaries[name] = _evaluate(ctx, task)
    return summaries


def _scan_and_turn(
    ctx: RunContext, scan: ScanTurnScale, collected: dict[str, CollectReport], trained: dict[str, TrainingReport]
) -> tuple[dict[str, EvaluationSummary], dict[str, EvaluationSummary], ScenarioConfig]:
    """The scan sets and models, scan and turn on every task's trials and its ablation; its
    rows by task, the ablation's rows and its scenario. Fills ``collected`` and ``trained``."""
    for dataset in scan.datasets():
        collected[dataset] = _collect(ctx, dataset)
    for role, (data, unseen) in (("coarse", (scan.coarse, scan.coarse_unseen)), ("fine", (scan.fine, scan.fine_unseen))):
        ctx.log(f"[train] scan-{role}")
        trained[f"scan-{role}"] = _train_model(ctx, f"scan-{role}", data, unseen, scan.training)
    summaries = {}
    for name in TASKS:
        ctx.log(f"[evaluate] {name}, scan and turn: {ctx.scale.trials} trials")
        summaries[name] = _evaluate_scan_turn(ctx, load_task(name))
    ablation = _ablation(ctx, scan) if scan.ablation_trials > 0 else {}
    return summaries, ablation, _scan_turn(ctx.out).scenario


def _collect(ctx: RunContext, name: str) -> CollectReport:
    scale = ctx.scale
    ctx.log(f"[collect] {name} at scale {scale.dataset_scale(name):g}")
    spec = preset(name, scale.dataset_scale(name)).with_overrides(list(scale.overrides))
    folder = ctx.out / "data" / name
    sets = "".join(f" --set {o}" for o in scale.overrides)
    command = f"forcealign collect --preset {name} --scale {scale.dataset_scale(name):g}{sets} --out {folder} {ctx.flags}"

    def work():
        report = collect(spec, folder, workers=ctx.workers, backend=ctx.backend, address=ctx.address, progress=ctx.progress)
        return report, report.simulated > 0

    return ctx.stages.run(f"collect {name}", command, work)


def _train_model(ctx: RunContext, model: str, train_set: str, unseen_set: str, training: str) -> TrainingReport:
    """Train ``<out>/models/<model>`` on two collected datasets, unless it was, from the same inputs."""
    data, unseen = ctx.out / "data" / train_set, ctx.out / "data" / unseen_set
    model_dir = ctx.out / "models" / model
    overrides = ctx.scale.training_overrides(training)
    config = load_training_config(training, overrides=overrides)
    sets = "".join(f" --set {o}" for o in overrides)
    command = f"forcealign train --data {data} --unseen {unseen} --out {model_dir} --preset {training}{sets}"
    return train_stage(ctx.stages, f"train {model}", command, data, model_dir, config, unseen=unseen, task=model, progress=ctx.progress)


def _robustness(ctx: RunContext, chosen: RobustnessScale) -> list[Row]:
    """Both methods' x-y-theta models (the paper's, scan and turn's two) in each perturbed cell, on the same trials."""
    models, out = ctx.out / "models", ctx.out / "robustness"
    methods = [MethodSetup("paper", models / "xyt"), MethodSetup("scan-turn", models / "scan-coarse", models / "scan-fine")]
    names = " ".join(f"--perturb {name}" for name in chosen.perturbations)
    command = (
        f"forcealign robustness --out {out} --paper-model {models / 'xyt'} --scan-model {models / 'scan-coarse'} "
        f"--scan-fine-model {models / 'scan-fine'} {names} --level {chosen.level} --trials {chosen.trials} "
        f"--twice-trials {chosen.trials} --workers {ctx.workers} --seed {SEED}"
    )

    def work():
        before = {path.parent: len(read_results(path.parent)) for path in out.glob("*/*/*/trials.jsonl")}
        rows = run_robustness(out=out, methods=methods, perturbations=list(chosen.perturbations), levels=(chosen.level,),
                              task="xyt", trials=chosen.trials, twice_trials=chosen.trials, workers=ctx.workers, seed=SEED,
                              progress=ctx.progress, log=ctx.log)
        folders = [out / row.perturbation / row.level / row.method for row in rows]
        return rows, any(before.get(folder, 0) < chosen.trials for folder in folders)

    return ctx.stages.run("robustness", command, work)


def _xy_study(ctx: RunContext, chosen: XyStudyScale, collected: dict[str, CollectReport]) -> XyStudy:
    """Collect the study's grid set and wrench map (unless a task already did) and run the study."""
    for name in filter(None, (chosen.dataset, chosen.wrench_map)):
        if name not in collected:
            collected[name] = _collect(ctx, name)
    config = chosen.study
    overrides = [f"epochs={ctx.scale.epochs[config.training]}"] if config.training in ctx.scale.epochs else []
    config = config.model_copy(update={"training_overrides": (*config.training_overrides, *overrides)})
    ctx.log(f"[xy-study] {chosen.dataset}: sizes {', '.join(map(str, config.sizes))}, {config.trials} trials per model and task")
    return run_xy_study(
        data=ctx.out / "data" / chosen.dataset, out=ctx.out / "xy-study", study=config,
        unseen=ctx.out / "data" / load_task("xy").reproduced()[0].unseen,
        wrench_map=None if chosen.wrench_map is None else ctx.out / "data" / chosen.wrench_map,
        workers=ctx.workers, progress=ctx.progress, log=ctx.log,
    )


def _evaluation_folder(out: Path, method: str, task: str) -> Path:
    return out / "evaluations" / (task if method == "paper" else f"{task}-{method}")


def _run_evaluation(ctx: RunContext, stage: str, command: str | None, method: registry.Method, task: TaskSpec, folder: Path,
                    trials: int) -> EvaluationSummary:
    """One evaluation of this reproduction as a stage (seed :data:`SEED`)."""
    return evaluation_stage(ctx.stages, stage, command, method, task, folder, trials=trials, workers=ctx.workers, seed=SEED,
                            progress=ctx.progress, log=ctx.log)


def _evaluate(ctx: RunContext, task: TaskSpec) -> EvaluationSummary:
    model_dir, folder = ctx.out / "models" / task.name, _evaluation_folder(ctx.out, "paper", task.name)
    command = (
        f"forcealign evaluate --model {model_dir} --task {task.name} --trials {ctx.scale.trials} "
        f"--workers {ctx.workers} --out {folder} --seed {SEED}"
    )
    return _run_evaluation(ctx, f"evaluate {task.name}", command, registry.method("paper", model_dir), task, folder, ctx.scale.trials)


def _scan_turn(out: Path, fine: bool = True, overrides: list[str] | None = None) -> registry.Method:
    """Scan and turn with this reproduction's scan models (``fine`` False: the coarse one alone)."""
    models = out / "models"
    return registry.method("scan-turn", models / "scan-coarse", models / "scan-fine" if fine else None, strategy_overrides=overrides or [])


def _evaluate_scan_turn(ctx: RunContext, task: TaskSpec) -> EvaluationSummary:
    """Scan and turn on the paper's method's trials (same seed and count) of ``task``."""
    models, folder = ctx.out / "models", _evaluation_folder(ctx.out, "scan-turn", task.name)
    command = (
        f"forcealign evaluate --strategy scan-turn --model {models / 'scan-coarse'} --fine-model {models / 'scan-fine'} "
        f"--task {task.name} --trials {ctx.scale.trials} --workers {ctx.workers} --out {folder} --seed {SEED}"
    )
    return _run_evaluation(ctx, f"evaluate {task.name} scan-turn", command, _scan_turn(ctx.out), task, folder, ctx.scale.trials)


def _ablation(ctx: RunContext, scan: ScanTurnScale) -> dict[str, EvaluationSummary]:
    """What each ingredient of scan and turn buys, on the first ``ablation_trials`` x-y-theta
    trials: the full strategy and the paper's method are those trials of the main
    evaluations; each variant leaves one ingredient out."""
    task = load_task("xyt")
    trials = min(scan.ablation_trials, ctx.scale.trials)
    rows = {
        "scan and turn": summarise_first(_evaluation_folder(ctx.out, "scan-turn", "xyt"), task, trials),
        "the paper's method": summarise_first(_evaluation_folder(ctx.out, "paper", "xyt"), task, trials),
    }
    for variant, (fine, overrides) in ABLATION_VARIANTS.items():
        ctx.log(f"[ablation] {variant}: {trials} x-y-theta trials")
        rows[variant] = _run_evaluation(ctx, f"ablation {variant}", None, _scan_turn(ctx.out, fine, overrides), task,
                                        ctx.out / "evaluations" / "ablation" / variant, trials)
    return rows


def _figure_data(ctx: RunContext, scan_scenario: ScenarioConfig | None) -> FigureData:
    """The probes Figures 2 and 3 show (and the scan figure's, with scan and turn), simulated
    or reused from ``<out>/figures/``, and Figure 4's loss curves."""
    scenario = preset(load_task(TASKS[0]).reproduced()[0].train).with_overrides(list(ctx.scale.overrides)).scenario_config()
    ctx.log("[figures] 2 (one probe), 3 (x sweep), 4 (loss curves)")
    probes = _probe_stage(ctx, "figures 2-3", scenario, {
        FIGURE2_DATA: lambda simulator: [simulator.run(ProbeRequest(FIGURE2_MISALIGNMENT))],
        FIGURE3_DATA: lambda simulator: sweep(simulator, FIGURE3_AXIS, *FIGURE3_RANGE, FIGURE3_STEPS),
    })
    curves = ctx.stages.run("figure 4", None, lambda: (_loss_curves(ctx.out), True))
    scans = None
    if scan_scenario is not None:
        ctx.log("[figures] one scan over the head's outline")
        scans = _probe_stage(ctx, "scan figure", scan_scenario, {
            SCAN_FIGURE_DATA: lambda simulator: [simulator.run(ProbeRequest(m)) for m in SCAN_FIGURE_MISALIGNMENTS],
        })[SCAN_FIGURE_DATA]
    return FigureData(
        probe=probes[FIGURE2_DATA][0], sweep=probes[FIGURE3_DATA], sweep_axis=FIGURE3_AXIS, loss_curves=curves, scans=scans,
        fastener=None if scan_scenario is None else scan_scenario.fastener,
    )


def _probe_stage(ctx: RunContext, name: str, scenario: ScenarioConfig,
                 runs: dict[str, Callable[[SimulatedRobot], list[ProbeResult]]]) -> dict[str, list[ProbeResult]]:
    """Probes for the figures as a stage: each of ``runs`` (file -> its probes) on one simulator,
    stored as ``<out>/figures/<file>``, and read back from there while ``scenario`` is unchanged."""
    inputs = scenario.model_dump(mode="json")
    paths = {file: ctx.out / "figures" / file for file in runs}

    def work():
        stored = ctx.stages.unchanged(name, inputs) and all(path.is_file() for path in paths.values())
        if not stored:
            simulator = engines.simulator(scenario)  # built once for every run
            for file, probes in runs.items():
                write_probes(paths[file], probes(simulator))
        return {file: read_probes(path) for file, path in paths.items()}, not stored

    return ctx.stages.run(name, None, work, inputs=inputs)


def _loss_curves(out: Path) -> dict[str, list[dict[str, Any]]]:
    """Figure 4's curves: task -> each ensemble member's training and validation loss per epoch."""
    return {name: json.loads((out / "models" / name / CURVES_JSON).read_text())["members"] for name in TASKS}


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


def _record(out: Path, results: dict[str, dict[str, list[TrialResult]]]) -> list[Recording]:
    """Replay the picked trials with a Meshcat recording attached (localhost only) and save each as static HTML."""
    recordings = []
    for method, role, name, evaluated in _pick(results):
        chosen = registry.method("paper", out / "models" / name) if method == "paper" else _scan_turn(out)
        meshcat = local_meshcat()
        simulator = FasteningSimulator(chosen.scenario, chosen.fastening, chosen.predictor(), meshcat=meshcat)
        trial = make_trial(load_task(name), evaluated.trial_id, SEED, chosen.scenario.scene.screw_pose)
        replayed = simulator.run(trial)
        assert trial.true_pose is not None, "a simulated trial stands its screw somewhere"
        path = write_recording(
            meshcat, out / "recordings" / f"fastening_{method}_{role}.html", look_at=head_top(chosen.scenario, trial.true_pose)
        )
        recordings.append(Recording(role, name, path, evaluated, replayed, method))
    return recordings
