"""``forcealign fasten``: one trial, printed attempt by attempt, in the simulation or on a robot over LCM.

:class:`FastenRequest` is the command's typed scenario (what to fasten, with which
method, where); :func:`check` refuses a contradictory one before anything heavy loads,
and :func:`run` runs it. Drake, torch and the robot's LCM stack load only in :func:`run`,
so a bad option is refused in well under a second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from forcealign.cli.errors import UsageError, check_probe
from forcealign.fasten.config import FasteningConfig, ReferenceName, StrategyName, strategy_config
from forcealign.fasten.records import TrialResult
from forcealign.overrides import split_prefixed
from forcealign.robot.config import RobotConfig
from forcealign.scenario import PlanarPose, ScenarioConfig, load_scenario

if TYPE_CHECKING:
    from forcealign.fasten.registry import Method



@dataclass(frozen=True)
class FastenRequest:
    """One fastening trial as the command line describes it."""

    strategy: StrategyName
    model: Path | None
    fine_model: Path | None
    reference: ReferenceName | None
    strategy_overrides: tuple[str, ...]
    config: str | None  # a scenario file or preset; None: the method's own (registry.method)
    overrides: tuple[str, ...]  # --set items, robot.FIELD=VALUE ones included
    estimate_error: PlanarPose  # --dx/--dy/--dtheta
    screw_offset: PlanarPose  # --screw-x/--screw-y/--screw-theta: the simulated screw from the nominal pose
    max_attempts: int
    json_path: Path | None
    record: Path | None
    robot: str | None  # an LCM URL
    dry_run: bool
    station: bool  # the simulated station in this process, lockstep
    remote_station: bool  # the robot at --robot is a `forcealign station` in another process, its screw at screw_offset


def check(request: FastenRequest) -> None:
    """Refuse options that contradict each other (one line, before anything heavy loads)."""
    robot = request.robot
    simulated = request.station or request.remote_station  # the robot has a true screw pose
    if robot is None and (request.dry_run or simulated):
        raise UsageError("--dry-run, --station and --remote-station go with --robot URL")
    if request.station and request.remote_station:
        raise UsageError("give one of --station (in this process) or --remote-station (a forcealign station in another)")
    if robot is not None and request.record is not None:
        raise UsageError("--record records the simulation; with --robot there is nothing to record")
    if robot is not None and not simulated and request.screw_offset != PlanarPose():
        raise UsageError(
            "--screw-x/--screw-y/--screw-theta place the simulated screw: with a robot, only a --station (or a "
            "--remote-station, started with the same offsets) has one"
        )
    if robot is not None and request.station and not robot.startswith("memq://"):
        raise UsageError(f"--station runs the simulated station in this process: it needs --robot memq://, not {robot!r}")
    if robot is not None and robot.startswith("memq://") and not request.station:
        raise UsageError("--robot memq:// is a bus inside this process: add --station for the simulated station, or give "
                         "the robot's network URL (udpm://...)")
    if robot is not None and request.reference == "oracle" and not simulated:
        raise UsageError("--reference oracle needs the true screw pose, which only a --station or --remote-station rehearsal has")
    if not request.dry_run and (request.model is None) == (request.reference is None):
        raise UsageError("give exactly one of --model DIR or --reference oracle|zero")
    if request.fine_model is not None and request.model is None:
        raise UsageError("--fine-model goes with --model: a reference needs no scan models")
    if request.fine_model is not None and request.strategy != "scan-turn":
        raise UsageError(f"--fine-model is for a scan strategy (scan-turn), not --strategy {request.strategy}")
    strategy_config(request.strategy, request.strategy_overrides)  # a bad --strategy-set value


def run(request: FastenRequest) -> str:
    """Fasten in the simulation, or with ``request.robot`` on the robot (a dry run only reports it)."""
    from forcealign.fasten.scenarios import method_scenario

    check(request)
    robot_overrides, scenario_overrides = split_prefixed(list(request.overrides), "robot.")
    if request.robot is None and robot_overrides:
        raise UsageError(f"--set {robot_overrides[0]}: robot.* settings go with --robot URL")
    # A bad robot.* or scenario value is refused here, before Drake loads.
    robot_config = None if request.robot is None else RobotConfig.from_overrides(request.robot, robot_overrides)
    given = None if request.config is None else load_scenario(request.config)
    scenario = method_scenario(request.strategy, request.model, scenario=given, scenario_overrides=scenario_overrides)
    strategy_config(request.strategy, request.strategy_overrides).check(scenario)  # e.g. touch-off points too close
    # With --robot, the arm (or a station, which simulates in Drake) is at the URL: an engine asked
    # for is refused. A model trained in MuJoCo carries its engine in its scenario; it may drive a robot.
    asked = [o for o in scenario_overrides if o.startswith("simulation.engine=")]
    if request.robot is not None and (asked or (given is not None and given.simulation.engine != "drake")):
        where = f"--set {asked[0]}" if asked else f"--config {request.config} (simulation.engine = {given.simulation.engine})"  # type: ignore[union-attr]
        raise UsageError(f"{where}: the engine is a simulation's; with --robot the arm (or its station, in drake) is at the URL")
    from forcealign.fasten import registry  # Drake, from here on

    # In the simulation the true pose is the nominal one moved; on a robot only a station has one
    # (in this process, or in its own, started with the same --screw-x/--screw-y/--screw-theta).
    known = request.robot is None or request.station or request.remote_station
    true_pose = scenario.scene.screw_pose + request.screw_offset if known else None
    method = None
    if request.model is not None or request.reference is not None:  # a dry run needs neither
        method = registry.method(
            request.strategy, request.model, request.fine_model, reference=request.reference, true_pose=true_pose,
            strategy_overrides=request.strategy_overrides, scenario=scenario,
            fastening=FasteningConfig(max_attempts=request.max_attempts),
        )
    if robot_config is not None:
        return _on_robot(request, scenario, method, robot_config, true_pose)
    assert method is not None and true_pose is not None
    from forcealign.sim.engines import VIEWABLE

    if request.record is not None and method.scenario.simulation.engine not in VIEWABLE:
        raise UsageError(f"--record: the trial runs in {method.scenario.simulation.engine} (the model's training engine); "
                         "a Meshcat recording needs --engine drake")
    return _in_simulation(request, method, true_pose)


def _in_simulation(request: FastenRequest, method: Method, true_pose: PlanarPose) -> str:
    from forcealign.cli.probe import write_json
    from forcealign.fasten.records import FasteningTrial
    from forcealign.fasten.simulation import FasteningSimulator
    from forcealign.visualization import head_top, local_meshcat, write_recording

    meshcat = local_meshcat() if request.record is not None else None
    simulator = FasteningSimulator(method.scenario, method.fastening, method.predictor(), meshcat=meshcat)
    result = simulator.run(FasteningTrial(0, true_pose, true_pose + request.estimate_error))
    check_probe(result.status == "ok", result.error, "the screw pose and estimate")
    lines = [summarize_trial(result)]
    if request.json_path is not None:
        lines.append(f"wrote {write_json(request.json_path, result.to_dict())}")
    if meshcat is not None and request.record is not None:
        lines.append(f"wrote {write_recording(meshcat, request.record, look_at=head_top(method.scenario, true_pose))}")
    return "\n".join(lines)


def _on_robot(
    request: FastenRequest, scenario: ScenarioConfig, method: Method | None, robot_config: RobotConfig, station_screw: PlanarPose | None
) -> str:
    """Connect to the iiwa and F/T sensor at ``--robot`` and fasten the screw the vision
    system put at ``scene.screw_pose + estimate error`` (or, with ``--dry-run``, only print
    the robot's and sensor's status). With ``--station`` a simulated station runs on the
    same in-process bus with the screw at ``station_screw``: a rehearsal."""
    from pydrake.lcm import DrakeLcm

    from forcealign.cli.probe import write_json
    from forcealign.fasten.loop import FasteningLoop
    from forcealign.fasten.records import FasteningTrial
    from forcealign.robot.lcm import LcmRobot
    from forcealign.robot.process import RobotProcess
    from forcealign.sim.station import SimulatedStation, StationBus

    if not scenario.perturbation.nominal:
        raise UsageError("scenario.perturbation perturbs the simulated cell; on a robot (or its station) the cell is what it is")
    # Loaded before connecting: once the robot is being commanded, nothing may stall the loop.
    predictor = None if request.dry_run or method is None else method.predictor()
    robot: LcmRobot | RobotProcess
    if request.station:  # lockstep, in this process
        assert station_screw is not None
        station = SimulatedStation(scenario, robot_config, DrakeLcm(robot_config.url))
        station.place_screw(station_screw)
        robot = LcmRobot(scenario, robot_config, StationBus(station))
    else:  # on the wall clock: the command cycle in a process of its own, out of the strategy's way
        robot = RobotProcess(scenario, robot_config)
    with robot:
        robot.connect()
        if request.dry_run or method is None or predictor is None:
            return describe_robot(robot)
        estimate = scenario.scene.screw_pose + request.estimate_error
        result = FasteningLoop(robot, scenario, method.fastening, predictor).run(FasteningTrial(0, station_screw, estimate))
    check_probe(result.status == "ok", result.error, "the estimate")
    stats = robot.stats.summary()
    rate = robot_config.realtime_rate
    wall = "" if rate == 1.0 or request.station else f" ({robot_config.status_period / rate * 1e3:g} ms of wall time)"
    lines = [
        summarize_trial(result),
        f"{stats['cycles']} control cycles of {robot_config.status_period * 1e3:g} ms{wall}: status to command "
        f"{stats['latency_median_s'] * 1e3:.2f} ms median, {stats['latency_p99_s'] * 1e3:.2f} ms p99; computing between "
        f"commands {stats['compute_between_p99_s'] * 1e3:.2f} ms p99, {stats['compute_between_max_s'] * 1e3:.1f} ms at most",
    ]
    if request.json_path is not None:
        lines.append(f"wrote {write_json(request.json_path, result.to_dict())}")
    return "\n".join(lines)


def summarize_trial(result: TrialResult) -> str:
    mm = lambda pose: f"({pose[0] * 1e3:+.2f} mm, {pose[1] * 1e3:+.2f} mm, {math.degrees(pose[2]):+.2f} deg)"  # noqa: E731
    known = bool(np.all(np.isfinite(result.true_pose)))  # a robot's trial has no true pose
    reference = result.true_pose if known else (0.0, 0.0, 0.0)
    error = np.subtract(result.initial_estimate, reference)
    lines = [f"estimate error {mm(error)}" if known else f"estimate {mm(error)} (the true pose is unknown)"]
    for k, a in enumerate(result.attempt_log, start=1):
        off = np.subtract(a.estimate, reference)
        what = "engaged" if a.engaged else ("aborted at the force limit" if a.aborted else "missed")
        if a.turned:
            what = f"turned in place, {what}"
        if a.landed == "surface":
            what = f"{what} (landed beside the head)"
        said = f"; model says off by {mm(a.correction)}{' (OOD)' if a.ood else ''}" if not (a.engaged or a.aborted) else ""
        aim = f"aim off by {mm(off)}" if known else f"aim at {mm(off)}"
        lines.append(f"attempt {k}: {aim}: {what}, |F| {np.linalg.norm(a.wrench[:3]):.2f} N, peak {a.peak_force:.2f} N{said}")
    outcome = "success" if result.success else f"failed ({result.failure_cause}{': ' + result.error if result.error else ''})"
    lines.append(f"{outcome} after {result.attempts} attempt(s); simulated {result.sim_time:.2f} s in {result.compute_time:.2f} s")
    return "\n".join(lines)


def describe_robot(robot) -> str:
    """What a dry run prints: the streams, the arm, the tare; it commands nothing."""
    state = robot.describe()
    config = robot.config
    dropped = "; ".join(f"{name}: {n} dropped (last: {why})" for name, (n, why) in state["dropped"].items()) or "none dropped"
    return "\n".join(
        [
            f"robot at {config.url}: status on {config.status_channel} at {state['status_rate_hz']:.1f} Hz "
            f"(driver period {config.status_period * 1e3:g} ms), wrench on {config.wrench_channel} at {state['wrench_rate_hz']:.1f} Hz; {dropped}",
            "joint angles (deg): " + ", ".join(f"{v:.2f}" for v in state["q_deg"])
            + f"; nearest joint limit {state['joint_limit_room_deg']:.1f} deg away",
            "tip position (m): ({:.4f}, {:.4f}, {:.4f})".format(*state["tip_position_m"])
            + "; rotation vector (deg): ({:.2f}, {:.2f}, {:.2f})".format(*state["tip_rotation_vector_deg"]),
            f"tare ({state['tare']}): bias in S " + ", ".join(f"{v:+.4f}" for v in state["bias_S"])
            + "; tared wrench in W " + ", ".join(f"{v:+.4f}" for v in state["wrench_W"]) + " (N, N m)",
            f"dry run: commanded nothing ({state['commands_sent']} commands sent)",
        ]
    )
