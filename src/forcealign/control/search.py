"""References for motions made while the bit presses on the head.

Eq. 1 slows a planned motion in contact by exp(-K_a |f|), which at the resting
force of about 10 N leaves a fifth of every step: a turn of the bit under
accommodation barely moves it. :class:`ForceRegulated` instead follows its planned
rotation and lateral motion exactly and replaces the planned height by a regulated
axial force, so the bit keeps a light, known contact however the surface under it
moves (the head dropping into the socket included).

:func:`contact_offset` locates a contact from the wrist wrench: for a force F on the
bit at r = (r_x, r_y, -L) from the sensor origin (L the bit length, the bit
vertical), the torque M = r x F gives

    r_x = (-L F_x - M_y) / F_z,    r_y = (M_x - L F_y) / F_z.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from forcealign.control.trajectory import PoseTrajectory
from forcealign.scenario import AxialForceConfig


@dataclass(frozen=True)
class ForceRegulated:
    """``trajectory``'s rotation and x-y motion, with z servoed to ``axial.force``; the
    impedance's x-y stiffness times ``lateral_stiffness_scale`` meanwhile (a turn on a
    tilted head drags the bit sideways by its friction over the stiffness)."""

    trajectory: PoseTrajectory
    axial: AxialForceConfig
    lateral_stiffness_scale: float = 1.0

    accommodated = False  # the axial force is regulated here, not by Eq. 1

    @property
    def end_time(self) -> float:
        return self.trajectory.end_time

    def waypoints(self) -> list[RigidTransform]:
        return self.trajectory.waypoints()

    def displacement(self, t0: float, t1: float, wrench: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dw, dp = self.trajectory.displacement(t0, t1)
        error = self.axial.force - wrench[2]  # F_z > 0 pushes the bit up
        speed = self.axial.max_speed
        dp[2] = -min(max(self.axial.gain * float(error), -speed), speed) * (t1 - t0)
        return dw, dp


def contact_offset(wrench: np.ndarray, bit_length: float, min_force: float) -> np.ndarray:
    """(r_x, r_y) in W of the contact's centre from the bit axis, from F_So_W; NaN
    when the axial force is below ``min_force``, too light to locate it."""
    fx, fy, fz, mx, my, _ = wrench
    if fz < min_force:
        return np.full(2, np.nan)
    return np.array([(-bit_length * fx - my) / fz, (mx - bit_length * fy) / fz])
