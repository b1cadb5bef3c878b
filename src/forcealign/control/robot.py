"""The arm a probe or a fastening trial runs on: the primitives, and nothing else.

:class:`Robot` is what the probe's motions (:class:`forcealign.control.probe.Probe`),
the fastening loop and its strategies may ask of an arm: read the wrist wrench
(F_So_W), the joint angles and the tip pose X_WT; hand the accommodation controller a
reference to follow (which the Cartesian impedance controller then tracks); let time
pass. The simulation fills it in either engine
(:class:`forcealign.sim.episode.SimulatedRobot`: Drake's ``ProbeSimulator``, MuJoCo's
``MujocoSimulator``), and so does a KUKA iiwa with a wrist F/T sensor over Drake's LCM
messages (:class:`forcealign.robot.lcm.LcmRobot`). All run the same controller
(:func:`forcealign.control.controller.add_controller`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from contextlib import AbstractContextManager, nullcontext

import numpy as np
from pydrake.math import RigidTransform

from forcealign.control.trajectory import PoseTrajectory, Reference


class Robot(ABC):
    """An arm under accommodation + impedance control, seen from the controller's side."""

    @property
    @abstractmethod
    def time(self) -> float:
        """s on the robot's own clock."""

    @property
    @abstractmethod
    def sample_period(self) -> float:
        """s between two wrench samples of :meth:`wrench_history` (and two control steps)."""

    @abstractmethod
    def start(self, trajectory: PoseTrajectory, force_limit: float = math.inf, obstacle_top: float = -math.inf) -> PoseTrajectory:
        """Begin a trial on ``trajectory``, whose first pose is at rest: get there, then
        follow it. A robot that has to move there stays clear above ``obstacle_top`` (m in
        W: the top of what stands in the cell, the head as the controller believes it)
        until it is overhead. Returns the trajectory as followed, on the robot's clock.
        Clears the wrench history and the force-limit abort."""

    @abstractmethod
    def follow(self, reference: Reference) -> None:
        """Follow a new reference from the current command on (its displacements, not its
        absolute poses, move the command), and clear a force-limit abort."""

    @abstractmethod
    def commanded_pose(self) -> RigidTransform:
        """X_WC: the accommodation controller's command now."""

    @abstractmethod
    def aborted(self) -> bool:
        """The force limit has latched an abort since the last reference."""

    @abstractmethod
    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        """Run until ``t``; with ``poll_period``, stop early (returning False) once the
        force limit has latched an abort."""

    @abstractmethod
    def wrench(self) -> np.ndarray:
        """F_So_W now: what the wrist sensor reads, tared, in W."""

    @abstractmethod
    def tare(self, since: float, until: float) -> None:
        """Zero the wrist sensor on the mean of its readings from ``since`` to ``until``, taken
        in free space (at rest, or moving slowly enough that the tool's inertia does not
        count): what it read there is its bias now, and later readings are less it. The
        bias is the sensor's, in its own frame, so it stays zeroed as the wrist turns."""

    @abstractmethod
    def tip_pose(self) -> RigidTransform:
        """X_WT now, from the joint angles."""

    @abstractmethod
    def joint_positions(self) -> np.ndarray:
        """q now (rad), 7 joints."""

    @abstractmethod
    def wrench_history(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        """Sample times (s) and F_So_W rows (N x 6) from ``since`` on, within this trial."""

    def readings_between(self, since: float, until: float) -> np.ndarray:
        """The F_So_W rows of :meth:`wrench_history` from ``since`` to ``until`` (both included)."""
        times, wrenches = self.wrench_history(since)
        return wrenches[times <= until + 1e-9]

    def recording(self) -> AbstractContextManager[None]:
        """Record what runs inside (a Meshcat animation), where the robot can; by default nothing."""
        return nullcontext()
