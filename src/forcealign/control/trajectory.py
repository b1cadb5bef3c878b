"""Reference pose trajectories for the tool tip: straight segments with a smooth timing law.

A minimum-jerk timing law starts and ends each segment at rest, so the
accommodation controller never sees a step in the reference (the paper's solver
crashes came from abrupt trajectory changes). Each segment turns about one fixed
axis, so the reference's displacement between two times is exact and cheap
(:meth:`PoseTrajectory.displacement`), which the accommodation law needs every step.
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.scenario import PlanarPose


def minimum_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def minimum_jerk_rate(s: float) -> float:
    """d minimum_jerk / ds; zero outside [0, 1]."""
    if not 0.0 < s < 1.0:
        return 0.0
    return 30.0 * s * s * (1.0 - s) * (1.0 - s)


@dataclass(frozen=True)
class Segment:
    start_time: float
    duration: float
    X_start: RigidTransform
    translation: np.ndarray  # p_end - p_start, in W
    angle: float  # rotation from start to end about ...
    axis_W: np.ndarray  # ... this unit axis, in W

    def progress(self, t: float) -> float:
        return minimum_jerk((t - self.start_time) / self.duration)

    @cached_property
    def steps(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """The translation and the unit axis as floats, for displacements in plain arithmetic
        (the control loop asks for one every period)."""
        tx, ty, tz = (float(c) for c in self.translation)
        ax, ay, az = (float(c) for c in self.axis_W)
        return (tx, ty, tz), (ax, ay, az)

    def rate(self, t: float) -> float:
        """d progress / dt in 1/s."""
        return minimum_jerk_rate((t - self.start_time) / self.duration) / self.duration

    def pose(self, s: float) -> RigidTransform:
        p = self.X_start.translation() + s * self.translation
        if self.angle == 0.0:
            return RigidTransform(self.X_start.rotation(), p)
        R = RotationMatrix(AngleAxis(s * self.angle, self.axis_W)).multiply(self.X_start.rotation())
        return RigidTransform(R, p)


class PoseTrajectory:
    """Piecewise pose reference X_WT(t); holds its last pose after the end."""

    accommodated = True  # the accommodation controller scales its steps by Eq. 1
    lateral_stiffness_scale = 1.0  # the configured impedance

    def __init__(self, X_start: RigidTransform, start_time: float = 0.0):
        self._segments: list[Segment] = []
        self._ends: list[float] = []  # each segment's end time, increasing: where a time falls, by bisection
        self._X_end = X_start
        self._start_time = start_time
        self._end_time = start_time

    def then_move_to(self, X_end: RigidTransform, duration: float) -> PoseTrajectory:
        if not duration > 0.0:
            raise ValueError(f"segment duration must be > 0 s, got {duration}")
        rotation = rotation_error(X_end.rotation(), self._X_end.rotation())
        angle = float(np.linalg.norm(rotation))
        axis = rotation / angle if angle > 0.0 else np.array([0.0, 0.0, 1.0])
        translation = X_end.translation() - self._X_end.translation()
        self._segments.append(Segment(self._end_time, duration, self._X_end, translation, angle, axis))
        self._X_end = X_end
        self._end_time += duration
        self._ends.append(self._segments[-1].start_time + duration)
        return self

    def then_hold(self, duration: float) -> PoseTrajectory:
        return self.then_move_to(self._X_end, duration)

    def then_follow(self, other: PoseTrajectory) -> PoseTrajectory:
        """Append ``other``'s segments, re-timed to start at this one's end (its first pose
        should be this one's last)."""
        for seg in other._segments:
            self.then_move_to(seg.pose(1.0), seg.duration)
        return self

    def waypoints(self) -> list[RigidTransform]:
        """The start pose and each segment's end: every pose the reference rests at or turns at."""
        return [self.pose(self._start_time), *(seg.pose(1.0) for seg in self._segments)]

    @property
    def start_time(self) -> float:
        return self._start_time

    @property
    def end_time(self) -> float:
        return self._end_time

    def _segment_at(self, t: float) -> Segment | None:
        """The first segment that ends after ``t``; None after the last."""
        k = bisect.bisect_right(self._ends, t)
        return self._segments[k] if k < len(self._segments) else None

    def pose(self, t: float) -> RigidTransform:
        seg = self._segment_at(t)
        return self._X_end if seg is None else seg.pose(seg.progress(t))

    def velocity(self, t: float) -> np.ndarray:
        """V_WT(t): the reference's spatial velocity in W, angular first."""
        seg = self._segment_at(t)
        if seg is None:
            return np.zeros(6)
        rate = seg.rate(t)
        return np.concatenate([(rate * seg.angle) * seg.axis_W, rate * seg.translation])

    def time_at_height(self, z: float, tolerance: float = 1e-6) -> float:
        """The first time the reference's z falls to ``z`` (bisection; the reference must
        descend monotonically from above ``z`` to below it)."""
        lo, hi = self._start_time, self._end_time
        if not self.pose(lo).translation()[2] >= z >= self._X_end.translation()[2]:
            raise ValueError(f"the reference never descends through z = {z} m")
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if self.pose(mid).translation()[2] > z else (lo, mid)
        return hi

    def displacement(self, t0: float, t1: float, wrench: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(rotation vector in W, translation in W) the reference moves from t0 to t1;
        a planned motion ignores the wrench."""
        px = py = pz = wx = wy = wz = 0.0
        # The segments that overlap (t0, t1): from the first that ends after t0 to the last that starts before t1.
        for seg in itertools.islice(self._segments, bisect.bisect_right(self._ends, t0), None):
            if seg.start_time >= t1:
                break
            ds = seg.progress(t1) - seg.progress(t0)
            (tx, ty, tz), (ax, ay, az) = seg.steps
            px, py, pz = px + ds * tx, py + ds * ty, pz + ds * tz
            turn = ds * seg.angle
            wx, wy, wz = wx + turn * ax, wy + turn * ay, wz + turn * az
        return np.array([wx, wy, wz]), np.array([px, py, pz])


def move_duration(distance: float, max_speed: float, max_acceleration: float) -> float:
    """Shortest minimum-jerk duration within the limits (peak speed 1.875 d/T,
    peak acceleration 5.774 d/T^2)."""
    if distance <= 0.0:
        return 0.0
    return max(1.875 * distance / max_speed, math.sqrt(5.774 * distance / max_acceleration))


class Reference(Protocol):
    """What the accommodation controller follows: a :class:`PoseTrajectory` or a
    :class:`forcealign.control.search.ForceRegulated` one."""

    @property
    def accommodated(self) -> bool:
        """Whether Eq. 1 scales the reference's steps by the contact force."""
        ...

    @property
    def end_time(self) -> float: ...

    @property
    def lateral_stiffness_scale(self) -> float:
        """What the impedance law's x-y stiffness (task frame) is multiplied by while this reference is followed."""
        ...

    def displacement(self, t0: float, t1: float, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def waypoints(self) -> list[RigidTransform]:
        """The poses it moves between, its first pose first (the z a force regulation servoes aside)."""
        ...


class MoveLimits(Protocol):
    """Speed and acceleration limits of a move: the fastening config's, or a robot's."""

    @property
    def max_speed(self) -> float: ...  # m/s

    @property
    def max_acceleration(self) -> float: ...  # m/s^2

    @property
    def max_angular_speed(self) -> float: ...  # rad/s

    @property
    def max_angular_acceleration(self) -> float: ...  # rad/s^2


def move_time(X_from: RigidTransform, X_to: RigidTransform, limits: MoveLimits) -> float:
    """Shortest minimum-jerk duration from ``X_from`` to ``X_to`` within the translational and rotational limits."""
    distance = float(np.linalg.norm(X_to.translation() - X_from.translation()))
    angle = float(np.linalg.norm(rotation_error(X_to.rotation(), X_from.rotation())))
    return max(
        move_duration(distance, limits.max_speed, limits.max_acceleration),
        move_duration(angle, limits.max_angular_speed, limits.max_angular_acceleration),
    )


def rotation_error(R_desired: RotationMatrix, R: RotationMatrix) -> np.ndarray:
    """Angle-axis vector of R_desired R^-1, in the world frame.

    Correct for any angle; the small-angle vee(skew) error vanishes at 180 degrees.
    """
    angle_axis = R_desired.multiply(R.inverse()).ToAngleAxis()
    return angle_axis.angle() * angle_axis.axis()


def tip_pose_over(pose: PlanarPose, z: float) -> RigidTransform:
    """Socket tip at height z over a planar pose, bit pointing down, flats at pose.theta."""
    R = RotationMatrix.MakeZRotation(pose.theta).multiply(RotationMatrix.MakeXRotation(math.pi))
    return RigidTransform(R, [pose.x, pose.y, z])
