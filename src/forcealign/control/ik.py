"""Inverse kinematics for the tool tip by damped least squares.

Deterministic and solver-free: the same target and seed give the same joint
angles on every machine, which the datasets rely on. The redundant joint is
pulled toward the seed posture in the Jacobian's null space until that pull
vanishes, which is also the rest posture of the impedance controller's
null-space term: an episode then starts without the elbow drifting.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context

from forcealign.control.trajectory import rotation_error


class IkFailure(RuntimeError):
    pass


def solve_tip_pose(
    plant: MultibodyPlant,
    frame: Frame,
    X_WT: RigidTransform,
    q_seed: np.ndarray,
    *,
    context: Context | None = None,
    tolerance: float = 1e-9,
    max_iterations: int = 500,
    damping: float = 1e-3,
) -> np.ndarray:
    """Joint angles that put ``frame`` at X_WT, the redundancy resolved toward ``q_seed``.
    ``context``: a context of ``plant`` to compute in (its positions are overwritten), so
    that a caller solving many poses does not build one each time."""
    context = plant.CreateDefaultContext() if context is None else context
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    q = np.clip(np.asarray(q_seed, dtype=float), lower, upper)
    damped = damping**2 * np.eye(6)
    for _ in range(max_iterations):
        plant.SetPositions(context, q)
        X = frame.CalcPoseInWorld(context)
        error = np.concatenate(
            [rotation_error(X_WT.rotation(), X.rotation()), X_WT.translation() - X.translation()]
        )
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kQDot, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        posture_pull = _null_space_part(J, q_seed - q)
        if np.linalg.norm(error) < tolerance and np.linalg.norm(posture_pull) < tolerance:
            return q
        q = np.clip(q + J.T @ np.linalg.solve(J @ J.T + damped, error) + 0.5 * posture_pull, lower, upper)
    raise IkFailure(
        f"no joint angles reach tip pose p={np.round(X_WT.translation(), 4).tolist()} "
        f"within {tolerance} after {max_iterations} iterations (residual {np.linalg.norm(error):.2e}); "
        "the target may be outside the arm's workspace"
    )


def _null_space_part(J: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """(I - J^+ J) offset: the part of a joint offset that does not move the tip. Where J
    J^T is well conditioned, J^+ = J^T (J J^T)^-1 from a 6x6 solve (a sixth of an SVD's
    cost); near a singular arm (stretched out, folded), the pseudo-inverse, whose cut-off
    drops the directions the arm cannot move in."""
    JJT = J @ J.T
    try:
        pivots = np.diag(np.linalg.cholesky(JJT))
        well_conditioned = bool(pivots.min() > 1e-4 * pivots.max())  # cond(J J^T) below about 1e8
    except np.linalg.LinAlgError:
        well_conditioned = False
    if well_conditioned:
        return offset - J.T @ np.linalg.solve(JJT, J @ offset)
    return offset - np.linalg.pinv(J) @ (J @ offset)


def joint_velocity_for_tip(
    plant: MultibodyPlant, frame: Frame, q: np.ndarray, V_WT: np.ndarray, *, context: Context | None = None
) -> np.ndarray:
    """Joint velocities that move the tip at V_WT (angular first, in W) with no motion in
    the dynamically consistent null space: v = M^-1 J^T Lambda V_WT, the state an arm
    under the impedance controller's null-space damping settles into while tracking.
    ``context``: as :func:`solve_tip_pose`'s."""
    context = plant.CreateDefaultContext() if context is None else context
    plant.SetPositions(context, q)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    M_inv_JT = np.linalg.solve(plant.CalcMassMatrix(context), J.T)
    return M_inv_JT @ np.linalg.solve(J @ M_inv_JT, V_WT)
