"""The ``forcealign`` command. Thin: every command checks its options, makes one library call and prints.

Only typer, pydantic and the small config modules load at start-up; each command imports
what it runs after its options are checked, so a bad value is refused in well under a
second. Every command is wrapped in :func:`forcealign.cli.errors.one_line_errors`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from typer.core import TyperGroup

from forcealign.cli.errors import UsageError, one_line_errors
from forcealign.fasten.config import ReferenceName, StrategyName
from forcealign.parallel import Backend
from forcealign.scenario import EngineName, PlanarAxis, PlanarPose, load_scenario
from forcealign.sim.faults import StationFaults


class _OneLineErrors(TyperGroup):
    """Click's own usage errors (a bad option value, a missing option) as one 'error:'
    line and exit status 2, like every other bad input, instead of a boxed message."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, windows_expand_args=windows_expand_args, **extra)
        except typer.Abort:
            typer.echo("error: aborted", err=True)
            code = 130
        except typer.TyperException as exc:  # typer's click: usage errors, bad parameters
            context = getattr(exc, "ctx", None)
            if type(exc).__name__ == "NoArgsIsHelpError" and context is not None:  # bare `forcealign`: the help
                typer.echo(context.get_help())
                code = 0
            else:
                message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
                typer.echo(f"error: {' '.join(message.replace('Value error, ', '').split())}", err=True)
                code = 2
        if standalone_mode:
            sys.exit(code or 0)
        return code


app = typer.Typer(cls=_OneLineErrors, add_completion=False, no_args_is_help=True, help="Find a screw by feel.")


def _option(help: str, *names: str):
    return typer.Option(*names, help=help)


# Options several commands share, one line each where a command declares them.
ConfigOption = Annotated[Optional[str], _option("Scenario YAML file, or a preset name: default, scan, paper, reference.", "--config")]
SetOption = Annotated[Optional[list[str]], _option("Dotted override, e.g. --set simulation.time_step=0.005 (repeatable).", "--set")]
StrategyOption = Annotated[StrategyName, _option("paper (probe, predict, re-align) or scan-turn (docs/fastening.md).")]
FineModelOption = Annotated[Optional[Path], _option("scan-turn only: the fine scan model, trained near the head.")]
StrategySetOption = Annotated[Optional[list[str]], _option("Strategy override FIELD=VALUE (repeatable), e.g. touch_off=false for scan-turn.")]
EngineOption = Annotated[
    Optional[EngineName],
    _option("Physics engine: drake (the default) or mujoco; the same as --set simulation.engine=NAME (docs/engines.md)."),
]
BackendOption = Annotated[Backend, _option("Collection backend: process (local pool) or ray.")]
AddressOption = Annotated[Optional[str], _option("Ray cluster address (auto, or host:port); needs --backend ray.")]
WorkersOption = Annotated[int, _option("Parallel simulations.")]
ProgressOption = Annotated[bool, _option("Show progress bars.")]
SeedOption = Annotated[int, _option("Seed of the trials (true poses and estimate noise).")]
JsonOption = Annotated[Optional[Path], _option("Write the record as JSON.", "--json")]
RecordOption = Annotated[Optional[Path], _option("Meshcat recording as static HTML.")]
DxOption = Annotated[float, _option("Estimate error in world x (m).")]
DyOption = Annotated[float, _option("Estimate error in world y (m).")]
DthetaOption = Annotated[float, _option("Estimate error about world z (rad).")]
ScrewXOption = Annotated[float, _option("True screw x offset from the nominal pose (m).")]
ScrewYOption = Annotated[float, _option("True screw y offset from the nominal pose (m).")]
ScrewThetaOption = Annotated[float, _option("True screw rotation offset (rad).")]
ReferenceOption = Annotated[Optional[ReferenceName], _option("Instead of a model: oracle (told the true pose) or zero; checks the loop.")]
OracleErrorOption = Annotated[
    Optional[tuple[float, float]],
    _option("With --reference oracle: m, per-axis spread of its x-y answers with no prior (a coarse scan model's) and after "
            "a re-alignment (a fine one's), e.g. 0.003 0.0006: what a scan model of that accuracy would buy."),
]
RobotOption = Annotated[
    Optional[str],
    _option("Fasten on a KUKA iiwa and wrist F/T sensor over LCM at this URL (drake-iiwa-driver's messages; --set robot.FIELD=VALUE "
            "sets channels and limits). --dx/--dy/--dtheta then place the vision estimate relative to scene.screw_pose."),
]
DryRunOption = Annotated[bool, _option("With --robot: read, check and print the robot's and sensor's status; command nothing.", "--dry-run")]
StationOption = Annotated[
    bool,
    _option("With --robot memq://: run the simulated driver and sensor in this process (a rehearsal), the screw at "
            "--screw-x/--screw-y/--screw-theta.", "--station"),
]
RemoteStationOption = Annotated[
    bool,
    _option("With --robot URL: the robot is a `forcealign station` in another process, started with the same "
            "--screw-x/--screw-y/--screw-theta, so the true screw pose is known (for --reference oracle and the record).",
            "--remote-station"),
]


def _no_file_above(path: Path, option: str) -> None:
    """The nearest existing folder above ``path`` must be a folder, so ``path`` can be made."""
    parent = next((p for p in path.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise UsageError(f"{option} {path}: {parent} is a file, not a folder")


def _output_files(**paths: Optional[Path]) -> None:
    """Output files must be writable where they are named, checked before any work is done."""
    for name, path in paths.items():
        option = f"--{name.removesuffix('_path').replace('_', '-')}"
        if path is None:
            continue
        if path.is_dir():
            raise UsageError(f"{option} {path}: is a folder; give a file name")
        _no_file_above(path, option)


def _output_folder(path: Path, option: str = "--out") -> None:
    """An output folder may exist (to resume) but must not be a file, nor lie under one."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: is a file; give a folder (it is created if missing)")
    _no_file_above(path, option)


def _pose(options: dict[str, float], unit: str) -> PlanarPose:
    for option, value in options.items():
        if not math.isfinite(value):
            raise UsageError(f"{option} {value}: must be a finite number ({unit})")
    x, y, theta = options.values()
    return PlanarPose(x=x, y=y, theta=theta)


def _misalignment(dx: float, dy: float, dtheta: float) -> PlanarPose:
    return _pose({"--dx": dx, "--dy": dy, "--dtheta": dtheta}, "m for --dx/--dy, rad for --dtheta")


ORACLE_ERROR_LIMIT = 0.015  # m: the estimate noise's half-range; a larger spread is no model at all


def _oracle_error(value: Optional[tuple[float, float]], reference: Optional[str], option: str = "--reference") -> tuple[float, float]:
    """--oracle-error checked: with the oracle only, each spread finite and in [0, 15 mm]."""
    if value is None:
        return (0.0, 0.0)
    if reference != "oracle":
        raise UsageError(f"--oracle-error goes with {option} oracle")
    for spread in value:
        if not 0.0 <= spread <= ORACLE_ERROR_LIMIT:
            raise UsageError(f"--oracle-error {spread}: each spread must be in [0, {ORACLE_ERROR_LIMIT}] m")
    return (float(value[0]), float(value[1]))


def _with_engine(overrides: Optional[list[str]], engine: Optional[EngineName], record: Optional[Path] = None) -> list[str]:
    """The --set overrides with --engine's; a recording needs an engine that draws in Meshcat."""
    if engine is not None and record is not None and engine != "drake":
        raise UsageError(f"--engine {engine} --record: a Meshcat recording needs --engine drake")
    return [*(overrides or []), *([f"simulation.engine={engine}"] if engine is not None else [])]


def _ray_address(backend: Backend, address: Optional[str]) -> None:
    if address is not None and backend != "ray":
        raise UsageError("--address needs --backend ray")


@app.command()
@one_line_errors
def simulate(
    dx: DxOption = 0.0,
    dy: DyOption = 0.0,
    dtheta: DthetaOption = 0.0,
    config: ConfigOption = None,
    set_: SetOption = None,
    engine: EngineOption = None,
    json_path: JsonOption = None,
    plot: Annotated[Optional[Path], _option("Wrench vs time PNG (paper Figure 2).")] = None,
    record: RecordOption = None,
) -> None:
    """One probe episode: descend on the estimated screw pose, settle, report the wrench."""
    _output_files(json_path=json_path, plot=plot, record=record)
    misalignment, scenario = _misalignment(dx, dy, dtheta), load_scenario(config, _with_engine(set_, engine, record))
    from forcealign.cli.probe import run_simulate

    typer.echo(run_simulate(scenario, misalignment, json_path=json_path, plot=plot, record=record))


@app.command()
@one_line_errors
def sweep(
    axis: Annotated[PlanarAxis, _option("x, y or theta.")] = "x",
    from_: Annotated[float, _option("First offset (m or rad).", "--from")] = -0.015,
    to: Annotated[float, _option("Last offset (m or rad).")] = 0.015,
    steps: Annotated[int, _option("Number of offsets, >= 2.")] = 11,
    config: ConfigOption = None,
    set_: SetOption = None,
    engine: EngineOption = None,
    plot: Annotated[Optional[Path], _option("Settled wrench vs offset PNG (paper Figure 3).")] = None,
    json_path: Annotated[Optional[Path], _option("Write the settled wrenches as JSON.", "--json")] = None,
) -> None:
    """Settled wrench against an offset along one axis."""
    _output_files(plot=plot, json_path=json_path)
    if steps < 2:
        raise UsageError(f"--steps {steps}: must be >= 2")
    if not (math.isfinite(from_) and math.isfinite(to)):
        raise UsageError(f"--from {from_} --to {to}: must be finite numbers")
    scenario = load_scenario(config, _with_engine(set_, engine))
    from forcealign.cli.probe import run_sweep

    typer.echo(run_sweep(scenario, axis, from_, to, steps, plot=plot, json_path=json_path))


@app.command()
@one_line_errors
def collect(
    out: Annotated[Path, _option("Dataset folder; rerun the same command to resume.")],
    preset: Annotated[Optional[str], _option("A Table I preset (see `forcealign datasets`).")] = None,
    spec: Annotated[Optional[Path], _option("A custom dataset spec YAML.")] = None,
    scale: Annotated[float, _option("Shrink every grid count by this factor, e.g. 0.25.")] = 1.0,
    workers: WorkersOption = 2,
    backend: BackendOption = "process",
    address: AddressOption = None,
    set_: SetOption = None,
    engine: EngineOption = None,
    shard_size: Annotated[int, _option("Rows per Parquet shard.")] = 256,
    batch: Annotated[Optional[int], _option("Probes a worker runs at once: MuJoCo steps that many arms together "
                                            "(default 16; Drake 1). Changes no row.")] = None,
    progress: ProgressOption = True,
) -> None:
    """Collect (or resume) a dataset of probe episodes."""
    _output_folder(out)
    if batch is not None and batch < 1:
        raise UsageError(f"--batch {batch}: must be a whole number >= 1")
    if (preset is None) == (spec is None):
        raise UsageError("give exactly one of --preset NAME or --spec FILE.yaml")
    source: str | Path = spec if spec is not None else str(preset)
    _ray_address(backend, address)
    from forcealign.data import collect as collect_dataset
    from forcealign.data import load_spec
    from forcealign.data import preset as dataset_preset

    chosen = (load_spec(source) if spec is not None else dataset_preset(str(source))).scaled(scale).with_overrides(_with_engine(set_, engine))
    report = collect_dataset(chosen, out, workers=workers, backend=backend, address=address, shard_size=shard_size,
                             batch_size=batch, progress=progress)
    typer.echo(
        f"{out}: planned {report.planned}, already stored {report.skipped}, simulated {report.simulated} "
        f"({report.ok} ok, {report.failed} failed) in {report.wall_seconds:.1f} s; "
        f"{'complete' if report.complete else 'incomplete: rerun to resume'}"
    )


@app.command()
@one_line_errors
def datasets(
    measure: Annotated[bool, _option("Measure the per-sample cost on this machine (three probes).")] = True,
    cost: Annotated[Optional[float], _option("Per-sample cost in core-seconds, instead of measuring.")] = None,
    workers: Annotated[int, _option("Workers for the wall-time estimate.")] = 2,
) -> None:
    """List the dataset presets with sample counts and estimated compute time."""
    from forcealign.data import list_presets, measure_sample_cost
    from forcealign.data import preset as dataset_preset

    measured = measure_sample_cost(dataset_preset("fixed-xyt-s"), samples=3) if measure and cost is None else None
    cost = measured.core_seconds if measured is not None else cost
    if measured is not None:
        typer.echo(f"{measured.describe()}; wall time with {workers} workers")
    elif cost is not None:
        typer.echo(f"per-sample cost: {cost:.3f} core-s (given); wall time with {workers} workers")
    typer.echo(f"{'preset':<20} {'samples':>9} {'paper h':>8} {'core h':>8} {'wall h':>8}  description")
    for s in list_presets(sample_cost_s=cost, workers=workers):
        hours = lambda v: f"{v / 3600:8.2f}" if v is not None else f"{'-':>8}"  # noqa: E731
        paper = f"{s.paper_hours:8.1f}" if s.paper_hours is not None else f"{'-':>8}"
        typer.echo(f"{s.name:<20} {s.samples:>9,} {paper} {hours(s.core_seconds)} {hours(s.wall_seconds)}  {s.description}")


@app.command()
@one_line_errors
def train(
    data: Annotated[list[Path], _option("Dataset folder (from `forcealign collect`); repeat to train on several.")],
    out: Annotated[Path, _option("Model folder to write.")],
    ensemble: Annotated[Optional[int], _option("Number of networks (different seeds).")] = None,
    unseen: Annotated[Optional[Path], _option("Held-out dataset for the 'unseen data' loss.")] = None,
    preset: Annotated[str, _option("Training preset: fixed (200 epochs) or unfixed (1000).")] = "fixed",
    config: Annotated[Optional[Path], _option("Training config YAML.", "--config")] = None,
    set_: Annotated[Optional[list[str]], _option("Dotted override, e.g. --set optimiser.lr=0.0005.", "--set")] = None,
    subset: Annotated[Optional[int], _option("Train on this many rows of one dataset: a nested random subset (the order collection visits).")] = None,
    progress: Annotated[bool, _option("Show a progress bar per epoch.")] = True,
) -> None:
    """Train the paper's MLP (or an ensemble) to predict the misalignment; prints the Table II row."""
    _output_folder(out)
    if subset is not None and len(data) != 1:
        raise UsageError(f"--subset {subset} takes one --data folder, got {len(data)}")
    from forcealign.data import load_dataset
    from forcealign.learn import load_training_config
    from forcealign.learn.train import train as train_model

    training = load_training_config(preset, config, set_ or [])
    sources = load_dataset(data[0]).subset_of(subset) if subset is not None else (data[0] if len(data) == 1 else data)
    train_model(sources, out, training, ensemble=ensemble, unseen=unseen, task=preset, progress=progress, log=typer.echo)


@app.command()
@one_line_errors
def fasten(
    model: Annotated[Optional[Path], _option("Trained model folder (`forcealign train --out`); the coarse scan model for scan-turn.")] = None,
    reference: ReferenceOption = None,
    dx: DxOption = 0.0,
    dy: DyOption = 0.0,
    dtheta: DthetaOption = 0.0,
    screw_x: ScrewXOption = 0.0,
    screw_y: ScrewYOption = 0.0,
    screw_theta: ScrewThetaOption = 0.0,
    max_attempts: Annotated[int, _option("Give up after this many descents.")] = 10,
    strategy: StrategyOption = "paper",
    fine_model: FineModelOption = None,
    strategy_set: StrategySetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    engine: EngineOption = None,
    json_path: JsonOption = None,
    record: RecordOption = None,
    robot: RobotOption = None,
    dry_run: DryRunOption = False,
    station: StationOption = False,
    remote_station: RemoteStationOption = False,
) -> None:
    """One fastening trial: probe, predict, raise, re-align and retry until engaged. The probes run in
    the model's training scenario (for a reference, the strategy's default preset) unless --config says otherwise."""
    from forcealign.cli.fasten import FastenRequest, run

    _output_files(json_path=json_path, record=record)
    if engine is not None and robot is not None:
        raise UsageError(f"--engine {engine} --robot: --engine chooses a simulation's physics; with --robot the arm is at the URL")
    request = FastenRequest(
        strategy, model, fine_model, reference, tuple(strategy_set or ()), config, tuple(_with_engine(set_, engine, record)), _misalignment(dx, dy, dtheta),
        _pose({"--screw-x": screw_x, "--screw-y": screw_y, "--screw-theta": screw_theta}, "m, m, rad"), max_attempts, json_path,
        record, robot, dry_run, station, remote_station,
    )
    typer.echo(run(request))


@app.command()
@one_line_errors
def station(
    robot: Annotated[str, _option("The LCM URL to publish on, e.g. udpm://239.255.76.67:7667?ttl=0 (--set robot.FIELD=VALUE sets "
                                  "channels and the driver period).")],
    config: ConfigOption = None,
    set_: SetOption = None,
    screw_x: ScrewXOption = 0.0,
    screw_y: ScrewYOption = 0.0,
    screw_theta: ScrewThetaOption = 0.0,
    duration: Annotated[float, _option("Stop after this many s of station time (default: when interrupted).")] = math.inf,
    status_delay_periods: Annotated[int, _option("A fault: publish every status this many driver periods late.")] = (
        StationFaults.status_delay_periods),
    stall_wrench_after: Annotated[float, _option("A fault: the F/T sensor goes quiet this many s after the first command.")] = (
        StationFaults.stall_wrench_after),
    command_timeout_periods: Annotated[int, _option("Once commanded, brake the arm when more statuses than this went unanswered.")] = (
        StationFaults.command_timeout_periods),
    report: Annotated[Optional[Path], _option("Write what the station saw as JSON when it stops.")] = None,
) -> None:
    """The simulated iiwa driver and wrist F/T sensor as their own process, on the wall clock, for `fasten --robot URL`
    in another: status and wrench every driver period, the latest command applied, the arm braked when commands stop."""
    from forcealign.cli.station import StationRequest, run

    _output_files(report=report)
    request = StationRequest(
        robot, config, tuple(set_ or ()), _pose({"--screw-x": screw_x, "--screw-y": screw_y, "--screw-theta": screw_theta}, "m, m, rad"),
        duration, status_delay_periods, stall_wrench_after, command_timeout_periods, report,
    )
    typer.echo(run(request, log=typer.echo))


@app.command()
@one_line_errors
def evaluate(
    task: Annotated[str, _option("fixed, xy or xyt (presets/tasks.yaml), or a task YAML.")],
    out: Annotated[Path, _option("Evaluation folder; rerun to resume or extend.")],
    model: Annotated[
        Optional[Path], _option("Trained model folder (`forcealign train --out`); the coarse scan model for scan-turn.")
    ] = None,
    reference: ReferenceOption = None,
    oracle_error: OracleErrorOption = None,
    trials: Annotated[int, _option("Number of fastening trials.")] = 200,
    workers: WorkersOption = 2,
    seed: SeedOption = 0,
    strategy: StrategyOption = "paper",
    fine_model: FineModelOption = None,
    strategy_set: StrategySetOption = None,
    set_: SetOption = None,
    engine: EngineOption = None,
    progress: ProgressOption = True,
) -> None:
    """Run fastening trials with a trained model (or a reference predictor) and print the Table III row beside the paper's."""
    _output_folder(out)
    if (model is None) == (reference is None):
        raise UsageError("give exactly one of --model DIR or --reference oracle|zero")
    if fine_model is not None and strategy != "scan-turn":
        raise UsageError(f"--fine-model is for a scan strategy (scan-turn), not --strategy {strategy}")
    if fine_model is not None and model is None:
        raise UsageError("--fine-model goes with --model: a reference needs no scan models")
    error = _oracle_error(oracle_error, reference)
    from forcealign.evaluate import evaluate as run_evaluation
    from forcealign.fasten import registry
    from forcealign.fasten.tasks import load_task

    task_spec = load_task(task)
    method = registry.method(strategy, model, fine_model, reference=reference, oracle_error=error, strategy_overrides=strategy_set or [],
                             scenario_overrides=_with_engine(set_, engine))
    summary = run_evaluation(method.predictor, task_spec, out, trials=trials, workers=workers, seed=seed, scenario=method.scenario,
                             fastening=method.fastening, progress=progress, log=typer.echo)
    typer.echo(summary.to_markdown())


@app.command()
@one_line_errors
def robustness(
    out: Annotated[Path, _option("Study folder: one evaluation per row; rerun to resume.")],
    paper_model: Annotated[Optional[Path], _option("The paper method's model (xyt); omit to skip the method.")] = None,
    scan_model: Annotated[Optional[Path], _option("Scan and turn's coarse scan model; omit to skip the method.")] = None,
    scan_fine_model: Annotated[Optional[Path], _option("Scan and turn's fine scan model.")] = None,
    scan_reference: Annotated[
        Optional[ReferenceName], _option("Instead of --scan-model: scan and turn with a reference predictor (oracle or zero).")
    ] = None,
    oracle_error: OracleErrorOption = None,
    perturb: Annotated[Optional[list[str]], _option("A perturbation of presets/perturbations.yaml (repeatable; default: all).")] = None,
    level: Annotated[Optional[list[str]], _option("realistic or twice (repeatable; default: both).")] = None,
    task: Annotated[str, _option("The task whose trials every row runs.")] = "xyt",
    trials: Annotated[int, _option("Trials per row at the realistic level.")] = 200,
    paper_trials: Annotated[Optional[int], _option("The paper's method's trials per realistic row (default: --trials).")] = None,
    twice_trials: Annotated[int, _option("Trials per row at twice the level.")] = 100,
    workers: WorkersOption = 2,
    seed: Annotated[int, _option("Seed of the trials.")] = 0,
    scan_set: Annotated[Optional[list[str]], _option("Scenario override for scan and turn's rows only (a fix under test).")] = None,
    scan_strategy_set: Annotated[Optional[list[str]], _option("Strategy override for scan and turn, e.g. turn_within=0.002.")] = None,
    update: Annotated[Optional[list[Path]], _option("A Markdown page whose marked robustness table is rewritten with the rows (repeatable).")] = None,
    progress: ProgressOption = True,
) -> None:
    """Both methods under each perturbation at its realistic level and twice it (presets/perturbations.yaml):
    success with its interval, descents, peak force; a table and a figure in --out."""
    _output_folder(out)
    if scan_model is not None and scan_reference is not None:
        raise UsageError("give one of --scan-model or --scan-reference")
    if scan_fine_model is not None and scan_model is None:
        raise UsageError("--scan-fine-model goes with --scan-model")
    if scan_model is None and scan_reference is None and (scan_set or scan_strategy_set):
        raise UsageError("--scan-set and --scan-strategy-set go with --scan-model or --scan-reference")
    if paper_model is None and scan_model is None and scan_reference is None:
        raise UsageError("give --paper-model, --scan-model (or --scan-reference) or both")
    if paper_trials is not None and paper_model is None:
        raise UsageError("--paper-trials goes with --paper-model")
    for flag, count in (("--trials", trials), ("--paper-trials", paper_trials), ("--twice-trials", twice_trials)):
        if count is not None and count < 1:
            raise UsageError(f"{flag} {count}: a row needs at least 1 trial")
    error = _oracle_error(oracle_error, scan_reference, "--scan-reference")
    from forcealign.cli.studies import run_robustness

    typer.echo(run_robustness(out=out, paper_model=paper_model, scan_model=scan_model, scan_fine_model=scan_fine_model,
                              scan_reference=scan_reference, oracle_error=error,
                              perturbations=perturb, levels=level, task=task, trials=trials, paper_trials=paper_trials, twice_trials=twice_trials,
                              workers=workers, seed=seed, scan_overrides=scan_set or [], scan_strategy_overrides=scan_strategy_set or [], progress=progress,
                              update=update))


@app.command()
@one_line_errors
def compare(
    evaluations: Annotated[list[str], typer.Argument(help="Evaluation folders, each as FOLDER or FOLDER=LABEL.")],
) -> None:
    """Table III with one row per finished evaluation, methods side by side."""
    from forcealign.evaluate import read_summary, table_iii

    entries = [entry.partition("=") for entry in evaluations]
    summaries = [read_summary(Path(folder)) for folder, _, _ in entries]
    typer.echo(table_iii(summaries, [label or Path(folder).name for folder, _, label in entries]))


@app.command("xy-study")
@one_line_errors
def xy_study(
    data: Annotated[Path, _option(
        "The grid training set, x-y (--preset unfixed-xy-xyt-l9) or x-y-theta (unfixed-xyt-xyt-l12); may still be collecting."
    )],
    out: Annotated[Path, _option("Study folder; rerun to resume or add sizes.")],
    unseen: Annotated[Optional[Path], _option("Held-out dataset for Table II's unseen loss and RMSE.")] = None,
    wrench_map: Annotated[Optional[Path], _option("Dense wrench map (--preset wrench-map-xy) for the single-wrench ceiling.")] = None,
    sizes: Annotated[str, _option("Learning-curve sizes, space-separated counts or 'all'.")] = "3000 10000 30000 all",
    ablation_size: Annotated[str, _option("Training-set size of the input ablations (a count or 'all').")] = "all",
    trials: Annotated[int, _option("Fastening trials per model and task.")] = 200,
    seed: Annotated[int, _option("Seed of the trials.")] = 0,
    ensemble: Annotated[int, _option("Networks per model.")] = 1,
    workers: WorkersOption = 2,
    set_: Annotated[Optional[list[str]], _option("Training override, e.g. --set epochs=50.", "--set")] = None,
    task: Annotated[Optional[str], _option("The uniform task (default: xy or xyt, the data's screw-pose kind).")] = None,
    progress: ProgressOption = True,
) -> None:
    """The paper's x-y (or x-y-theta) row taken apart: learning curve, uniform vs training-pose screws, inputs, ceiling."""
    from forcealign.cli.studies import run_xy_study, study_config

    if task is not None:
        from forcealign.fasten.tasks import load_task

        load_task(task)  # an unknown name is refused before the data loads

    config = study_config(sizes=sizes, ablation_size=ablation_size, trials=trials, seed=seed, ensemble=ensemble,
                          overrides=set_ or [], task=task)
    _output_folder(out)
    typer.echo(run_xy_study(data=data, out=out, config=config, unseen=unseen, wrench_map=wrench_map, workers=workers, progress=progress))


@app.command()
@one_line_errors
def reproduce(
    scale: Annotated[str, _option("demo (minutes), small (about an hour here) or paper (Table I, for a cluster).")] = "demo",
    out: Annotated[Path, _option("Report folder; rerun to resume.")] = Path("report"),
    workers: WorkersOption = 2,
    backend: BackendOption = "process",
    address: Annotated[Optional[str], _option("Ray cluster address; needs --backend ray.")] = None,
    progress: ProgressOption = True,
) -> None:
    """Collect, train and evaluate all three tasks, and write the report (Tables I-III, Figures 2-4)."""
    _output_folder(out)
    _ray_address(backend, address)
    from forcealign.cli.studies import run_reproduce

    typer.echo(run_reproduce(scale=scale, out=out, workers=workers, backend=backend, address=address, progress=progress))


@app.command()
@one_line_errors
def fit(
    out: Annotated[Path, _option("Folder for the scan sets, both models, the check and fit.json; rerun to resume.")],
    fastener: Annotated[Optional[str], _option("A fastener preset of presets/fasteners.yaml, e.g. M10 or paper-9/16-standard.")] = None,
    head_across_flats: Annotated[Optional[float], _option("m; instead of --fastener, with --head-height and --socket-across-flats.")] = None,
    head_height: Annotated[Optional[float], _option("m, the hex head's height.")] = None,
    socket_across_flats: Annotated[Optional[float], _option("m, the socket's opening across flats.")] = None,
    socket_depth: Annotated[Optional[float], _option("m (default: two thirds of the head height).")] = None,
    socket_chamfer: Annotated[Optional[float], _option("m, the socket's 45 degree entry chamfer (default: none).")] = None,
    scale: Annotated[float, _option("Shrink the scan sets' counts by this factor (1: 2,500 + 1,500 scans).")] = 1.0,
    epochs: Annotated[Optional[int], _option("Training epochs (default: the scan preset's 1000).")] = None,
    ensemble: Annotated[int, _option("Networks per model.")] = 3,
    check_trials: Annotated[int, _option("x-y-theta trials fastened with the new models (0: no check).")] = 20,
    workers: WorkersOption = 2,
    backend: BackendOption = "process",
    address: AddressOption = None,
    progress: ProgressOption = True,
) -> None:
    """Scan and turn's models for one fastener: collect its scan sets, train both models, fasten a check, write fit.json."""
    _output_folder(out)
    _ray_address(backend, address)
    from forcealign.cli.studies import fit_config, run_fit

    config = fit_config(fastener=fastener, head_across_flats=head_across_flats, head_height=head_height,
                        socket_across_flats=socket_across_flats, socket_depth=socket_depth, socket_chamfer=socket_chamfer, scale=scale, epochs=epochs,
                        ensemble=ensemble, check_trials=check_trials)
    typer.echo(run_fit(config=config, out=out, workers=workers, backend=backend, address=address, progress=progress))


def main() -> None:
    app(prog_name="forcealign")


if __name__ == "__main__":
    main()
