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
    context = context or plant.CreateDefaultContext()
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
        JJT = J @ J.T
        try:
            # The pull toward the seed in the null space, (I - J^+ J)(q_seed - q), with
            # J^+ = J^T (J J^T)^-1 for a J of full row rank: two 6x6 solves cost a sixth of an SVD.
            offset = q_seed - q
            posture_pull = offset - J.T @ np.linalg.solve(JJT, J @ offset)
            if np.linalg.norm(error) < tolerance and np.linalg.norm(posture_pull) < tolerance:
                return q
            q = np.clip(q + J.T @ np.linalg.solve(JJT + damped, error) + 0.5 * posture_pull, lower, upper)
        except np.linalg.LinAlgError as exc:
            raise IkFailure(
                f"no joint angles reach tip pose p={np.round(X_WT.translation(), 4).tolist()}: the arm came to a "
                "singular configuration on the way (stretched out or folded); the target may be outside its workspace"
            ) from exc
    raise IkFailure(
        f"no joint angles reach tip pose p={np.round(X_WT.translation(), 4).tolist()} "
        f"within {tolerance} after {max_iterations} iterations (residual {np.linalg.norm(error):.2e}); "
        "the target may be outside the arm's workspace"
    )


def joint_velocity_for_tip(
    plant: MultibodyPlant, frame: Frame, q: np.ndarray, V_WT: np.ndarray, *, context: Context | None = None
) -> np.ndarray:
    """Joint velocities that move the tip at V_WT (angular first, in W) with no motion in
    the dynamically consistent null space: v = M^-1 J^T Lambda V_WT, the state an arm
    under the impedance controller's null-space damping settles into while tracking.
    ``context``: as :func:`solve_tip_pose`'s."""
    context = context or plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    M_inv_JT = np.linalg.solve(plant.CalcMassMatrix(context), J.T)
    return M_inv_JT @ np.linalg.solve(J @ M_inv_JT, V_WT)
