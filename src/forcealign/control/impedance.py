"""Cartesian impedance control of the socket tip, paper Eq. 2.

    F_d = K e + B (V_d - V)                      (task frame gains, rotated to world)
    tau = J^T Lambda F_d + C(q, v) v - tau_g(q) + N^T tau_posture

e is the pose error: position difference and the angle-axis vector of
R_d R^-1 (correct for large angles). Lambda = (J M^-1 J^T)^-1 is the
operational-space inertia. The iiwa has one redundant joint, which Eq. 2 leaves
uncontrolled; a posture torque projected into the dynamically consistent null
space N holds the elbow without disturbing the tip.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable, JointActuatorIndex
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from forcealign.control.trajectory import rotation_error
from forcealign.scenario import ControllerConfig


class CartesianImpedanceController(LeafSystem):
    """Inputs ``arm_state`` (q, v), ``X_WC`` and ``V_WC``; output ``torque``.

    ``plant`` is the controller's own model of the arm and tool (no world), with as
    many positions as the arm has joints.
    """

    def __init__(self, plant: MultibodyPlant, task_frame: Frame, config: ControllerConfig, q_posture: np.ndarray):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._frame = task_frame
        self._n = plant.num_positions()
        self._K = np.concatenate([config.rotational_stiffness, config.translational_stiffness])
        self._B = 2.0 * config.damping_ratio * np.sqrt(self._K)
        self._k_posture = config.nullspace_stiffness
        self._d_posture = config.nullspace_damping
        self._q_posture = np.asarray(q_posture, dtype=float)
        self._torque_limit = np.array([a.effort_limit() for a in _actuators(plant)])
        self._state = self.DeclareVectorInputPort("arm_state", 2 * self._n)
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._V_WC = self.DeclareVectorInputPort("V_WC", 6)
        self.DeclareVectorOutputPort("torque", self._n, self._calc_torque)

    def arm_state_input(self):
        return self._state

    def pose_input(self):
        return self._X_WC

    def velocity_input(self):
        return self._V_WC

    def _calc_torque(self, context: Context, output: BasicVector) -> None:
        x = self._state.Eval(context)
        q, v = x[: self._n], x[self._n :]
        X_WC: RigidTransform = self._X_WC.Eval(context)
        V_WC = self._V_WC.Eval(context)
        plant, ctx = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(ctx, x)

        X_WT = self._frame.CalcPoseInWorld(ctx)
        J = plant.CalcJacobianSpatialVelocity(
            ctx, JacobianWrtVariable.kV, self._frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        M = plant.CalcMassMatrix(ctx)
        M_inv_JT = np.linalg.solve(M, J.T)
        Lambda = np.linalg.inv(J @ M_inv_JT)

        # Gains are diagonal in the task frame T: K_W = R_WT K_T R_WT^T per 3x3 block.
        R_WT = X_WT.rotation().matrix()
        error = np.concatenate(
            [rotation_error(X_WC.rotation(), X_WT.rotation()), X_WC.translation() - X_WT.translation()]
        )
        velocity_error = V_WC - J @ v
        F = np.concatenate(
            [
                _task_gain(R_WT, self._K[:3]) @ error[:3] + _task_gain(R_WT, self._B[:3]) @ velocity_error[:3],
                _task_gain(R_WT, self._K[3:]) @ error[3:] + _task_gain(R_WT, self._B[3:]) @ velocity_error[3:],
            ]
        )
        tau = J.T @ (Lambda @ F) + plant.CalcBiasTerm(ctx) - plant.CalcGravityGeneralizedForces(ctx)

        # Dynamically consistent null-space projector N^T = I - J^T Jbar^T, Jbar = M^-1 J^T Lambda.
        N_T = np.eye(self._n) - J.T @ (Lambda @ M_inv_JT.T)
        tau += N_T @ (self._k_posture * (self._q_posture - q) - self._d_posture * v)
        output.SetFromVector(np.clip(tau, -self._torque_limit, self._torque_limit))


def _task_gain(R_WT: np.ndarray, diagonal: np.ndarray) -> np.ndarray:
    return R_WT @ np.diag(diagonal) @ R_WT.T


def _actuators(plant: MultibodyPlant):
    return [plant.get_joint_actuator(JointActuatorIndex(i)) for i in range(plant.num_actuators())]
