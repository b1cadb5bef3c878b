"""Reference pose trajectories for the tool tip: straight segments with a smooth timing law.

A minimum-jerk timing law starts and ends each segment at rest, so the
accommodation controller never sees a step in the reference (the paper's solver
crashes came from abrupt trajectory changes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix


def minimum_jerk(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def interpolate(X_start: RigidTransform, X_end: RigidTransform, s: float) -> RigidTransform:
    """Straight line in position, constant-axis rotation in orientation."""
    p = (1.0 - s) * X_start.translation() + s * X_end.translation()
    R_delta = X_start.rotation().inverse().multiply(X_end.rotation())
    angle_axis = R_delta.ToAngleAxis()
    R = X_start.rotation().multiply(RotationMatrix(AngleAxis(s * angle_axis.angle(), angle_axis.axis())))
    return RigidTransform(R, p)


@dataclass(frozen=True)
class Segment:
    start_time: float
    duration: float
    X_start: RigidTransform
    X_end: RigidTransform


class PoseTrajectory:
    """Piecewise pose reference X_WT(t); holds its last pose after the end."""

    def __init__(self, X_start: RigidTransform, start_time: float = 0.0):
        self._segments: list[Segment] = []
        self._X_end = X_start
        self._end_time = start_time

    def then_move_to(self, X_end: RigidTransform, duration: float) -> "PoseTrajectory":
        if not duration > 0.0:
            raise ValueError(f"segment duration must be > 0 s, got {duration}")
        self._segments.append(Segment(self._end_time, duration, self._X_end, X_end))
        self._X_end = X_end
        self._end_time += duration
        return self

    def then_hold(self, duration: float) -> "PoseTrajectory":
        return self.then_move_to(self._X_end, duration)

    @property
    def end_time(self) -> float:
        return self._end_time

    def pose(self, t: float) -> RigidTransform:
        for seg in self._segments:
            if t < seg.start_time + seg.duration:
                s = minimum_jerk((t - seg.start_time) / seg.duration)
                return interpolate(seg.X_start, seg.X_end, s)
        return self._X_end


def rotation_error(R_desired: RotationMatrix, R: RotationMatrix) -> np.ndarray:
    """Angle-axis vector of R_desired R^-1, in the world frame.

    Correct for any angle; the small-angle vee(skew) error vanishes at 180 degrees.
    """
    angle_axis = R_desired.multiply(R.inverse()).ToAngleAxis()
    return angle_axis.angle() * angle_axis.axis()
