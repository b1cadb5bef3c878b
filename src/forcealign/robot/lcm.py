"""A KUKA iiwa and a wrist F/T sensor driven over LCM, as the fastening loop's :class:`Robot`.

The robot side of drake-iiwa-driver's protocol: ``lcmt_iiwa_status`` arrives every
driver period, and each one is answered with one ``lcmt_iiwa_command`` in torque-only
mode (the robot's own controller compensates gravity and adds the commanded torque).
The wrist sensor publishes ``lcmt_force_torque`` on its own channel.

Every cycle runs the same controller as the simulation
(:func:`forcealign.control.controller.add_controller`), in a small Drake diagram of its
own: Drake's ``IiwaStatusReceiver`` feeds the Cartesian impedance controller, whose
torque, clipped to ``robot.torque_limit_fraction`` of the effort limits, goes out
through Drake's ``IiwaCommandSender``; the accommodation controller reads the tared
wrench, rotated into W with the measured wrist pose. Nothing here imports the simulator.

Nothing reaches that diagram, and nothing leaves it for the robot, without passing
a gate: each message from the bus is decoded and checked (size, finite values,
plausible ranges) before it is handed on over a private in-process bus, and each
command is checked the same way before it is forwarded. A message that fails is
counted and dropped; it never crashes the loop and never becomes a command. A valid
status past a safety limit (joint limits, speeds, external torques, the wrench)
stops the robot: no further command is sent, and the driver holds the arm. So does a
status or wrench stream that goes quiet for ``watchdog_periods`` periods.

On a real bus (:class:`LcmBus`, the wall clock) the cycle runs in a thread of its own
from the first :meth:`LcmRobot.start` on: it answers every status with a command from
the last reference it was handed, whatever the caller is computing (a prediction,
planning a scan), and the primitives hand it references and read what it measured
under one lock. A driver that goes unanswered for a few periods faults or jerks the
arm, so the cycle must not wait for the strategy. On a lockstep bus
(:class:`forcealign.sim.station.StationBus`), where no time passes unless the robot
waits, the cycle runs in the caller's thread, cycle by cycle, and a trial is deterministic.
A thread still shares the interpreter's lock with the caller's Python, so a robot driven
from a program that computes (``forcealign fasten --robot URL``) runs in a process of its
own: :class:`forcealign.robot.process.RobotProcess`.
"""

from __future__ import annotations

import functools
import math
import struct
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, Concatenate, ParamSpec, Protocol, TypeVar

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.lcm import DrakeLcm, DrakeLcmInterface
from pydrake.manipulation import IiwaCommandSender, IiwaControlMode, IiwaStatusReceiver
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JointActuatorIndex
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, TriggerType
from pydrake.systems.lcm import LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Multiplexer

from forcealign.control.controller import add_controller
from forcealign.control.robot import Robot
from forcealign.control.trajectory import PoseTrajectory, Reference, move_time, rotation_error
from forcealign.errors import RunError
from forcealign.models.arm import JOINTS, build_control_plant, rotate_wrench, weight_wrench
from forcealign.robot.config import RobotConfig
from forcealign.scenario import ScenarioConfig

MESSAGE_TYPES = {t.__name__: t for t in (lcmt_iiwa_status, lcmt_iiwa_command, lcmt_force_torque)}
# Joint speeds beyond this many times the data sheet's cannot be a real reading.
IMPLAUSIBLE_SPEED = 3.0
# A sensor reading beyond this cannot be a wrist F/T sensor's (N, N m).
IMPLAUSIBLE_WRENCH = (2000.0, 200.0)
# A status whose clock jumps further than this (us) cannot follow the last one.
MAX_UTIME_JUMP = 10_000_000
# s between two polls of a real bus: DrakeLcm.HandleSubscriptions holds the GIL while it
# blocks, which would stop every other thread of the process, so a wait polls and sleeps.
POLL_PERIOD = 2e-4
# s: how long the interpreter lets one thread run before it hands the GIL on, while a
# command cycle runs in its own thread (Python's default, 5 ms, is a whole driver period).
SWITCH_INTERVAL = 1e-4


class RobotFault(RunError):
    """The robot stopped: a safety limit, a silent stream, or a setup it cannot run with.
    Not a RuntimeError: a fault ends the run, not just a trial."""


class RobotSetupError(RobotFault):
    """The robot cannot start: a missing channel, a wrong message type, an untared sensor, a bad target."""

    exit_status: ClassVar[int] = 2


class BadMessage(ValueError):
    pass


class Bus(Protocol):
    """Where the messages come from, and the clock the watchdog reads."""

    lcm: DrakeLcmInterface
    url: str  # for messages
    # True: the robot's time passes on its own (a driver on the wall clock), and the command
    # cycle runs in a thread of its own. False: time passes only in wait() (a lockstep station).
    realtime: bool

    def wait(self, timeout: float) -> None:
        """Handle what arrives within ``timeout`` s (return early once something did)."""

    def now(self) -> float:
        """Monotonic s."""


class LcmBus:
    """A real LCM network (or ``memq://``), on the wall clock; with ``realtime_rate`` below
    1 (a station slower than real time), on the wall clock slowed by that much."""

    realtime = True

    def __init__(self, url: str, realtime_rate: float = 1.0):
        try:
            self.lcm = DrakeLcm(url)
        except RuntimeError as exc:
            raise RobotSetupError(f"LCM URL {url!r} does not open: {str(exc).splitlines()[0]}") from None
        self.url = url
        self.realtime_rate = realtime_rate

    def wait(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout / self.realtime_rate
        while self.lcm.HandleSubscriptions(0) == 0:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            time.sleep(min(POLL_PERIOD, left))

    def now(self) -> float:
        return time.monotonic() * self.realtime_rate


def decode(kind: Any, data: bytes) -> Any:
    """``data`` as a ``kind`` message, or BadMessage naming what it is instead."""
    try:
        return kind.decode(data)
    except (ValueError, struct.error, IndexError, TypeError, OverflowError) as exc:
        fingerprint = bytes(data[:8])
        for name, other in MESSAGE_TYPES.items():
            if other is not kind and fingerprint == other._get_packed_fingerprint():
                raise BadMessage(f"a {name} message where {kind.__name__} belongs") from None
        raise BadMessage(f"not a {kind.__name__} message ({type(exc).__name__}: {exc})") from None


def _vector(message, name: str, length: int) -> np.ndarray:
    values = np.asarray(getattr(message, name), dtype=float)
    if values.shape != (length,):
        raise BadMessage(f"{name} has {values.size} values, expected {length}")
    if not np.all(np.isfinite(values)):
        raise BadMessage(f"{name} is not finite: {values.tolist()}")
    return values


@dataclass(frozen=True)
class Status:
    """One checked ``lcmt_iiwa_status``."""

    utime: int
    q: np.ndarray
    v: np.ndarray
    torque_external: np.ndarray
    data: bytes
    arrived: float  # bus clock


@dataclass
class StreamHealth:
    """What arrived on one channel: valid messages, dropped ones and why the last one was."""

    channel: str
    valid: int = 0
    dropped: int = 0
    last_problem: str = ""
    first: float = math.nan  # bus clock
    last: float = math.nan

    def accept(self, now: float) -> None:
        self.valid += 1
        self.first = now if math.isnan(self.first) else self.first
        self.last = now

    def reject(self, problem: BadMessage) -> None:
        self.dropped += 1
        self.last_problem = str(problem)

    def rate(self) -> float:
        """Valid messages per second, over the span they arrived in."""
        span = self.last - self.first
        return (self.valid - 1) / span if self.valid > 1 and span > 0 else math.nan


@dataclass
class CycleStats:
    """Per-cycle costs on the robot side (wall clock): from a status's arrival to the
    command that answers it, and the computing between two commands (the gap less the
    time spent waiting for the status; it includes whatever the loop does between
    cycles, the model's prediction too). Both must stay under the driver's period."""

    latencies: list[float] = field(default_factory=list)
    gaps: list[float] = field(default_factory=list)  # wall s between two commands, less the waits for status
    last_sent: float = math.nan
    waited: float = 0.0  # wall s spent waiting for status since the last command

    def summary(self) -> dict[str, float]:
        if not self.latencies:
            return {"cycles": 0}
        values = np.array(self.latencies)
        gaps = np.array(self.gaps) if self.gaps else np.zeros(1)
        return {
            "cycles": len(values),
            "latency_median_s": float(np.median(values)),
            "latency_p99_s": float(np.percentile(values, 99)),
            "latency_max_s": float(values.max()),
            "compute_between_median_s": float(np.median(gaps)),
            "compute_between_p99_s": float(np.percentile(gaps, 99)),
            "compute_between_max_s": float(gaps.max()),
        }


class _History:
    """The cycle's wrench samples, in a buffer that doubles when full: reading the recent
    ones costs a search and a copy of those, however long the trial."""

    def __init__(self, capacity: int = 4096):
        self._t = np.empty(capacity)
        self._w = np.empty((capacity, 6))
        self._n = 0

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        self._n = 0

    def append(self, t: float, wrench: np.ndarray) -> None:
        if self._n == len(self._t):
            self._t = np.concatenate([self._t, np.empty_like(self._t)])
            self._w = np.concatenate([self._w, np.empty_like(self._w)])
        self._t[self._n], self._w[self._n] = t, wrench
        self._n += 1

    def last(self) -> np.ndarray:
        return self._w[self._n - 1].copy()

    def since(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        first = int(np.searchsorted(self._t[: self._n], t - 1e-9))
        return self._t[first : self._n].copy(), self._w[first : self._n].copy()


_P = ParamSpec("_P")
_T = TypeVar("_T")


def _locked(method: Callable[Concatenate[LcmRobot, _P], _T]) -> Callable[Concatenate[LcmRobot, _P], _T]:
    """``method`` under the robot's lock: the command cycle's thread and the caller's share the controller."""

    @functools.wraps(method)
    def locked(self: LcmRobot, *args: _P.args, **kwargs: _P.kwargs) -> _T:
        with self._lock:
            return method(self, *args, **kwargs)

    return locked


class LcmRobot(Robot):
    """The iiwa and its wrist sensor over ``bus``, with the controller's model of the arm
    and tool from ``scenario``; :meth:`connect` before anything else, :meth:`disconnect`
    (or leave a ``with`` block) when done."""

    def __init__(self, scenario: ScenarioConfig, config: RobotConfig, bus: Bus):
        if scenario.controller.compensate_joint_damping:
            # Positive velocity feedback on the model's damping: unstable on an arm damped less.
            raise ValueError(
                "controller.compensate_joint_damping = true feeds the model's joint damping forward, which a real "
                "arm's own damping is not known to match; the robot takes false"
            )
        self.scenario = scenario
        self.config = config
        self.bus = bus
        self._plant, arm = build_control_plant(scenario.fastener, tip_yaw=config.tool_yaw_offset)
        self._plant_context = self._plant.CreateDefaultContext()
        self._tip_frame, self._sensor_frame = arm.tip_frame, arm.sensor_frame
        self._q_lower = self._plant.GetPositionLowerLimits()
        self._q_upper = self._plant.GetPositionUpperLimits()
        self._v_limit = np.array(
            [self._plant.get_joint_actuator(JointActuatorIndex(i)).joint().velocity_upper_limits()[0] for i in range(JOINTS)]
        )
        self._effort = np.array([self._plant.get_joint_actuator(JointActuatorIndex(i)).effort_limit() for i in range(JOINTS)])
        inertia = arm.tool.default_spatial_inertia()
        self._tool_weight_W = inertia.get_mass() * self._plant.gravity_field().gravity_vector()
        self._p_SoScm_S = inertia.get_com()
        self._build_controller(scenario, config)

        self.health = {
            "status": StreamHealth(config.status_channel),
            "wrench": StreamHealth(config.wrench_channel),
            "command": StreamHealth(config.command_channel),
        }
        self.stats = CycleStats()
        self._status: Status | None = None
        self._fresh = False
        self._wrench_S: np.ndarray | None = None  # the latest valid reading, raw
        self._wrench_arrived = math.nan
        self._bias_S: np.ndarray | None = None
        self._utime0: int | None = None
        self._history = _History()
        self._ready_wall = math.nan
        self.stopped = ""  # why the robot stopped commanding; "" while it may
        # The command cycle's thread (a real-time bus, from the first start() on), and what it
        # shares with the caller's: the controller, the history and the status behind one lock.
        self._lock = threading.RLock()
        self._cycled = threading.Condition(self._lock)  # notified after every command, and when the cycle ends
        self._cycles: threading.Thread | None = None
        self._switch_interval: float | None = None  # the interpreter's, while the cycle's thread runs
        self._connected = False  # connect() went through: tared, the period checked
        # LCM keeps a handler for as long as the bus lives (DrakeLcm cannot unsubscribe from
        # Python), so a disconnected robot's handlers ignore what arrives.
        self._listening = True
        bus.lcm.Subscribe(config.status_channel, self._on_status)
        bus.lcm.Subscribe(config.wrench_channel, self._on_wrench)

    # Setup.

    @property
    def _latest(self) -> Status:
        """The latest valid status; only a connected robot has one."""
        if self._status is None:
            raise RobotSetupError("the robot is not connected: call connect() first")
        return self._status

    @property
    def _clock_zero(self) -> int:
        """utime of the first status: the robot's clock starts there."""
        if self._utime0 is None:
            raise RobotSetupError("the robot is not connected: call connect() first")
        return self._utime0

    def _build_controller(self, scenario: ScenarioConfig, config: RobotConfig) -> None:
        """The controllers between Drake's iiwa status receiver and command sender, fed and
        drained through a private in-process bus that only checked messages enter."""
        self._gate = DrakeLcm("memq://")
        builder = DiagramBuilder()
        subscriber = builder.AddSystem(
            LcmSubscriberSystem.Make(config.status_channel, lcmt_iiwa_status, self._gate, use_cpp_serializer=True)
        )
        receiver = builder.AddSystem(IiwaStatusReceiver(JOINTS))
        state = builder.AddSystem(Multiplexer([JOINTS, JOINTS]))
        controller = add_controller(
            builder, self._plant, self._tip_frame, scenario, period=config.status_period, arm_state=state.get_output_port(),
            compensate_gravity=False, torque_limit_fraction=config.torque_limit_fraction,
        )
        self._accommodation = controller.accommodation
        sender = builder.AddSystem(IiwaCommandSender(JOINTS, IiwaControlMode.kTorqueOnly))
        publisher = builder.AddSystem(
            LcmPublisherSystem.Make(
                config.command_channel,
                lcmt_iiwa_command,
                self._gate,
                use_cpp_serializer=True,
                publish_triggers={TriggerType.kForced},
            )
        )
        builder.Connect(subscriber.get_output_port(), receiver.get_input_port())
        builder.Connect(receiver.GetOutputPort("position_measured"), state.get_input_port(0))
        builder.Connect(receiver.GetOutputPort("velocity_estimated"), state.get_input_port(1))
        builder.Connect(controller.torque, sender.GetInputPort("torque"))
        builder.Connect(receiver.GetOutputPort("time_measured"), sender.GetInputPort("time"))  # utime echoes the status
        builder.Connect(sender.get_output_port(), publisher.get_input_port())
        self._wrench_input = builder.ExportInput(controller.wrench, "wrench_W")
        self._controller = builder.Build()
        self._controller_sim = Simulator(self._controller)
        self._controller_context = self._controller_sim.get_mutable_context()
        self._controller.get_input_port(self._wrench_input).FixValue(self._controller_context, np.zeros(6))
        self._gate.Subscribe(config.command_channel, self._on_command)

    def connect(self) -> None:
        """Wait for the first status and wrench, then tare (or check the tare) and check the
        driver's period against ``robot.status_period`` and ``robot.realtime_rate``. Commands nothing."""
        config = self.config
        if self._connected:
            raise RobotSetupError("the robot is connected already: connect() once, then the primitives")
        deadline = self.bus.now() + config.connect_timeout
        while (self._status is None or self._wrench_S is None) and self.bus.now() < deadline:
            self.bus.wait(min(config.status_period, max(deadline - self.bus.now(), 0.0)))
        for stream, kind, have in (
            ("status", "lcmt_iiwa_status", self._status),
            ("wrench", "lcmt_force_torque", self._wrench_S),
        ):
            if have is None:
                health = self.health[stream]
                heard = f"; {health.dropped} message(s) dropped, the last: {health.last_problem}" if health.dropped else ""
                raise RobotSetupError(
                    f"no valid {kind} on {health.channel} within {config.connect_timeout:g} s at "
                    f"{self.bus.url}{heard}: is the "
                    f"{'driver' if stream == 'status' else 'F/T sensor'} running and publishing on that channel?"
                )
        self._utime0 = self._latest.utime
        self._check_limits(self._latest)
        self._check_period(self._tare())
        self._sync_clock()
        self._connected = True

    def _check_period(self, measured: float) -> None:
        """The statuses of the tare (``measured`` a s of the robot's time) came once a
        ``status_period``: a ``realtime_rate`` that does not match the driver's would stretch every watchdog."""
        config = self.config
        expected = 1.0 / config.status_period
        if math.isfinite(measured) and not 0.5 < measured / expected < 2.0:
            raise RobotSetupError(
                f"statuses arrive {measured:.0f} times a second of the robot's time, not {expected:.0f}: "
                f"robot.status_period = {config.status_period:g} s and robot.realtime_rate = {config.realtime_rate:g} do "
                "not match the driver (a robot runs at realtime_rate 1, a forcealign station at the rate it was given)"
            )

    def disconnect(self) -> None:
        """Stop commanding and stop listening: no command goes out after this (the driver then
        holds or stops the arm, as after any silence), and what arrives is ignored."""
        self._stop("disconnected")
        if self._cycles is not None:
            self._cycles.join()  # its next cycle sees the stop; nothing is sent after this returns
        if self._switch_interval is not None:
            sys.setswitchinterval(self._switch_interval)
            self._switch_interval = None
        self._listening = False

    def halt(self, why: str) -> None:
        """Stop commanding from any thread (the next cycle sends nothing); the caller's next primitive says ``why``."""
        with self._lock:
            self._stop(why)
            self._cycled.notify_all()

    def __enter__(self) -> LcmRobot:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.disconnect()

    def _sync_clock(self) -> None:
        """Bring the controllers' clock to the latest status: time passes on the robot
        while nothing is commanded (connecting, taring), and the first command must not
        replay it."""
        self._controller_context.SetTime((self._latest.utime - self._clock_zero) * 1e-6)
        self._controller_sim.Initialize()

    def _tare(self) -> float:
        """Tare the sensor at rest; returns the statuses a s of the robot's time that came meanwhile (NaN if too few)."""
        config = self.config
        readings: list[np.ndarray] = []
        arrivals: list[float] = []  # bus s of the tare's statuses, for the driver's period
        at_rest = True
        misses = 0
        while len(readings) < config.tare_samples:
            status = self._next_status()
            if status is None:
                misses += 1
                if misses > config.watchdog_periods:
                    raise RobotSetupError(f"the status stream on {config.status_channel} stopped during the tare")
                continue
            misses = 0
            at_rest = at_rest and float(np.abs(status.v).max()) < 0.01
            readings.append(self._raw_wrench().copy())
            arrivals.append(status.arrived)
        # The first may have waited in the queue since the robot was made: the rest came one a period.
        span = arrivals[-1] - arrivals[1] if len(arrivals) > 2 else 0.0
        rate = (len(arrivals) - 2) / span if span > 0.0 else math.nan
        if not at_rest:
            raise RobotSetupError("the arm moved during the F/T tare (a joint faster than 0.01 rad/s): hold it still and retry")
        spread = np.std(readings, axis=0)
        force_tol, torque_tol = config.tare_tolerance
        if spread[:3].max() > force_tol or spread[3:].max() > torque_tol:
            raise RobotSetupError(
                f"the F/T sensor on {config.wrench_channel} is not steady at rest (std {spread[:3].max():.3g} N, "
                f"{spread[3:].max():.3g} N m; at most {force_tol:g} N, {torque_tol:g} N m): is something touching the tool?"
            )
        mean = np.mean(readings, axis=0)
        if config.tare == "software":
            self._bias_S = mean - self._tool_load_S(self._sensor_pose(self._latest.q).rotation().matrix())
            return rate
        force, torque = float(np.linalg.norm(mean[:3])), float(np.linalg.norm(mean[3:]))
        if force > force_tol or torque > torque_tol:
            raise RobotSetupError(
                f"the F/T sensor on {config.wrench_channel} is not tared: at rest in free space it reads "
                f"|F| = {force:.3g} N, |M| = {torque:.3g} N m (at most {force_tol:g} N, {torque_tol:g} N m); bias it with "
                "the tool mounted and nothing in contact, or use --set robot.tare=software"
            )
        self._bias_S = np.zeros(6)
        return rate

    # Messages in.

    def _on_status(self, data: bytes) -> None:
        if not self._listening:
            return
        health = self.health["status"]
        try:
            message = decode(lcmt_iiwa_status, data)
            if message.num_joints != JOINTS:
                raise BadMessage(f"num_joints = {message.num_joints}, expected {JOINTS}")
            q = _vector(message, "joint_position_measured", JOINTS)
            v = _vector(message, "joint_velocity_estimated", JOINTS)
            torque_external = _vector(message, "joint_torque_external", JOINTS)
            for name in ("joint_position_commanded", "joint_torque_measured", "joint_torque_commanded"):
                _vector(message, name, JOINTS)
            slack = math.radians(5.0)
            if np.any(q < self._q_lower - slack) or np.any(q > self._q_upper + slack):
                raise BadMessage(f"joint_position_measured {np.round(q, 3).tolist()} rad is beyond the joints' range")
            if np.any(np.abs(v) > IMPLAUSIBLE_SPEED * self._v_limit):
                raise BadMessage(f"joint_velocity_estimated {np.round(v, 3).tolist()} rad/s is beyond any the arm can reach")
            if self._status is not None and message.utime <= self._status.utime:
                raise BadMessage(f"utime {message.utime} does not advance past {self._status.utime}")
            if self._status is not None and message.utime - self._status.utime > MAX_UTIME_JUMP:
                raise BadMessage(f"utime jumps {(message.utime - self._status.utime) * 1e-6:.3g} s ahead of the last status")
        except BadMessage as problem:
            health.reject(problem)
            return
        now = self.bus.now()
        self._status = Status(message.utime, q, v, torque_external, bytes(data), now)
        self._fresh = True
        health.accept(now)

    def _on_wrench(self, data: bytes) -> None:
        if not self._listening:
            return
        health = self.health["wrench"]
        try:
            message = decode(lcmt_force_torque, data)
            wrench = np.array([message.fx, message.fy, message.fz, message.tx, message.ty, message.tz], dtype=float)
            if not np.all(np.isfinite(wrench)):
                raise BadMessage(f"the wrench {wrench.tolist()} is not finite")
            force_max, torque_max = IMPLAUSIBLE_WRENCH
            if np.abs(wrench[:3]).max() > force_max or np.abs(wrench[3:]).max() > torque_max:
                raise BadMessage(f"the wrench {np.round(wrench, 2).tolist()} is beyond any wrist sensor's range")
        except BadMessage as problem:
            health.reject(problem)
            return
        now = self.bus.now()
        self._wrench_S, self._wrench_arrived = wrench, now
        health.accept(now)

    def _on_command(self, data: bytes) -> None:
        """A command from the controller diagram, checked before it goes to the robot."""
        health = self.health["command"]
        try:
            message = decode(lcmt_iiwa_command, data)
            if message.num_joints != 0 or message.num_torques != JOINTS:
                raise BadMessage(f"a torque-only command has 0 positions and {JOINTS} torques, not {message.num_joints}, {message.num_torques}")
            torque = _vector(message, "joint_torque", JOINTS)
            if np.any(np.abs(torque) > self._effort + 1e-9):
                raise BadMessage(f"joint_torque {np.round(torque, 2).tolist()} N m is beyond the effort limits")
        except BadMessage as problem:
            health.reject(problem)
            self._stop(f"the controller produced a command that fails its check ({problem})")
        if self.stopped:
            return
        self.bus.lcm.Publish(self.config.command_channel, data)
        health.accept(self.bus.now())
        now = time.perf_counter()
        # From the moment the status was in hand (a real bus's wait returns as it arrives).
        self.stats.latencies.append(now - self._ready_wall)
        if not math.isnan(self.stats.last_sent):
            self.stats.gaps.append(now - self.stats.last_sent - self.stats.waited)
        self.stats.last_sent, self.stats.waited = now, 0.0

    def _next_status(self) -> Status | None:
        """The next valid status, waiting at most ``watchdog_periods`` periods; None if none came."""
        config = self.config
        patience = (config.watchdog_periods + 0.5) * config.status_period
        self.bus.wait(0.0)  # what queued up while the loop computed comes first
        since = self._status.arrived if self._status is not None else self.bus.now()
        while not self._fresh:
            if self.bus.now() - since > patience:
                return None
            started = time.perf_counter()
            self.bus.wait(config.status_period)
            self.stats.waited += time.perf_counter() - started
        self._fresh = False
        self._ready_wall = time.perf_counter()
        return self._latest

    # Safety.

    def _stop(self, why: str) -> None:
        if not self.stopped:
            self.stopped = why

    def _check_running(self) -> None:
        """A stopped robot does nothing more: RobotFault with the reason it stopped."""
        if self.stopped:
            raise RobotFault(f"robot stopped: {self.stopped}")

    def _fault(self, why: str) -> RobotFault:
        self._stop(why)
        return RobotFault(f"robot stopped: {why}; no further command was sent")

    def _check_limits(self, status: Status) -> None:
        config = self.config
        margin = config.joint_limit_margin
        near = (status.q < self._q_lower + margin) | (status.q > self._q_upper - margin)
        if near.any():
            j = int(np.flatnonzero(near)[0])
            raise self._fault(
                f"joint {j + 1} at {math.degrees(status.q[j]):.1f} deg is within {math.degrees(margin):.1f} deg of its "
                f"limits [{math.degrees(self._q_lower[j]):.0f}, {math.degrees(self._q_upper[j]):.0f}] deg"
            )
        fast = np.abs(status.v) > config.velocity_limit_fraction * self._v_limit
        if fast.any():
            j = int(np.flatnonzero(fast)[0])
            raise self._fault(
                f"joint {j + 1} moves at {math.degrees(status.v[j]):.0f} deg/s, above "
                f"{config.velocity_limit_fraction:g} of its {math.degrees(self._v_limit[j]):.0f} deg/s limit"
            )
        heavy = np.abs(status.torque_external) > np.array(config.max_external_torque)
        if heavy.any():
            j = int(np.flatnonzero(heavy)[0])
            raise self._fault(
                f"joint {j + 1} external torque {status.torque_external[j]:.1f} N m exceeds {config.max_external_torque[j]:g} N m"
            )

    def _check_move(self, reference: Reference) -> None:
        """Before a move: the arm is within its limits now, and every pose the reference
        rests or turns at lies in the workspace. (During the move, every status is checked.)"""
        self._check_limits(self._latest)
        box = self.config.workspace
        for X_WT in reference.waypoints()[1:]:  # the first is where the reference starts: the command now
            p = X_WT.translation()
            if not box.contains(p):
                raise RobotSetupError(
                    f"target tip position ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m is outside the workspace "
                    f"x {box.x_range}, y {box.y_range}, z {box.z_range} m (robot.workspace)"
                )

    # The cycle: one status in, one command out.

    def _cycle(self) -> None:
        self._check_running()
        config = self.config
        status = self._next_status()  # waits without the lock: the caller may read and hand over meanwhile
        if status is None:
            raise self._fault(
                f"no valid lcmt_iiwa_status on {config.status_channel} for {config.watchdog_periods} periods of "
                f"{config.status_period * 1e3:g} ms"
            )
        with self._lock:
            self._answer(status)
            self._cycled.notify_all()

    def _answer(self, status: Status) -> None:
        """The command for ``status``: the checks, then one step of the controllers."""
        config = self.config
        if self.bus.now() - self._wrench_arrived > config.wrench_timeout:
            raise self._fault(f"no valid lcmt_force_torque on {config.wrench_channel} for {config.wrench_timeout * 1e3:g} ms")
        self._check_limits(status)
        t = (status.utime - self._clock_zero) * 1e-6
        late = t - self.time
        if late > (config.watchdog_periods + 0.5) * config.status_period:
            # The driver went unanswered that long (the loop computed between cycles): catching
            # the reference up in one step would jerk the arm.
            raise self._fault(
                f"the loop fell behind: {late * 1e3:.0f} ms since the last command, more than {config.watchdog_periods} "
                f"periods of {config.status_period * 1e3:g} ms"
            )
        wrench_W = self._tared_wrench_W(status.q)
        force = float(np.linalg.norm(wrench_W[:3]))
        if force > config.max_force:
            raise self._fault(f"the wrench reads {force:.1f} N, above robot.max_force = {config.max_force:g} N")
        self._gate.Publish(config.status_channel, status.data)
        self._gate.HandleSubscriptions(0)
        self._controller.get_input_port(self._wrench_input).FixValue(self._controller_context, wrench_W)
        self._controller_sim.AdvanceTo(t)
        self._history.append(t, wrench_W)
        self._controller.ForcedPublish(self._controller_context)
        self._gate.HandleSubscriptions(0)  # the command, through _on_command
        self._check_running()

    def _run_cycles(self) -> None:
        """The command cycle's thread: one command per status until the robot stops."""
        try:
            while True:
                self._cycle()
        except RobotFault:
            pass  # self.stopped says why
        except Exception as exc:  # anything else ends the cycle too, and says what it was
            self._stop(f"the command cycle failed ({type(exc).__name__}: {exc})")
        finally:
            with self._lock:
                self._cycled.notify_all()

    def _start_cycles(self) -> None:
        """On a real-time bus, the command cycle's thread, once: from now on time passes on its own."""
        if not self.bus.realtime or self._cycles is not None:
            return
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch_interval, SWITCH_INTERVAL))
        self._cycles = threading.Thread(target=self._run_cycles, name="forcealign command cycle", daemon=True)
        self._cycles.start()

    def _await_cycles(self, t: float, poll_period: float | None) -> bool:
        """advance_to on a real-time bus: wait while the cycle's thread runs to ``t``."""
        config = self.config
        # The cycle's own watchdog ends it within its patience; this bounds a wait on a thread
        # that stopped notifying without stopping the robot (wall s).
        patience = max(1.0, 4.0 * (config.watchdog_periods + 1) * config.status_period / config.realtime_rate)
        with self._cycled:
            while True:
                self._check_running()
                if self.time >= t - 1e-9:
                    return True
                if poll_period is not None and self.aborted():
                    return False
                if not self._cycled.wait(timeout=patience):
                    raise self._fault(f"the command cycle sent nothing for {patience:g} s")

    def _tool_load_S(self, R_WS: np.ndarray) -> np.ndarray:
        """The wrench the tool's own weight puts on the sensor with the wrist at R_WS, in S."""
        return weight_wrench(R_WS.T @ self._tool_weight_W, self._p_SoScm_S)

    def _tared_wrench_W(self, q: np.ndarray) -> np.ndarray:
        """F_So_W: the latest reading less its bias and the tool's weight, rotated into W."""
        R_WS = self._sensor_pose(q).rotation().matrix()
        if self._bias_S is None:
            raise RobotSetupError("the F/T sensor is not tared yet: call connect() first")
        contact_S = self._raw_wrench() - self._bias_S
        if self.config.tare == "software":
            contact_S = contact_S - self._tool_load_S(R_WS)
        return rotate_wrench(R_WS, contact_S)

    @_locked
    def tare(self, since: float, until: float) -> None:
        """Zero the sensor again, in software, on the readings from ``since`` to ``until`` (in
        free space): their mean, turned into S, joins the bias taken at :meth:`connect`. The
        readings already in the history keep what they were; the next cycle's is the first tared anew."""
        wrenches = self.readings_between(since, until)
        if self._bias_S is None:
            raise RobotSetupError("the F/T sensor is not tared yet: call connect() first")
        if not len(wrenches):
            raise RobotFault(f"no wrench readings from {since:.3f} s to {until:.3f} s to tare the F/T sensor on")
        R_WS = self._sensor_pose(self._latest.q).rotation().matrix()
        self._bias_S = self._bias_S + rotate_wrench(R_WS.T, wrenches.mean(axis=0))

    def _raw_wrench(self) -> np.ndarray:
        """The latest valid reading, in S, as the sensor sent it."""
        if self._wrench_S is None:
            raise RobotSetupError("no wrench has arrived yet: call connect() first")
        return self._wrench_S

    def _sensor_pose(self, q: np.ndarray) -> RigidTransform:
        self._plant.SetPositions(self._plant_context, q)
        return self._sensor_frame.CalcPoseInWorld(self._plant_context)

    # The Robot primitives (forcealign.control.robot.Robot).

    @property
    @_locked
    def time(self) -> float:
        return self._controller_context.get_time()

    @property
    def sample_period(self) -> float:
        return self.config.status_period

    @_locked
    def start(self, trajectory: PoseTrajectory, force_limit: float = math.inf, obstacle_top: float = -math.inf) -> PoseTrajectory:
        """Move in free space from where the tip is to the trajectory's first pose, up and
        over at ``approach_clearance`` above ``obstacle_top`` (the head), then follow it."""
        config = self.config
        if not self._connected:
            raise RobotSetupError("the robot is not connected: connect() first, and a connect() that failed is not one")
        if self._cycles is None:
            # Lockstep, between trials the station holds the arm: the reference begins now. (On a
            # real-time bus the cycle's thread keeps the clock once it runs.)
            self.bus.wait(0.0)
            self._sync_clock()
        else:
            self._check_running()
        X_now = self.tip_pose()
        X_first = trajectory.pose(trajectory.start_time)
        safe_z = max(X_now.translation()[2], X_first.translation()[2], obstacle_top + config.approach_clearance)
        X_up = RigidTransform(X_now.rotation(), [*X_now.translation()[:2], safe_z])
        X_over = RigidTransform(X_first.rotation(), [*X_first.translation()[:2], safe_z])
        moved = PoseTrajectory(X_now, start_time=self.time)
        for X_from, X_to in ((X_now, X_up), (X_up, X_over), (X_over, X_first)):
            duration = move_time(X_from, X_to, config)
            if duration > 0.0:
                moved.then_move_to(X_to, duration)
        moved.then_follow(trajectory)
        self._check_move(moved)
        self._history.clear()
        self._accommodation.reset(self._accommodation_context, moved, force_limit)
        self._start_cycles()
        return moved

    @_locked
    def follow(self, reference: Reference) -> None:
        self._check_move(reference)
        self._accommodation.set_trajectory(self._accommodation_context, reference)

    @_locked
    def commanded_pose(self) -> RigidTransform:
        return self._accommodation.commanded_pose(self._accommodation_context)

    @_locked
    def aborted(self) -> bool:
        return self._accommodation.aborted(self._accommodation_context)

    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        if self._cycles is not None:
            return self._await_cycles(t, poll_period)
        while self.time < t - 1e-9:
            self._cycle()
            if poll_period is not None and self.aborted():
                return False
        return True

    @_locked
    def wrench(self) -> np.ndarray:
        return self._history.last() if len(self._history) else self._tared_wrench_W(self._latest.q)

    @_locked
    def tip_pose(self) -> RigidTransform:
        self._plant.SetPositions(self._plant_context, self._latest.q)
        return self._tip_frame.CalcPoseInWorld(self._plant_context)

    @_locked
    def joint_positions(self) -> np.ndarray:
        return self._latest.q.copy()

    @_locked
    def wrench_history(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        return self._history.since(since)

    @property
    def _accommodation_context(self):
        return self._accommodation.GetMyMutableContextFromRoot(self._controller_context)

    # Status, for a dry run.

    @_locked
    def describe(self) -> dict:
        """The robot's and sensor's state now: rates, joint angles, tip pose, the tare and the tared wrench."""
        X_WT = self.tip_pose()
        rotation_vector = np.degrees(rotation_error(X_WT.rotation(), RigidTransform().rotation()))
        q = self._latest.q
        room = np.minimum(q - self._q_lower, self._q_upper - q)
        return {
            "status_rate_hz": self.health["status"].rate(),
            "wrench_rate_hz": self.health["wrench"].rate(),
            "dropped": {name: (h.dropped, h.last_problem) for name, h in self.health.items() if h.dropped},
            "q_deg": np.degrees(q).round(2).tolist(),
            "joint_limit_room_deg": float(np.degrees(room.min())),
            "tip_position_m": X_WT.translation().round(5).tolist(),
            "tip_rotation_vector_deg": rotation_vector.round(2).tolist(),
            "tare": self.config.tare,
            "bias_S": None if self._bias_S is None else self._bias_S.round(4).tolist(),
            "wrench_W": self._tared_wrench_W(q).round(4).tolist(),
            "commands_sent": self.health["command"].valid,
        }

