"""The robot's command cycle in a process of its own, so that nothing the caller computes can delay a command.

:class:`LcmRobot` on a real bus runs its cycle in a thread, but a thread shares the
interpreter's lock with the strategy: a prediction or a scan's planning in Python then
takes turns with the cycle, and the driver waits (measured: with a pure-Python loop in
the caller, the status-to-command latency rose from about 1 ms to 4.7 ms, and one status
in six went unanswered). :class:`RobotProcess` runs the :class:`LcmRobot` in a child
process and forwards each primitive to it over a pipe; between calls the child's cycle
keeps answering every status from the last reference it was handed. If the caller's
process dies, the child stops commanding at once (a thread of its own watches for it),
whatever it was doing; if the child dies, the next primitive says so in one line. Ctrl-C
reaches both processes (one process group): the child stops commanding at once, and the
caller's next primitive, or its disconnect, hears why.
"""

from __future__ import annotations

import math
import multiprocessing
import pickle
import signal
import threading
from multiprocessing.connection import Connection, wait
from typing import Any

import numpy as np
from pydrake.math import RigidTransform

from forcealign.control.robot import Robot
from forcealign.control.trajectory import PoseTrajectory, Reference
from forcealign.robot.config import RobotConfig
from forcealign.robot.lcm import CycleStats, LcmBus, LcmRobot, RobotFault, StreamHealth
from forcealign.scenario import ScenarioConfig

# What the caller may ask of the child's robot: its primitives, its setup, and what it measured.
CALLS = frozenset(
    {"connect", "describe", "start", "follow", "commanded_pose", "aborted", "advance_to", "wrench", "tare", "tip_pose",
     "joint_positions", "wrench_history"}
)
READS = frozenset({"time", "health", "stats", "stopped"})
# s a reply may take, beyond an advance_to's own span: a child that takes longer is stuck.
REPLY_PATIENCE = 30.0
# s to wait for the child to start: a fresh interpreter importing Drake and building the controller.
START_PATIENCE = 120.0


def _final(robot: LcmRobot) -> dict[str, Any]:
    """What the robot measured, once it stopped: readable after the child is gone."""
    return {"health": robot.health, "stats": robot.stats, "time": robot.time, "stopped": robot.stopped}


def _reply(connection: Connection, ok: bool, value: Any) -> None:
    try:
        connection.send((ok, value))
    except (pickle.PicklingError, TypeError, AttributeError, ValueError) as exc:  # what does not pickle goes back as its message
        connection.send((False, RobotFault(f"the robot's process could not send its answer back ({exc})")))
    except (BrokenPipeError, ConnectionResetError):
        pass  # the caller is gone; the watch on it halts the robot


def _serve(scenario: ScenarioConfig, config: RobotConfig, connection: Connection) -> None:
    """The child: one LcmRobot on the real bus, one request at a time from the pipe."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # until there is a robot to halt
    try:
        robot = LcmRobot(scenario, config, LcmBus(config.url, config.realtime_rate))
    except Exception as exc:  # a setup error goes back to the caller as it is
        _reply(connection, False, exc)
        return
    # Ctrl-C: stop commanding now, and let the caller (interrupted too) ask what happened.
    signal.signal(signal.SIGINT, lambda *_: robot.halt("interrupted (SIGINT)"))
    parent = multiprocessing.parent_process()
    if parent is not None:  # the caller dies: stop commanding now, even in the middle of an advance_to
        sentinel = parent.sentinel

        def orphaned() -> None:
            wait([sentinel])
            robot.halt("the controller's process ended")

        threading.Thread(target=orphaned, name="forcealign caller watch", daemon=True).start()
    _reply(connection, True, None)
    try:
        while True:
            try:
                name, args = connection.recv()
            except EOFError:  # the caller is gone: stop commanding
                return
            if name == "disconnect":
                robot.disconnect()
                _reply(connection, True, _final(robot))
                return
            try:
                if name in CALLS:
                    value = getattr(robot, name)(*args)
                elif name in READS:
                    value = getattr(robot, name)
                else:
                    raise ValueError(f"the robot's process has no {name!r}")
            except Exception as exc:
                _reply(connection, False, exc)
            else:
                _reply(connection, True, value)
    finally:
        robot.disconnect()


class RobotProcess(Robot):
    """:class:`LcmRobot` at ``config.url``, its command cycle in a child process; use it as
    LcmRobot is used (:meth:`connect`, the primitives, :meth:`disconnect` or a ``with`` block)."""

    def __init__(self, scenario: ScenarioConfig, config: RobotConfig):
        self.scenario = scenario
        self.config = config
        context = multiprocessing.get_context("spawn")  # a fresh interpreter: no lock or LCM socket inherited
        self._connection, child = context.Pipe()
        self._process = context.Process(target=_serve, args=(scenario, config, child), name="forcealign robot", daemon=True)
        self._process.start()
        child.close()
        self._final: dict[str, Any] | None = None  # what the child measured, kept when it ends
        self._pending = False  # a request went out and its reply was never read: the pipe is out of step
        self._call("__ready__", reply_only=True, patience=START_PATIENCE)

    def _gone(self, why: str) -> RobotFault:
        """The child cannot answer any more: stop it, and keep why."""
        if self._process.is_alive():
            self._process.terminate()
        self._process.join(5.0)
        self._final = {"stopped": why}
        return RobotFault(f"robot stopped: {why}; no further command was sent")

    def _call(self, name: str, *args: Any, reply_only: bool = False, patience: float = REPLY_PATIENCE) -> Any:
        if self._final is not None:
            if name in self._final:
                return self._final[name]
            raise RobotFault(f"robot stopped: {self._final['stopped']}")
        if self._pending:  # an earlier call was interrupted before its answer: read that first, or give up
            if not self._connection.poll(REPLY_PATIENCE):
                raise self._gone("an earlier request to the robot's process was interrupted, and its answer never came")
            self._connection.recv()
            self._pending = False
        self._pending = True
        try:
            if not reply_only:
                self._connection.send((name, args))
            if not self._connection.poll(patience):
                raise self._gone(f"the robot's process did not answer {name!r} within {patience:g} s")
            ok, value = self._connection.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            self._process.join(5.0)
            raise self._gone(f"the robot's process ended (exit status {self._process.exitcode})") from None
        self._pending = False
        if not ok:
            raise value
        return value

    # Setup.

    def connect(self) -> None:
        self._call("connect")

    def disconnect(self) -> None:
        """Stop commanding; what the robot measured, and why it stopped, stay readable
        (:attr:`health`, :attr:`stats`, :attr:`stopped`)."""
        if self._final is not None:
            return
        try:
            final = self._call("disconnect")
        except (RobotFault, OSError):
            return  # the child is gone, or its pipe broke: it commands nothing either way (_gone kept why)
        self._final = final
        self._connection.close()
        self._process.join(10.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(5.0)

    def __enter__(self) -> RobotProcess:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.disconnect()

    def describe(self) -> dict:
        return self._call("describe")

    @property
    def health(self) -> dict[str, StreamHealth]:
        return self._call("health")

    @property
    def stats(self) -> CycleStats:
        return self._call("stats")

    @property
    def stopped(self) -> str:
        return self._call("stopped")

    # The Robot primitives, each answered by the child's robot.

    @property
    def time(self) -> float:
        return self._call("time")

    @property
    def sample_period(self) -> float:
        return self.config.status_period

    def start(self, trajectory: PoseTrajectory, force_limit: float = math.inf, obstacle_top: float = -math.inf) -> PoseTrajectory:
        return self._call("start", trajectory, force_limit, obstacle_top)

    def follow(self, reference: Reference) -> None:
        self._call("follow", reference)

    def commanded_pose(self) -> RigidTransform:
        return self._call("commanded_pose")

    def aborted(self) -> bool:
        return self._call("aborted")

    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        span = max(t - self.time, 0.0) / self.config.realtime_rate  # wall s the child takes to get there
        return self._call("advance_to", t, poll_period, patience=span + REPLY_PATIENCE)

    def wrench(self) -> np.ndarray:
        return self._call("wrench")

    def tare(self, since: float, until: float) -> None:
        self._call("tare", since, until)

    def tip_pose(self) -> RigidTransform:
        return self._call("tip_pose")

    def joint_positions(self) -> np.ndarray:
        return self._call("joint_positions")

    def wrench_history(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        return self._call("wrench_history", since)
