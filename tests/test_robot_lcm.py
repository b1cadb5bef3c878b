"""The robot path: the fastening loop on an iiwa and a wrist F/T sensor over LCM, tested
hardware-in-the-loop against a simulated station (its own Drake plant behind Drake's
iiwa driver systems) on an in-process memq:// bus, and its safety: the watchdog, the
limits, the checks on every message and the one-line setup errors."""

import math
import sys
import threading
import time

import numpy as np
import pytest
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.lcm import DrakeLcm
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.control.ik import solve_tip_pose
from forcealign.control.probe import Probe, SurfaceBelief
from forcealign.control.touch_off import touch_surface
from forcealign.control.trajectory import PoseTrajectory, tip_pose_over
from forcealign.fasten.config import FasteningConfig, ScanTurnConfig
from forcealign.fasten.loop import FasteningLoop
from forcealign.fasten.predictors import OraclePredictor
from forcealign.fasten.records import FasteningTrial
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.models.arm import build_control_plant
from forcealign.robot.config import RobotConfig
from forcealign.robot.lcm import LcmBus, LcmRobot, RobotFault, RobotSetupError
from forcealign.scenario import PlanarPose, ScenarioConfig, load_scenario
from forcealign.sim.station import SimulatedStation, StationBus

SCENARIO = ScenarioConfig()
CONFIG = RobotConfig()
BIAS = np.array([0.8, -0.4, 1.5, 0.02, -0.01, 0.005])  # an untared sensor's offset, N and N m


def _station(scenario=SCENARIO, config=CONFIG, bus_class=StationBus, ready_over=None, **station_options):
    """A station on its own bus; with ``ready_over`` (a PlanarPose) its arm starts at rest with the
    tip ``approach_clearance`` over the head there, instead of at home 0.2 m up (seconds of moving)."""
    lcm = DrakeLcm("memq://")
    station = SimulatedStation(scenario, config, lcm, **station_options)
    if ready_over is not None:
        plant, arm = build_control_plant(scenario.fastener, tip_yaw=config.tool_yaw_offset)
        X_ready = tip_pose_over(ready_over, SurfaceBelief.of(scenario).head_top + config.approach_clearance)
        station.reset(solve_tip_pose(plant, arm.tip_frame, X_ready, np.array(scenario.scene.arm_home)))
    return station, bus_class(station)


class _CommandLog:
    """Every command that reaches the bus, as the driver would see it."""

    def __init__(self, lcm, channel=CONFIG.command_channel):
        self.messages = []
        lcm.Subscribe(channel, lambda data: self.messages.append(lcmt_iiwa_command.decode(data)))


def _trial(trial_id, offset_mm_deg, misalignment_mm_deg, scenario=SCENARIO):
    ox, oy, ot = offset_mm_deg
    dx, dy, dt = misalignment_mm_deg
    true = scenario.scene.screw_pose + PlanarPose(x=ox * 1e-3, y=oy * 1e-3, theta=math.radians(ot))
    return FasteningTrial(trial_id, true, true + PlanarPose(x=dx * 1e-3, y=dy * 1e-3, theta=math.radians(dt)))


def _through_lcm(trial, scenario, fastening, target):
    station, bus = _station(scenario, bias=BIAS, ready_over=trial.estimate)
    station.place_screw(trial.true_pose)
    robot = LcmRobot(scenario, CONFIG, bus)
    robot.connect()
    return FasteningLoop(robot, scenario, fastening, OraclePredictor(trial.true_pose, target)).run(trial), robot


HIL_CASES = [
    pytest.param(SCENARIO, FasteningConfig(), "misalignment", _trial(0, (0, 0, 0), (0.5, -0.5, 3.0)), id="paper, centred"),
    pytest.param(SCENARIO, FasteningConfig(), "misalignment", _trial(1, (3, -2, 5), (6.0, 2.0, 8.0)), id="paper, 6 mm off",
                 marks=pytest.mark.slow),
    # Scan and turn through LCM takes about 25 core-s (the station steps a 5 ms plant): make test-slow runs it.
    pytest.param(
        load_scenario("scan"),
        FasteningConfig(strategy=ScanTurnConfig()),
        "misalignment_E",
        _trial(2, (-4, 3, 0), (3.0, -2.0, 20.0), load_scenario("scan")),
        id="scan-turn, 20 deg",
        marks=pytest.mark.slow,
    ),
]


@pytest.mark.parametrize("scenario, fastening, target, trial", HIL_CASES)
def test_hardware_in_the_loop_fastens_as_the_direct_simulation_does(scenario, fastening, target, trial):
    through_lcm, robot = _through_lcm(trial, scenario, fastening, target)
    direct = FasteningSimulator(scenario, fastening, OraclePredictor(trial.true_pose, target)).run(trial)
    assert through_lcm.status == "ok", through_lcm.error
    # Both fasten (an oracle re-aligns onto the true pose), in about as many descents.
    assert through_lcm.success and direct.success, (through_lcm.to_dict(), direct.to_dict())
    assert abs(through_lcm.attempts - direct.attempts) <= 1
    assert through_lcm.peak_force < 40.0
    # Every command answered a valid status, and none was dropped or refused.
    assert robot.health["command"].valid == robot.stats.summary()["cycles"] > 0
    assert robot.health["status"].dropped == robot.health["command"].dropped == 0


def test_the_software_tare_removes_the_bias_and_the_tool_weight():
    station, bus = _station(bias=BIAS)
    robot = LcmRobot(SCENARIO, CONFIG, bus)
    robot.connect()
    status = robot.describe()
    assert np.abs(status["wrench_W"]).max() < 1e-6  # at rest in free space the contact wrench is zero
    assert not np.allclose(status["bias_S"], 0.0)
    assert status["status_rate_hz"] == pytest.approx(1.0 / CONFIG.status_period, rel=1e-6)


def test_a_re_tare_takes_out_a_bias_that_moved_since_connecting_and_holds_as_the_wrist_turns():
    station, bus = _station(bias=BIAS, ready_over=SCENARIO.scene.screw_pose)
    robot = LcmRobot(SCENARIO, CONFIG, bus)
    robot.connect()
    drift_S = np.array([0.3, -0.2, 0.25, 0.01, -0.008, 0.004])
    station.set_sensor_bias(BIAS + drift_S)  # the sensor's bias moved after the tare at connect

    def hold(X, duration=0.1):
        robot.start(PoseTrajectory(X).then_hold(duration))
        robot.advance_to(robot.time + duration)
        return robot.wrench_history(robot.time - duration / 2)[1].mean(axis=0)

    X_over = robot.tip_pose()
    moved = hold(X_over)
    assert np.linalg.norm(moved[:3]) == pytest.approx(np.linalg.norm(drift_S[:3]), abs=1e-3)
    robot.tare(robot.time - 0.05, robot.time)
    assert np.abs(hold(X_over)).max() < 1e-3
    # The bias is the sensor's and the tool's weight is modelled in S, so turning the bit keeps it zeroed.
    X_turned = RigidTransform(RotationMatrix.MakeZRotation(math.radians(60.0)).multiply(X_over.rotation()), X_over.translation())
    assert np.abs(hold(X_turned, 0.6)).max() < 2e-3


def test_a_dry_run_commands_nothing():
    station, bus = _station(bias=BIAS)
    commands = _CommandLog(bus.lcm)
    q0 = station.joint_positions().copy()
    robot = LcmRobot(SCENARIO, CONFIG, bus)
    robot.connect()
    robot.describe()
    for _ in range(20):
        bus.wait(CONFIG.status_period)
    assert commands.messages == [] and robot.health["command"].valid == 0
    assert np.abs(station.joint_positions() - q0).max() < 1e-9  # the driver held the arm


def _started(scenario=SCENARIO, bus_class=StationBus, config=CONFIG):
    estimate = scenario.scene.screw_pose + PlanarPose(x=0.004)
    station, bus = _station(scenario, config, bus_class, ready_over=estimate)
    robot = LcmRobot(scenario, config, bus)
    robot.connect()
    probe = Probe(robot, scenario)
    probe.start(probe.plan(estimate), 40.0)
    return station, bus, robot


def test_a_disconnected_robot_sends_nothing_and_ignores_what_arrives():
    station, bus, robot = _started()
    robot.advance_to(robot.time + 0.02)
    bus.wait(CONFIG.status_period)  # the last command reaches the station
    sent, heard = robot.health["command"].valid, robot.health["status"].valid
    assert sent > 0
    commands = _CommandLog(bus.lcm)  # from here on
    robot.disconnect()
    for _ in range(10):
        bus.wait(CONFIG.status_period)  # the driver keeps publishing
    assert robot.health["status"].valid == heard  # nothing is handled any more
    with pytest.raises(RobotFault, match="robot stopped: disconnected"):
        robot.advance_to(robot.time + 0.02)
    assert len(commands.messages) == robot.health["command"].valid - sent == 0


def test_the_watchdog_stops_commanding_on_a_stale_status():
    station, bus, robot = _started()
    commands = _CommandLog(bus.lcm)
    robot.advance_to(robot.time + 0.1)
    sent = robot.health["command"].valid
    assert sent >= 19  # one per 5 ms status
    bus.stalled = True
    with pytest.raises(RobotFault, match=r"no valid lcmt_iiwa_status on IIWA_STATUS for 3 periods of 5 ms"):
        robot.advance_to(robot.time + 0.1)
    bus.stalled = False  # the status comes back: the robot stays stopped
    with pytest.raises(RobotFault, match="robot stopped"):
        robot.advance_to(robot.time + 0.1)
    bus.wait(CONFIG.status_period)  # deliver whatever is still on the bus
    assert robot.health["command"].valid == len(commands.messages) == sent


class _HostileBus(StationBus):
    """Before each driver period, a malformed or out-of-range message on the status channel."""

    def __init__(self, station):
        super().__init__(station)
        self.sent = 0

    def wait(self, timeout):
        good = lcmt_iiwa_status.decode(self._last) if getattr(self, "_last", None) else None
        bad = [b"\x00" * 5, b"not an lcm message at all", lcmt_iiwa_command().encode()]
        if good is not None:
            for change in (
                lambda m: setattr(m, "num_joints", 6),
                lambda m: setattr(m, "joint_position_measured", [math.nan] * 7),
                lambda m: setattr(m, "joint_position_measured", [100.0] * 7),
                lambda m: setattr(m, "joint_velocity_estimated", [50.0] * 7),
                lambda m: setattr(m, "utime", m.utime + 20_000_000),  # a clock that jumps 20 s
            ):
                message = lcmt_iiwa_status.decode(self._last)
                change(message)
                message.utime += 1
                bad.append(message.encode())
            bad.append(self._last)  # a replay: utime does not advance
        self.lcm.Publish(self.station.config.status_channel, bad[self.sent % len(bad)])
        self.sent += 1
        super().wait(timeout)

    def remember(self, data):
        """Keep the station's own statuses (7 joints, finite), the template of the bad ones."""
        try:
            message = lcmt_iiwa_status.decode(data)
        except ValueError:
            return
        q = np.array(message.joint_position_measured)
        if message.num_joints == 7 and np.all(np.isfinite(q)) and np.abs(q).max() < 10 and message.utime % 1000 == 0:
            self._last = data


def test_malformed_and_out_of_range_messages_are_dropped_and_never_become_commands():
    trial = _trial(3, (0, 0, 0), (4.0, 0.0, 0.0))
    station, bus = _station(bus_class=_HostileBus, ready_over=trial.estimate)
    bus.lcm.Subscribe(CONFIG.status_channel, bus.remember)
    commands = _CommandLog(bus.lcm)
    robot = LcmRobot(SCENARIO, CONFIG, bus)
    robot.connect()
    station.place_screw(trial.true_pose)
    result = FasteningLoop(robot, SCENARIO, FasteningConfig(), OraclePredictor(trial.true_pose)).run(trial)
    assert result.success and result.status == "ok"
    health = robot.health["status"]
    assert health.dropped >= bus.sent - 1 and health.last_problem
    # One command per valid status the loop cycled on, each echoing that status's utime.
    while bus.lcm.HandleSubscriptions(0) > 0:  # the last command is still on the bus
        pass
    assert len(commands.messages) == robot.stats.summary()["cycles"]
    assert all(np.all(np.isfinite(m.joint_torque)) and m.num_joints == 0 for m in commands.messages)
    assert len({m.utime for m in commands.messages}) == len(commands.messages)


def test_a_force_above_the_robots_limit_stops_it():
    config = RobotConfig(max_force=3.0)
    station, bus, robot = _started(config=config)
    commands = _CommandLog(bus.lcm)
    with pytest.raises(RobotFault, match=r"the wrench reads [\d.]+ N, above robot.max_force = 3 N"):
        robot.advance_to(robot.time + 20.0)
    sent = robot.health["command"].valid
    with pytest.raises(RobotFault):
        robot.advance_to(robot.time + 1.0)
    bus.wait(CONFIG.status_period)
    assert robot.health["command"].valid == len(commands.messages) == sent


def test_an_external_torque_above_the_drivers_limit_stops_it():
    config = RobotConfig(max_external_torque=(0.5,) * 7)
    station, bus, robot = _started(config=config)
    with pytest.raises(RobotFault, match=r"joint \d external torque"):
        robot.advance_to(robot.time + 20.0)


def test_a_joint_near_its_limit_stops_the_robot_before_it_commands():
    station, bus = _station()
    q = np.array(SCENARIO.scene.arm_home)
    q[6] = math.radians(174.5)
    station.reset(q)
    commands = _CommandLog(bus.lcm)
    with pytest.raises(RobotFault, match=r"joint 7 at 174.5 deg is within 1.0 deg of its limits"):
        LcmRobot(SCENARIO, CONFIG, bus).connect()
    assert commands.messages == []


def test_a_target_outside_the_workspace_is_refused_before_any_command():
    station, bus = _station()
    commands = _CommandLog(bus.lcm)
    robot = LcmRobot(SCENARIO, RobotConfig(workspace={"x_range": (0.3, 0.5)}), bus)
    robot.connect()
    with pytest.raises(RobotSetupError, match=r"target tip position \(0.5\d+, .* is outside the workspace x \(0.3, 0.5\)"):
        probe = Probe(robot, SCENARIO)
        probe.start(probe.plan(SCENARIO.scene.screw_pose), 40.0)
    assert commands.messages == []


def test_a_missing_channel_is_one_line_naming_it():
    bus = LcmBus("memq://")
    with pytest.raises(RobotSetupError, match=r"^no valid lcmt_iiwa_status on IIWA_STATUS within 0.05 s at memq://") as info:
        LcmRobot(SCENARIO, RobotConfig(connect_timeout=0.05), bus).connect()
    assert "\n" not in str(info.value)


def test_a_wrong_message_type_is_named():
    station, bus = _station()
    config = RobotConfig(status_channel="WRONG", connect_timeout=0.05)
    robot = LcmRobot(SCENARIO, config, bus)
    for _ in range(3):
        bus.lcm.Publish("WRONG", lcmt_iiwa_command().encode())
    with pytest.raises(RobotSetupError, match="a lcmt_iiwa_command message where lcmt_iiwa_status belongs"):
        robot.connect()


def test_a_sensor_that_is_not_tared_is_one_line():
    station, bus = _station(bias=BIAS)
    with pytest.raises(RobotSetupError, match=r"the F/T sensor on WRIST_FT is not tared: at rest in free space it reads"):
        LcmRobot(SCENARIO, RobotConfig(tare="sensor"), bus).connect()
    station, bus = _station(tared=True)
    robot = LcmRobot(SCENARIO, RobotConfig(tare="sensor"), bus)
    robot.connect()  # a tared sensor passes
    assert np.abs(robot.describe()["wrench_W"]).max() < 1e-6


def test_robot_config_refuses_a_tool_yaw_the_socket_is_not_symmetric_under():
    with pytest.raises(ValueError, match="multiple of 60 deg"):
        RobotConfig(tool_yaw_offset=0.3)
    with pytest.raises(ValueError, match="three different channels"):
        RobotConfig(wrench_channel="IIWA_STATUS")


class _LateBus(StationBus):
    """With ``lag`` set, one wait lets that many driver periods pass: a loop that computed too long."""

    lag = 0

    def wait(self, timeout):
        for _ in range(max(self.lag, 1) - 1):
            self.station.step()
        super().wait(timeout)


def test_a_loop_that_falls_behind_the_driver_stops_instead_of_jerking_the_arm():
    station, bus, robot = _started(bus_class=_LateBus)
    robot.advance_to(robot.time + 0.05)
    sent = robot.health["command"].valid
    bus.lag = 6
    with pytest.raises(RobotFault, match=r"the loop fell behind: 30 ms since the last command"):
        robot.advance_to(robot.time + 0.1)
    assert robot.health["command"].valid == sent


def test_the_watchdog_stops_commanding_on_a_stale_wrench():
    station, bus, robot = _started()
    robot.advance_to(robot.time + 0.05)
    sent = robot.health["command"].valid
    station.wrench_stalled = True
    with pytest.raises(RobotFault, match=r"no valid lcmt_force_torque on WRIST_FT for 30 ms"):
        robot.advance_to(robot.time + 0.2)
    assert robot.health["command"].valid - sent <= 6  # at most the 30 ms of patience


@pytest.mark.slow
def test_a_touch_off_through_lcm_finds_the_surface_and_fastens():
    scenario = load_scenario("scan")
    fastening = FasteningConfig(strategy=ScanTurnConfig(touch_off=True))
    trial = _trial(4, (-4, 3, 0), (3.0, -2.0, 20.0), scenario)
    through_lcm, robot = _through_lcm(trial, scenario, fastening, "misalignment_E")
    assert through_lcm.success and through_lcm.attempts <= 2, through_lcm.to_dict()
    # The touch-off alone, through the same robot: it finds the surface where it is.
    strategy = fastening.strategy
    at = trial.estimate + PlanarPose(x=strategy.touch_off_offsets[0][0], y=strategy.touch_off_offsets[0][1])
    touched = touch_surface(Probe(robot, scenario), at, strategy.touch_off_reach, strategy.axial.max_speed, fastening.force_limit)
    assert touched.surface_height == pytest.approx(scenario.scene.surface_height, abs=2e-4)


def test_a_braked_station_holds_the_arm_whatever_is_commanded():
    station, bus, robot = _started()
    robot.advance_to(robot.time + 0.1)
    station.brake()
    q_braked = station.joint_positions()
    robot.advance_to(robot.time + 0.1)  # the robot still commands; the locked joints do not move
    assert np.abs(station.joint_velocities()).max() == 0.0
    assert np.abs(station.joint_positions() - q_braked).max() < 1e-12


def _command(utime):
    message = lcmt_iiwa_command()
    message.utime, message.num_joints, message.num_torques = utime, 0, 7
    message.joint_position, message.joint_torque = [], [0.0] * 7
    return message.encode()


def test_the_wall_clock_station_delays_statuses_and_brakes_when_they_go_unanswered():
    from forcealign.sim.faults import StationFaults
    from forcealign.sim.wall_clock import WallClockStation

    bus = DrakeLcm("memq://")
    station = WallClockStation(SCENARIO, CONFIG, bus, SCENARIO.scene.screw_pose, StationFaults(status_delay_periods=2), log=lambda _: None)
    heard = []
    bus.Subscribe(CONFIG.status_channel, lambda data: heard.append(lcmt_iiwa_status.decode(data).utime))
    for _ in range(5):
        station.step()
        bus.HandleSubscriptions(0)
    # Five periods measured, the last two still held back: each status reaches the bus two periods late.
    assert heard == [5000, 10000, 15000]
    bus.Publish(CONFIG.command_channel, _command(heard[-1]))
    for _ in range(4):  # the command, then three statuses without an answer: still within the driver's patience
        station.step()
        bus.HandleSubscriptions(0)
    assert not station.station.braked and station.report.commands == 1
    station.step()  # a fourth unanswered status: the driver brakes
    station.step()
    assert station.station.braked and "4 statuses went unanswered (more than 3)" in station.report.braked_why
    bus.Publish(CONFIG.command_channel, _command(heard[-1]))
    station.step()
    assert station.report.ignored_commands == 1 and station.report.commands == 1


class _FakeDriver:
    """A driver and sensor on the wall clock in a thread of this process: a fixed status (the arm
    at rest at home) and the tool's weight, every ``config.status_period``, on ``lcm``; it counts the commands."""

    def __init__(self, lcm, config=CONFIG):
        self.lcm, self.config, self.commands = lcm, config, 0
        plant, arm = build_control_plant(SCENARIO.fastener, tip_yaw=config.tool_yaw_offset)
        context = plant.CreateDefaultContext()
        plant.SetPositions(context, np.array(SCENARIO.scene.arm_home))
        R_WS = arm.sensor_frame.CalcPoseInWorld(context).rotation().matrix()
        inertia = arm.tool.default_spatial_inertia()
        from forcealign.models.arm import weight_wrench

        weight = weight_wrench(R_WS.T @ (inertia.get_mass() * plant.gravity_field().gravity_vector()), inertia.get_com())
        self.wrench = lcmt_force_torque()
        self.wrench.fx, self.wrench.fy, self.wrench.fz, self.wrench.tx, self.wrench.ty, self.wrench.tz = (float(v) for v in weight)
        lcm.Subscribe(config.command_channel, self._on_command)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _on_command(self, data):
        self.commands += 1

    def _run(self):
        status = lcmt_iiwa_status()
        status.num_joints = 7
        status.joint_position_measured = status.joint_position_commanded = list(SCENARIO.scene.arm_home)
        status.joint_position_ipo = [0.0] * 7
        for name in ("joint_velocity_estimated", "joint_torque_measured", "joint_torque_commanded", "joint_torque_external"):
            setattr(status, name, [0.0] * 7)
        start, k = time.monotonic(), 0
        while not self._stop.is_set():
            k += 1
            status.utime = round(k * self.config.status_period * 1e6)
            self.lcm.Publish(self.config.status_channel, status.encode())
            self.lcm.Publish(self.config.wrench_channel, self.wrench.encode())
            time.sleep(max(0.0, start + k * self.config.status_period - time.monotonic()))

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def test_on_a_real_time_bus_the_cycle_runs_in_its_own_thread_until_disconnected():
    # A 20 ms period: three threads of one process on a loaded CI machine, and the mechanics are the point.
    config = RobotConfig(status_period=0.02, wrench_timeout=0.1, tare_samples=20)
    bus = LcmBus("memq://")
    switch_interval = sys.getswitchinterval()
    with _FakeDriver(bus.lcm, config) as driver:
        robot = LcmRobot(SCENARIO, config, bus)
        robot.connect()
        with pytest.raises(RobotSetupError, match="connected already"):
            robot.connect()
        X_WT = robot.tip_pose()
        t0 = robot.time
        robot.start(PoseTrajectory(X_WT, start_time=t0).then_hold(2.0))
        assert any(thread.name == "forcealign command cycle" for thread in threading.enumerate())
        time.sleep(0.3)  # the caller does something else: the robot's clock runs on
        assert robot.time > t0 + 0.1
        assert robot.advance_to(robot.time + 0.2) and robot.time >= t0 + 0.3
        robot.disconnect()
        bus.lcm.HandleSubscriptions(0)  # the cycle's thread is gone: what it sent reaches the driver here
        sent = driver.commands
        assert sent == robot.health["command"].valid > 0
        time.sleep(0.05)  # the driver goes on publishing statuses; nothing answers them
        bus.lcm.HandleSubscriptions(0)
        assert driver.commands == sent
    assert sys.getswitchinterval() == switch_interval


def test_a_realtime_rate_that_does_not_match_the_driver_is_refused_on_connecting():
    config = RobotConfig(realtime_rate=0.25)
    bus = LcmBus("memq://", config.realtime_rate)
    refused = r"statuses arrive \d+ times a second of the robot's time, not 200: .*robot.realtime_rate = 0.25 do not match"
    with _FakeDriver(bus.lcm, config), pytest.raises(RobotSetupError, match=refused):
        LcmRobot(SCENARIO, config, bus).connect()
