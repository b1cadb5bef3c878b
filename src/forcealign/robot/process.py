"""The robot's command cycle in a process of its own, so that nothing the caller computes can delay a command.

:class:`LcmRobot` on a real bus runs its cycle in a thread, but a thread shares the
interpreter's lock with the strategy: a prediction or a scan's planning in Python then
takes turns with the cycle, and the driver waits (measured: with a pure-Python loop in
the caller, the status-to-command latency rose from about 1.5 ms to 4.7 ms, and one status
in six went unanswered). :class:`RobotProcess` runs the :class:`LcmRobot` in a child
process and forwards each primitive to it over a pipe; between calls the child's cycle
keeps answering every status from the last reference it was handed. If the caller's
process dies, the child sees its pipe close and stops commanding; if the child dies, the
next primitive says so in one line.
"""

from __future__ import annotations

import math
import multiprocessing
from multiprocessing.connection import Connection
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
    {"connect", "disconnect", "describe", "start", "follow", "commanded_pose", "aborted", "advance_to", "wrench", "tare",
     "tip_pose", "joint_positions", "wrench_history"}
)
READS = frozenset({"time", "sample_period", "health", "stats", "stopped"})


def _serve(scenario: ScenarioConfig, config: RobotConfig, connection: Connection) -> None:
    """The child: one LcmRobot on the real bus, one request at a time from the pipe."""
    try:
        robot = LcmRobot(scenario, config, LcmBus(config.url, config.realtime_rate))
    except Exception as exc:  # a setup error goes back to the caller as it is
        connection.send((False, exc))
        return
    connection.send((True, None))
    try:
        while True:
            try:
                name, args = connection.recv()
            except EOFError:  # the caller is gone: stop commanding
                return
            try:
                if name in CALLS:
                    value = getattr(robot, name)(*args)
                elif name in READS:
                    value = getattr(robot, name)
                else:
                    raise ValueError(f"the robot's process has no {name!r}")
            except Exception as exc:
                connection.send((False, exc))
            else:
                connection.send((True, value))
            if name == "disconnect":
                return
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
        self._call("__ready__", reply_only=True)

    def _call(self, name: str, *args: Any, reply_only: bool = False) -> Any:
        if self._final is not None:
            if name in self._final:
                return self._final[name]
            raise RobotFault(f"robot stopped: {self._final['stopped'] or 'disconnected'}")
        try:
            if not reply_only:
                self._connection.send((name, args))
            ok, value = self._connection.recv()
        except (EOFError, BrokenPipeError, ConnectionResetError):
            self._process.join(5.0)
            self._final = {"stopped": f"the robot's process ended (exit status {self._process.exitcode})"}
            raise RobotFault(f"robot stopped: {self._final['stopped']}; no further command was sent") from None
        if not ok:
            raise value
        return value

    # Setup.

    def connect(self) -> None:
        self._call("connect")

    def disconnect(self) -> None:
        """Stop commanding; what the robot measured stays readable (:attr:`health`, :attr:`stats`)."""
        if self._final is not None:
            return
        final: dict[str, Any] = {"stopped": "disconnected"}
        try:
            final.update({name: self._call(name) for name in ("health", "stats", "time")})
            self._call("disconnect")
        except (RobotFault, OSError):
            pass  # the child is gone, or its pipe broke: it commands nothing either way
        finally:
            self._final = final
            self._connection.close()
            self._process.join(10.0)
            if self._process.is_alive():  # it never got the request: stop it from here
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
        return self._call("advance_to", t, poll_period)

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
