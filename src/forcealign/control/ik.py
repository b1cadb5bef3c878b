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

from forcealign.control.trajectory import rotation_error


class IkFailure(RuntimeError):
    pass


def solve_tip_pose(
    plant: MultibodyPlant,
    frame: Frame,
    X_WT: RigidTransform,
    q_seed: np.ndarray,
    *,
    tolerance: float = 1e-9,
    max_iterations: int = 500,
    damping: float = 1e-3,
) -> np.ndarray:
    context = plant.CreateDefaultContext()
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    q = np.clip(np.asarray(q_seed, dtype=float), lower, upper)
    for _ in range(max_iterations):
        plant.SetPositions(context, q)
        X = frame.CalcPoseInWorld(context)
        error = np.concatenate(
            [rotation_error(X_WT.rotation(), X.rotation()), X_WT.translation() - X.translation()]
        )
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kQDot, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        posture_pull = (np.eye(len(q)) - np.linalg.pinv(J) @ J) @ (q_seed - q)
        if np.linalg.norm(error) < tolerance and np.linalg.norm(posture_pull) < tolerance:
            return q
        J_pinv = J.T @ np.linalg.inv(J @ J.T + damping**2 * np.eye(6))
        q = np.clip(q + J_pinv @ error + 0.5 * posture_pull, lower, upper)
    raise IkFailure(
        f"no joint angles reach tip pose p={np.round(X_WT.translation(), 4).tolist()} "
        f"within {tolerance} after {max_iterations} iterations (residual {np.linalg.norm(error):.2e}); "
        "the target may be outside the arm's workspace"
    )


def joint_velocity_for_tip(plant: MultibodyPlant, frame: Frame, q: np.ndarray, V_WT: np.ndarray) -> np.ndarray:
    """Joint velocities that move the tip at V_WT (angular first, in W) with no motion in
    the dynamically consistent null space: v = M^-1 J^T Lambda V_WT, the state an arm
    under the impedance controller's null-space damping settles into while tracking."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    M_inv_JT = np.linalg.solve(plant.CalcMassMatrix(context), J.T)
    return M_inv_JT @ np.linalg.solve(J @ M_inv_JT, V_WT)
