"""The ``forcealign`` command. Thin: every command is one library call plus printing."""

from __future__ import annotations

import math
import sys
from functools import wraps
from pathlib import Path
from typing import Annotated, Callable, Optional

import typer
from pydantic import ValidationError

from forcealign.cli.errors import UsageError, describe_validation_error
from forcealign.scenario import PlanarPose, ScenarioConfig, load_scenario

app = typer.Typer(add_completion=False, no_args_is_help=True, help="Find a screw by feel.")

ConfigOption = Annotated[Optional[Path], typer.Option("--config", help="Scenario YAML file.")]
SetOption = Annotated[
    Optional[list[str]],
    typer.Option("--set", help="Dotted override, e.g. --set simulation.time_step=0.005 (repeatable)."),
]


def _reports_usage_errors(command: Callable) -> Callable:
    """Bad input ends in one 'error:' line and exit status 2, never a traceback."""

    @wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except UsageError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(2) from None

    return wrapper


def _scenario(config: Optional[Path], overrides: Optional[list[str]]) -> ScenarioConfig:
    if config is not None and not config.is_file():
        raise UsageError(f"--config {config}: no such file")
    try:
        return load_scenario(config, overrides or [])
    except ValidationError as exc:
        raise UsageError(describe_validation_error(exc, ScenarioConfig)) from None
    except ValueError as exc:  # malformed override or YAML shape
        raise UsageError(str(exc)) from None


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
    from forcealign.reports.probe import run_simulate

    scenario = _scenario(config, set_)
    misalignment = _misalignment(dx, dy, dtheta)
    result = run_simulate(scenario, misalignment, json_path=json_path, plot=plot, record=record)
    typer.echo(result)


@app.command()
@_reports_usage_errors
def sweep(
    axis: Annotated[str, typer.Option(help="x, y or theta.")] = "x",
    from_: Annotated[float, typer.Option("--from", help="First offset (m or rad).")] = -0.015,
    to: Annotated[float, typer.Option("--to", help="Last offset (m or rad).")] = 0.015,
    steps: Annotated[int, typer.Option(help="Number of offsets, >= 2.")] = 11,
    config: ConfigOption = None,
    set_: SetOption = None,
    plot: Annotated[Optional[Path], typer.Option(help="Settled wrench vs offset PNG (paper Figure 3).")] = None,
    json_path: Annotated[Optional[Path], typer.Option("--json", help="Write the settled wrenches as JSON.")] = None,
) -> None:
    """Settled wrench against an offset along one axis."""
    from forcealign.reports.probe import run_sweep

    if axis not in ("x", "y", "theta"):
        raise UsageError(f"--axis {axis!r}: must be one of x, y, theta")
    if steps < 2:
        raise UsageError(f"--steps {steps}: must be >= 2")
    if not (math.isfinite(from_) and math.isfinite(to)):
        raise UsageError(f"--from {from_} --to {to}: must be finite numbers")
    typer.echo(run_sweep(_scenario(config, set_), axis, from_, to, steps, plot=plot, json_path=json_path))


@app.command()
@_reports_usage_errors
def demo(
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out/demo"),
    config: ConfigOption = None,
    set_: SetOption = None,
) -> None:
    """The small default job: one aligned and one misaligned probe, and an x sweep, with plots."""
    from forcealign.reports.probe import run_demo

    typer.echo(run_demo(_scenario(config, set_), out))


def main() -> None:
    app(prog_name="forcealign")


if __name__ == "__main__":
    sys.exit(main())
