"""``forcealign station``: the simulated driver and F/T sensor as their own process, on the wall clock.

:class:`StationRequest` is the command's typed scenario; :func:`check` refuses a bad one
before Drake loads, and :func:`run` runs the station until it is stopped (SIGINT or
SIGTERM) or its ``--duration`` has passed, then prints what it saw in one line.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import threading
from dataclasses import dataclass
from pathlib import Path

from forcealign.cli.errors import UsageError
from forcealign.overrides import split_prefixed
from forcealign.robot.config import RobotConfig
from forcealign.scenario import PlanarPose, load_scenario
from forcealign.sim.faults import StationFaults


@dataclass(frozen=True)
class StationRequest:
    robot: str  # the LCM URL the station publishes on
    config: str | None  # the cell: a scenario file or preset; None: the defaults
    overrides: tuple[str, ...]  # --set items, robot.FIELD=VALUE ones included
    screw_offset: PlanarPose  # the screw from the scenario's nominal pose
    duration: float  # s of station time; inf: until stopped
    status_delay_periods: int
    stall_wrench_after: float
    command_timeout_periods: int
    report_path: Path | None


def check(request: StationRequest) -> None:
    """Refuse what cannot run (one line, before anything heavy loads)."""
    if request.robot.startswith("memq://"):
        raise UsageError(
            f"--robot {request.robot}: a memq:// bus lives inside one process; a station in its own process needs a "
            "network URL such as udpm://239.255.76.67:7667?ttl=0 (or fasten --robot memq:// --station, in one process)"
        )
    if not (request.duration > 0.0):
        raise UsageError(f"--duration {request.duration}: give a positive number of seconds (default: until stopped)")
    faults(request)


def faults(request: StationRequest) -> StationFaults:
    """The request's faults, or a one-line error naming the option."""
    try:
        return StationFaults(request.status_delay_periods, request.stall_wrench_after, request.command_timeout_periods)
    except ValueError as exc:
        message = str(exc)
        for field in dataclasses.fields(StationFaults):  # the field as its option is spelt
            message = message.replace(field.name, "--" + field.name.replace("_", "-"))
        raise UsageError(message) from None


def run(request: StationRequest, log) -> str:
    """Run the station; returns its summary line (and writes ``--report``)."""
    check(request)
    robot_overrides, scenario_overrides = split_prefixed(list(request.overrides), "robot.")
    config = RobotConfig.from_overrides(request.robot, robot_overrides)
    scenario = load_scenario(request.config, scenario_overrides)
    if not scenario.perturbation.nominal:
        raise UsageError("scenario.perturbation perturbs a simulated trial's cell; the station's cell is the scenario as given")
    if scenario.simulation.engine != "drake":
        raise UsageError(f"simulation.engine = {scenario.simulation.engine}: the station simulates the driver and the arm in drake only")
    from pydrake.lcm import DrakeLcm

    from forcealign.cli.probe import write_json
    from forcealign.sim.wall_clock import WallClockStation

    try:
        bus = DrakeLcm(config.url)
    except RuntimeError as exc:
        raise UsageError(f"--robot {config.url}: the LCM URL does not open ({str(exc).splitlines()[0]})") from None
    screw = scenario.scene.screw_pose + request.screw_offset
    station = WallClockStation(scenario, config, bus, screw, faults(request), log=log)
    stop = threading.Event()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, lambda *_: stop.set())
    log(
        f"station: on {config.url}, status on {config.status_channel} every {config.status_period * 1e3:g} ms, wrench on "
        f"{config.wrench_channel}, commands on {config.command_channel}; screw at ({screw.x * 1e3:+.2f} mm, "
        f"{screw.y * 1e3:+.2f} mm, {math.degrees(screw.theta):+.2f} deg)"
    )
    report = station.run(stop, request.duration)
    lines = [report.line(config.status_period, config.realtime_rate)]
    if request.report_path is not None:
        lines.append(f"wrote {write_json(request.report_path, report.to_dict())}")
    return "\n".join(lines)
