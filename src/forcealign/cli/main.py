"""The ``forcealign`` command. Thin: every command is one library call plus printing."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from functools import wraps
from pathlib import Path
from typing import Annotated, Literal, Optional

import typer
from pydantic import ValidationError
from typer.core import TyperGroup

from forcealign.cli.errors import RunFailed, UsageError, describe_validation_error
from forcealign.fasten.config import StrategyName
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario


class _OneLineErrors(TyperGroup):
    """Click's own usage errors (a bad option value, a missing option) as one 'error:'
    line and exit status 2, like every other bad input, instead of a boxed message."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except typer.Abort:
            typer.echo("error: aborted", err=True)
            code = 130
        except typer.TyperException as exc:  # typer's click: usage errors, bad parameters
            if type(exc).__name__ == "NoArgsIsHelpError":  # bare `forcealign`: the help, as no_args_is_help says
                typer.echo(exc.ctx.get_help())
                code = 0
            else:
                message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
                typer.echo(f"error: {' '.join(message.replace('Value error, ', '').split())}", err=True)
                code = 2
        if standalone_mode:
            sys.exit(code or 0)
        return code


app = typer.Typer(cls=_OneLineErrors, add_completion=False, no_args_is_help=True, help="Find a screw by feel.")
Backend = Literal["process", "ray"]

ConfigOption = Annotated[
    Optional[str], typer.Option("--config", help="Scenario YAML file, or a preset name: default, paper.")
]
SetOption = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Dotted override, e.g. --set simulation.time_step=0.005 (repeatable)."),
]
StrategyOption = Annotated[
    StrategyName, typer.Option(help="paper (probe, predict, re-align) or scan-turn (README 'Unknown rotation').")
]
BackendOption = Annotated[Backend, typer.Option(help="Collection backend: process (local pool) or ray.")]
FineModelOption = Annotated[
    Optional[Path], typer.Option(help="scan-turn only: the fine scan model, trained near the head.")
]
StrategySetOption = Annotated[
    Optional[list[str]],
    typer.Option(help="Strategy override FIELD=VALUE (repeatable), e.g. touch_off=true for scan-turn."),
]


def _reports_usage_errors(command: Callable) -> Callable:
    """Bad input ends in one 'error:' line and exit status 2, never a traceback."""

    @wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except (UsageError, RunFailed) as exc:
            # One line whatever the message: a list of problems is joined, not broken over lines.
            typer.echo(f"error: {'; '.join(part.strip() for part in str(exc).splitlines() if part.strip())}", err=True)
            raise typer.Exit(2 if isinstance(exc, UsageError) else 1) from None

    return wrapper


def _no_file_above(path: Path, option: str) -> None:
    """The nearest existing folder above ``path`` must be a folder, so ``path`` can be made."""
    parent = next((p for p in path.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise UsageError(f"{option} {path}: {parent} is a file, not a folder")


def _output_file(path: Optional[Path], option: str) -> None:
    """An output file must be writable where it is named, checked before any work is done."""
    if path is None:
        return
    if path.is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name")
    _no_file_above(path, option)


def _output_folder(path: Path, option: str = "--out") -> None:
    """An output folder may exist (to resume) but must not be a file, nor lie under one."""
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path}: is a file; give a folder (it is created if missing)")
    _no_file_above(path, option)


def _scenario(config: Optional[str], overrides: Optional[list[str]]) -> ScenarioConfig:
    try:
        return load_scenario(config, overrides or [])
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, ScenarioConfig)) from None
    except ValueError as exc:  # malformed override or YAML shape
        raise UsageError(str(exc)) from None


def _strategy(name: str, fine_model: Path | None, overrides: Optional[list[str]] = None):
    """The strategy --strategy names, with its default config and --strategy-set overrides (``fasten.registry``)."""
    from forcealign.fasten import registry

    try:
        chosen = registry.load(name, overrides=overrides or [])
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, registry.STRATEGIES[name].Config, "strategy")) from None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if fine_model is not None and not chosen.needs_scan:
        raise UsageError(f"--fine-model is for a scan strategy (scan-turn), not --strategy {name}")
    return chosen


def _misalignment(dx: float, dy: float, dtheta: float) -> PlanarPose:
    for option, value in (("--dx", dx), ("--dy", dy), ("--dtheta", dtheta)):
        if not math.isfinite(value):
            raise UsageError(f"{option} {value}: must be a finite number (m for --dx/--dy, rad for --dtheta)")
    return PlanarPose(x=dx, y=dy, theta=dtheta)


@app.command()
@_reports_usage_errors
def simulate(
    dx: Annotated[float, typer.Option(help="Estimate error in world x (m).")] = 0.0,
    dy: Annotated[float, typer.Option(help="Estimate error in world y (m).")] = 0.0,
    dtheta: Annotated[float, typer.Option(help="Estimate error about world z (rad).")] = 0.0,
    config: ConfigOption = None,
    set_: SetOption = None,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the full record as JSON.")] = None,
    plot: Annotated[Optional[Path], typer.Option(help="Wrench vs time PNG (paper Figure 2).")] = None,
    record: Annotated[Optional[Path], typer.Option(help="Meshcat recording as static HTML.")] = None,
) -> None:
    """One probe episode: descend on the estimated screw pose, settle, report the wrench."""
    from forcealign.cli.probe import run_simulate

    for path, option in ((json_path, "--json"), (plot, "--plot"), (record, "--record")):
        _output_file(path, option)
    scenario = _scenario(config, set_)
    misalignment = _misalignment(dx, dy, dtheta)
    result = run_simulate(scenario, misalignment, json_path=json_path, plot=plot, record=record)
    typer.echo(result)


@app.command()
@_reports_usage_errors
def sweep(
    axis: Annotated[Literal["x", "y", "theta"], typer.Option(help="x, y or theta.")] = "x",
    from_: Annotated[float, typer.Option("--from", help="First offset (m or rad).")] = -0.015,
    to: Annotated[float, typer.Option("--to", help="Last offset (m or rad).")] = 0.015,
    steps: Annotated[int, typer.Option(help="Number of offsets, >= 2.")] = 11,
    config: ConfigOption = None,
    set_: SetOption = None,
    plot: Annotated[Optional[Path], typer.Option(help="Settled wrench vs offset PNG (paper Figure 3).")] = None,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the settled wrenches as JSON.")] = None,
) -> None:
    """Settled wrench against an offset along one axis."""
    from forcealign.cli.probe import run_sweep

    _output_file(plot, "--plot")
    _output_file(json_path, "--json")

    if steps < 2:
        raise UsageError(f"--steps {steps}: must be >= 2")
    if not (math.isfinite(from_) and math.isfinite(to)):
        raise UsageError(f"--from {from_} --to {to}: must be finite numbers")
    typer.echo(run_sweep(_scenario(config, set_), axis, from_, to, steps, plot=plot, json_path=json_path))


@app.command()
@_reports_usage_errors
def collect(
    out: Annotated[Path, typer.Option(help="Dataset folder; rerun the same command to resume.")],
    preset: Annotated[Optional[str], typer.Option(help="A Table I preset (see `forcealign datasets`).")] = None,
    spec: Annotated[Optional[Path], typer.Option(help="A custom dataset spec YAML.")] = None,
    scale: Annotated[float, typer.Option(help="Shrink every grid count by this factor, e.g. 0.25.")] = 1.0,
    workers: Annotated[int, typer.Option(help="Parallel simulations.")] = 2,
    backend: BackendOption = "process",
    address: Annotated[Optional[str], typer.Option(help="Ray cluster address (auto, or host:port); needs --backend ray.")] = None,
    set_: SetOption = None,
    shard_size: Annotated[int, typer.Option(help="Rows per Parquet shard.")] = 256,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Collect (or resume) a dataset of probe episodes."""
    _output_folder(out)
    from forcealign.data import DatasetError, DatasetSpec, load_spec
    from forcealign.data import collect as collect_dataset
    from forcealign.data import preset as dataset_preset

    if (preset is None) == (spec is None):
        raise UsageError("give exactly one of --preset NAME or --spec FILE.yaml")
    if address is not None and backend != "ray":
        raise UsageError("--address needs --backend ray")
    try:
        chosen = dataset_preset(preset) if preset is not None else load_spec(spec)
        chosen = chosen.scaled(scale).with_overrides(set_ or [])
        report = collect_dataset(
            chosen, out, workers=workers, backend=backend, address=address, shard_size=shard_size, progress=progress
        )
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, DatasetSpec)) from None
    except (DatasetError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    typer.echo(
        f"{out}: planned {report.planned}, already stored {report.skipped}, simulated {report.simulated} "
        f"({report.ok} ok, {report.failed} failed) in {report.wall_seconds:.1f} s; "
        f"{'complete' if report.complete else 'incomplete: rerun to resume'}"
    )


@app.command()
@_reports_usage_errors
def datasets(
    measure: Annotated[bool, typer.Option(help="Measure the per-sample cost on this machine (three probes).")] = True,
    cost: Annotated[Optional[float], typer.Option(help="Per-sample cost in core-seconds, instead of measuring.")] = None,
    workers: Annotated[int, typer.Option(help="Workers for the wall-time estimate.")] = 2,
) -> None:
    """List the dataset presets with sample counts and estimated compute time."""
    from forcealign.data import DatasetError, list_presets, measure_sample_cost
    from forcealign.data import preset as dataset_preset

    try:
        measured = None
        if measure and cost is None:
            measured = measure_sample_cost(dataset_preset("fixed-xyt-s"), samples=3)
            cost = measured.core_seconds
        summaries = list_presets(sample_cost_s=cost, workers=workers)
    except DatasetError as exc:
        raise UsageError(str(exc)) from None
    if measured is not None:
        typer.echo(f"{measured.describe()}; wall time with {workers} workers")
    elif cost is not None:
        typer.echo(f"per-sample cost: {cost:.3f} core-s (given); wall time with {workers} workers")
    typer.echo(f"{'preset':<20} {'samples':>9} {'paper h':>8} {'core h':>8} {'wall h':>8}  description")
    for s in summaries:
        hours = lambda v: f"{v / 3600:8.2f}" if v is not None else f"{'-':>8}"  # noqa: E731
        paper = f"{s.paper_hours:8.1f}" if s.paper_hours is not None else f"{'-':>8}"
        typer.echo(f"{s.name:<20} {s.samples:>9,} {paper} {hours(s.core_seconds)} {hours(s.wall_seconds)}  {s.description}")


@app.command()
@_reports_usage_errors
def train(
    data: Annotated[list[Path], typer.Option(help="Dataset folder (from `forcealign collect`); repeat to train on several.")],
    out: Annotated[Path, typer.Option(help="Model folder to write.")],
    ensemble: Annotated[Optional[int], typer.Option(help="Number of networks (different seeds).")] = None,
    unseen: Annotated[Optional[Path], typer.Option(help="Held-out dataset for the 'unseen data' loss.")] = None,
    preset: Annotated[str, typer.Option(help="Training preset: fixed (200 epochs) or unfixed (1000).")] = "fixed",
    config: Annotated[Optional[Path], typer.Option("--config", help="Training config YAML.")] = None,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Dotted override, e.g. --set optimiser.lr=0.0005.")] = None,
    subset: Annotated[
        Optional[int],
        typer.Option(help="Train on this many rows of one dataset: a nested random subset (the order collection visits)."),
    ] = None,
    progress: Annotated[bool, typer.Option(help="Show a progress bar per epoch.")] = True,
) -> None:
    """Train the paper's MLP (or an ensemble) to predict the misalignment; prints the Table II row."""
    _output_folder(out)
    from forcealign.data import DatasetError, load_dataset
    from forcealign.learn import LearnError, TrainingConfig, load_training_config
    from forcealign.learn import train as train_model

    if subset is not None and len(data) != 1:
        raise UsageError(f"--subset {subset} takes one --data folder, got {len(data)}")
    try:
        training = load_training_config(preset, config, set_ or [])
        sources = data[0] if len(data) == 1 else data
        if subset is not None:
            sources = load_dataset(data[0]).subset_of(subset)
        train_model(sources, out, training, ensemble=ensemble, unseen=unseen, task=preset, progress=progress, log=typer.echo)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, TrainingConfig)) from None
    except (ValueError, LearnError, DatasetError) as exc:
        raise UsageError(str(exc)) from None


@app.command()
@_reports_usage_errors
def fasten(
    model: Annotated[Optional[Path], typer.Option(help="Trained model folder (`forcealign train --out`).")] = None,
    reference: Annotated[
        Optional[Literal["oracle", "zero"]],
        typer.Option(help="Instead of a model: oracle (told the true pose) or zero; checks the loop."),
    ] = None,
    dx: Annotated[float, typer.Option(help="Estimate error in world x (m).")] = 0.0,
    dy: Annotated[float, typer.Option(help="Estimate error in world y (m).")] = 0.0,
    dtheta: Annotated[float, typer.Option(help="Estimate error about world z (rad).")] = 0.0,
    screw_x: Annotated[float, typer.Option(help="True screw x offset from the nominal pose (m).")] = 0.0,
    screw_y: Annotated[float, typer.Option(help="True screw y offset from the nominal pose (m).")] = 0.0,
    screw_theta: Annotated[float, typer.Option(help="True screw rotation offset (rad).")] = 0.0,
    max_attempts: Annotated[int, typer.Option(help="Give up after this many descents.")] = 10,
    strategy: StrategyOption = "paper",
    fine_model: FineModelOption = None,
    strategy_set: StrategySetOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the trial record as JSON.")] = None,
    record: Annotated[Optional[Path], typer.Option(help="Meshcat recording as static HTML.")] = None,
    robot: Annotated[
        Optional[str],
        typer.Option(
            help="Fasten on a KUKA iiwa and wrist F/T sensor over LCM at this URL (drake-iiwa-driver's messages; "
            "--set robot.FIELD=VALUE sets channels and limits). --dx/--dy/--dtheta then place the vision estimate "
            "relative to scene.screw_pose."
        ),
    ] = None,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="With --robot: read, check and print the robot's and sensor's status; command nothing.")
    ] = False,
    station: Annotated[
        bool,
        typer.Option(
            "--station",
            help="With --robot memq://: run the simulated driver and sensor in this process (a rehearsal), the screw at "
            "--screw-x/--screw-y/--screw-theta.",
        ),
    ] = False,
) -> None:
    """One fastening trial: probe, predict, raise, re-align and retry until engaged.

    With --strategy scan-turn the scenario is the scan model's training scenario (or,
    for a reference, the `scan` scenario preset) unless --config says otherwise."""
    from forcealign.cli.fasten import run_fasten, run_on_robot
    from forcealign.fasten.config import FasteningConfig
    from forcealign.learn import LearnError

    if robot is None and (dry_run or station):
        raise UsageError("--dry-run and --station go with --robot URL")
    if robot is not None and record is not None:
        raise UsageError("--record records the simulation; with --robot there is nothing to record")
    if robot is not None and not station and (screw_x, screw_y, screw_theta) != (0.0, 0.0, 0.0):
        raise UsageError("--screw-x/--screw-y/--screw-theta place the simulated screw: with a robot, only a --station has one")
    robot_overrides = [item for item in set_ or [] if item.startswith("robot.")]
    set_ = [item for item in set_ or [] if not item.startswith("robot.")]
    if not dry_run and (model is None) == (reference is None):
        raise UsageError("give exactly one of --model DIR or --reference oracle|zero")
    _output_file(json_path, "--json")
    _output_file(record, "--record")
    chosen = _strategy(strategy, fine_model, strategy_set)
    if fine_model is not None and model is None:
        raise UsageError("--fine-model goes with --model: a reference needs no scan models")
    error = _misalignment(dx, dy, dtheta)
    if chosen.needs_scan and config is None:
        from forcealign.evaluate import EvaluationError, training_scenario

        try:
            base = training_scenario(model) if model is not None else load_scenario("scan")
            scenario = apply_overrides(base, set_ or [])
        except ValidationError as exc:
            raise UsageError(describe_validation_error(exc, ScenarioConfig)) from None
        except (EvaluationError, ValueError) as exc:
            raise UsageError(str(exc)) from None
    else:
        scenario = _scenario(config, set_)
    try:
        offset = PlanarPose(x=screw_x, y=screw_y, theta=screw_theta)
        fastening = FasteningConfig(max_attempts=max_attempts, strategy=chosen.config)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, FasteningConfig)) from None
    try:
        if robot is not None:
            robot_config = _robot_config(robot, robot_overrides)
            typer.echo(
                run_on_robot(scenario, fastening, robot_config, error, dry_run=dry_run,
                             station_screw=scenario.scene.screw_pose + offset if station else None,
                             model=model, reference=reference, fine_model=fine_model, json_path=json_path)
            )
            return
        typer.echo(
            run_fasten(scenario, fastening, offset, error, model=model, reference=reference, fine_model=fine_model,
                       json_path=json_path, record=record)
        )
    except (LearnError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _robot_config(url: str, overrides: list[str]):
    """The robot's config: its URL, then ``robot.FIELD=VALUE`` overrides."""
    from forcealign.overrides import apply_dotted
    from forcealign.robot.config import RobotConfig

    try:
        data = apply_dotted({"url": url}, [item.removeprefix("robot.") for item in overrides], "robot.FIELD=VALUE")
        return RobotConfig.model_validate(data)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, RobotConfig, "robot")) from None


@app.command()
@_reports_usage_errors
def evaluate(
    model: Annotated[Path, typer.Option(help="Trained model folder (`forcealign train --out`); the coarse scan model for scan-turn.")],
    task: Annotated[str, typer.Option(help="fixed, xy or xyt (presets/tasks.yaml), or a task YAML.")],
    out: Annotated[Path, typer.Option(help="Evaluation folder; rerun to resume or extend.")],
    trials: Annotated[int, typer.Option(help="Number of fastening trials.")] = 200,
    workers: Annotated[int, typer.Option(help="Parallel simulations.")] = 2,
    seed: Annotated[int, typer.Option(help="Seed of the trials (true poses and estimate noise).")] = 0,
    strategy: StrategyOption = "paper",
    fine_model: FineModelOption = None,
    strategy_set: StrategySetOption = None,
    set_: SetOption = None,
    progress: Annotated[bool, typer.Option(help="Show a progress bar.")] = True,
) -> None:
    """Run fastening trials with a trained model and print the Table III row beside the paper's."""
    _output_folder(out)
    from forcealign.evaluate import EvaluationError, training_scenario
    from forcealign.evaluate import evaluate as run_evaluation
    from forcealign.fasten import registry
    from forcealign.fasten.config import FasteningConfig
    from forcealign.fasten.tasks import load_task
    from forcealign.learn import LearnError

    chosen = _strategy(strategy, fine_model, strategy_set)
    try:
        task_spec = load_task(task)
        scenario = apply_overrides(training_scenario(model), set_ or [])
        fine = None if fine_model is None else str(fine_model.resolve())
        predictor = registry.predictor_for(chosen, str(model.resolve()), fine)
        fastening = FasteningConfig(strategy=chosen.config)
        summary = run_evaluation(
            predictor, task_spec, out, trials=trials, workers=workers, seed=seed, scenario=scenario, fastening=fastening,
            progress=progress, log=typer.echo,
        )
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, ScenarioConfig)) from None
    except (EvaluationError, LearnError, ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    typer.echo(summary.to_markdown())


@app.command()
@_reports_usage_errors
def robustness(
    out: Annotated[Path, typer.Option(help="Study folder: one evaluation per row; rerun to resume.")],
    paper_model: Annotated[Optional[Path], typer.Option(help="The paper method's model (xyt); omit to skip the method.")] = None,
    scan_model: Annotated[Optional[Path], typer.Option(help="Scan and turn's coarse scan model; omit to skip the method.")] = None,
    scan_fine_model: Annotated[Optional[Path], typer.Option(help="Scan and turn's fine scan model.")] = None,
    perturb: Annotated[
        Optional[list[str]], typer.Option(help="A perturbation of presets/perturbations.yaml (repeatable; default: all).")
    ] = None,
    level: Annotated[Optional[list[str]], typer.Option(help="realistic or twice (repeatable; default: both).")] = None,
    task: Annotated[str, typer.Option(help="The task whose trials every row runs.")] = "xyt",
    trials: Annotated[int, typer.Option(help="Trials per row at the realistic level.")] = 200,
    twice_trials: Annotated[int, typer.Option(help="Trials per row at twice the level.")] = 100,
    workers: Annotated[int, typer.Option(help="Parallel simulations.")] = 2,
    seed: Annotated[int, typer.Option(help="Seed of the trials.")] = 0,
    scan_set: Annotated[
        Optional[list[str]], typer.Option(help="Scenario override for scan and turn's rows only (a fix under test), e.g. probe.scan.read_samples=10.")
    ] = None,
    scan_strategy_set: Annotated[Optional[list[str]], typer.Option(help="Strategy override for scan and turn, e.g. turn_within=0.002.")] = None,
    progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True,
) -> None:
    """Both methods under each perturbation at its realistic level and twice it (presets/perturbations.yaml):
    success with its interval, descents, peak force; a table and a figure in --out."""
    _output_folder(out)
    from forcealign.evaluate import EvaluationError
    from forcealign.learn import LearnError
    from forcealign.pipeline.robustness import LEVELS, MethodSetup, perturbation_presets
    from forcealign.pipeline.robustness import run as run_study

    methods = []
    if paper_model is not None:
        methods.append(MethodSetup("paper", paper_model))
    if scan_model is not None:
        methods.append(MethodSetup("scan-turn", scan_model, scan_fine_model, tuple(scan_set or ()), tuple(scan_strategy_set or ())))
    elif scan_fine_model is not None or scan_set or scan_strategy_set:
        raise UsageError("--scan-fine-model, --scan-set and --scan-strategy-set go with --scan-model")
    if not methods:
        raise UsageError("give --paper-model, --scan-model or both")
    names = perturb or list(perturbation_presets())
    unknown = [name for name in level or () if name not in LEVELS]
    if unknown:
        raise UsageError(f"--level {unknown[0]}: the levels are {', '.join(LEVELS)}")
    try:
        rows = run_study(out=out, methods=methods, perturbations=names, levels=tuple(dict.fromkeys(level or LEVELS)), task=task,
                         trials=trials, twice_trials=twice_trials, workers=workers, seed=seed, progress=progress, log=typer.echo)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, ScenarioConfig)) from None
    except (EvaluationError, LearnError, ValueError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    typer.echo((out / "robustness.md").read_text() if rows else "no rows")


@app.command()
@_reports_usage_errors
def compare(
    evaluations: Annotated[list[str], typer.Argument(help="Evaluation folders, each as FOLDER or FOLDER=LABEL.")],
) -> None:
    """Table III with one row per finished evaluation, methods side by side."""
    from forcealign.evaluate import EvaluationError, read_summary, table_iii

    folders, labels = [], []
    for entry in evaluations:
        folder, _, label = entry.partition("=")
        folders.append(Path(folder))
        labels.append(label or Path(folder).name)
    try:
        summaries = [read_summary(folder) for folder in folders]
    except (EvaluationError, FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    typer.echo(table_iii(summaries, labels))


def _size(text: str, option: str) -> int | str:
    if text.strip() == "all":
        return "all"
    try:
        return int(text.replace("_", "").replace(",", ""))
    except ValueError:
        raise UsageError(f"{option} {text!r}: must be a sample count (e.g. 30000) or 'all'") from None


@app.command("xy-study")
@_reports_usage_errors
def xy_study(
    data: Annotated[Path, typer.Option(help="The grid x-y training set, e.g. from --preset unfixed-xy-xyt-l9 (may still be collecting).")],
    out: Annotated[Path, typer.Option(help="Study folder; rerun to resume or add sizes.")],
    unseen: Annotated[Optional[Path], typer.Option(help="Held-out dataset for Table II's unseen loss and RMSE.")] = None,
    wrench_map: Annotated[Optional[Path], typer.Option(help="Dense wrench map (--preset wrench-map-xy) for the single-wrench ceiling.")] = None,
    sizes: Annotated[str, typer.Option(help="Learning-curve sizes, space-separated counts or 'all'.")] = "3000 10000 30000 all",
    ablation_size: Annotated[str, typer.Option(help="Training-set size of the input ablations (a count or 'all').")] = "all",
    trials: Annotated[int, typer.Option(help="Fastening trials per model and task.")] = 200,
    seed: Annotated[int, typer.Option(help="Seed of the trials.")] = 0,
    ensemble: Annotated[int, typer.Option(help="Networks per model.")] = 1,
    workers: Annotated[int, typer.Option(help="Parallel simulations.")] = 2,
    set_: Annotated[Optional[list[str]], typer.Option("--set", help="Training override, e.g. --set epochs=50.")] = None,
    progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True,
) -> None:
    """The paper's x-y row taken apart: learning curve, uniform vs training-pose screws, inputs, ceiling."""
    from forcealign.data import DatasetError
    from forcealign.evaluate import EvaluationError
    from forcealign.learn import LearnError
    from forcealign.pipeline.xy_study import XyStudyConfig, run
    from forcealign.reports.xy_study import write_study_report

    try:
        config = XyStudyConfig(
            sizes=tuple(_size(t, "--sizes") for t in sizes.split()), ablation_size=_size(ablation_size, "--ablation-size"),
            trials=trials, seed=seed, ensemble=ensemble, training_overrides=tuple(set_ or ()),
        )
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, XyStudyConfig)) from None
    _output_folder(out)
    try:
        study = run(data=data, out=out, study=config, unseen=unseen, wrench_map=wrench_map, workers=workers,
                    progress=progress, log=typer.echo)
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, XyStudyConfig)) from None
    except (DatasetError, EvaluationError, LearnError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    markdown, _ = write_study_report(study, out)
    typer.echo(markdown.read_text())


@app.command()
@_reports_usage_errors
def reproduce(
    scale: Annotated[str, typer.Option(help="demo (minutes), small (about an hour here) or paper (Table I, for a cluster).")] = "demo",
    out: Annotated[Path, typer.Option(help="Report folder; rerun to resume.")] = Path("report"),
    workers: Annotated[int, typer.Option(help="Parallel simulations.")] = 2,
    backend: BackendOption = "process",
    address: Annotated[Optional[str], typer.Option(help="Ray cluster address; needs --backend ray.")] = None,
    progress: Annotated[bool, typer.Option(help="Show progress bars.")] = True,
) -> None:
    """Collect, train and evaluate all three tasks, and write the report (Tables I-III, Figures 2-4)."""
    _output_folder(out)
    from forcealign.data import DatasetError
    from forcealign.evaluate import EvaluationError
    from forcealign.learn import LearnError
    from forcealign.pipeline.reproduce import reproduce as run_reproduce
    from forcealign.pipeline.scales import scale_names

    if scale not in scale_names():
        raise UsageError(f"--scale {scale!r}: must be one of {', '.join(scale_names())}")
    if address is not None and backend != "ray":
        raise UsageError("--address needs --backend ray")
    try:
        run_reproduce(scale, out, workers=workers, backend=backend, address=address, progress=progress, log=typer.echo)
    except (DatasetError, EvaluationError, LearnError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def main() -> None:
    app(prog_name="forcealign")


if __name__ == "__main__":
    sys.exit(main())
