"""Finding the work surface by touch, where its height is not known to a millimetre.

A motion over the :class:`forcealign.control.robot.Robot` primitives, used before a
fastening trial (scan and turn's ``touch_off``); no probe a dataset records runs it.
"""

from __future__ import annotations

import dataclasses
import math

from forcealign.control.probe import Probe, SurfaceBelief
from forcealign.control.trajectory import PoseTrajectory, move_duration, tip_pose_over
from forcealign.errors import ForcealignError
from forcealign.scenario import PlanarPose


class TouchOffFailed(ForcealignError, RuntimeError):
    """The touch-off found no surface it can trust, so the controller does not fasten on
    one it does not know: a decision of the controller's, not a broken simulation."""


class HeadInTheWay(TouchOffFailed):
    """The touch-off felt something too high to be the surface: the head, most likely, or
    a surface further off than believed. ``height``: where it was felt (m, W)."""

    def __init__(self, message: str, height: float):
        super().__init__(message)
        self.height = height

    def __reduce__(self) -> tuple[type[HeadInTheWay], tuple[str, float]]:
        # Rebuilt with its height wherever it is unpickled (a worker's error sent back).
        return (type(self), (str(self), self.height))


def touch_surface(probe: Probe, at: PlanarPose, reach: float, speed: float, force_limit: float) -> SurfaceBelief:
    """Come down on the work surface at ``at`` (clear of the head) at ``speed`` until the
    axial force rises by twice the contact threshold over what the sensor read in free
    space (so a bias left after taring does not count), looking down to ``reach`` below
    where the surface is believed to be; a force above ``force_limit`` aborts the descent.
    Returns the belief with the surface at the tip height of the contact; the next
    start moves on from there. Raises :class:`TouchOffFailed` if nothing was felt, or :class:`HeadInTheWay` if
    what was felt is too high to be the surface (the head itself, most likely)."""
    robot, belief, config = probe.robot, probe.belief, probe.scenario.probe
    X_start = tip_pose_over(at, belief.head_top + config.standoff)
    X_end = tip_pose_over(at, belief.surface_height - reach)
    duration = move_duration(X_start.translation()[2] - X_end.translation()[2], speed, math.inf)
    followed = probe.start(PoseTrajectory(X_start).then_move_to(X_end, duration), force_limit=force_limit)
    robot.advance_to(robot.time + 5 * robot.sample_period)
    _, free = robot.wrench_history(-math.inf)
    baseline = float(free[:, 2].mean())
    rise = 2.0 * config.contact_threshold
    while robot.time < followed.end_time - 1e-9:
        robot.advance_to(min(robot.time + robot.sample_period, followed.end_time))
        if robot.wrench()[2] - baseline > rise:  # F_z > 0 pushes the bit up
            found = float(robot.tip_pose().translation()[2])
            if found > belief.surface_height + reach / 2.0:
                raise HeadInTheWay(
                    f"the touch-off at ({at.x:.4f}, {at.y:.4f}) m felt something {1e3 * (found - belief.surface_height):.1f} mm "
                    "above the believed surface: the head? (strategy.touch_off_offsets)",
                    found,
                )
            return dataclasses.replace(belief, surface_height=found)
    raise TouchOffFailed(
        f"the touch-off at ({at.x:.4f}, {at.y:.4f}) m found no surface within {reach * 1e3:.1f} mm below the believed "
        f"{belief.surface_height:.4f} m (strategy.touch_off_reach)"
    )
