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
from scipy.linalg import lapack

from forcealign.control.trajectory import rotation_error
from forcealign.scenario import ControllerConfig

_ORIGIN = np.zeros(3)


class CartesianImpedanceController(LeafSystem):
    """Inputs ``arm_state`` (q, v), ``X_WC``, ``V_WC`` and ``lateral_stiffness_scale`` (the
    task frame's x-y stiffness times it, damping kept at the configured ratio); output ``torque``.

    ``plant`` is the controller's own model of the arm and tool (no world), with as
    many positions as the arm has joints. ``compensate_gravity`` False leaves out the
    -tau_g term, for a robot whose own controller compensates gravity under the
    commanded torque (the iiwa in FRI torque mode, Drake's ``SimIiwaDriver``). The
    torque is clipped to ``torque_limit_fraction`` of the actuators' effort limits (a
    real robot's margin below them).
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        task_frame: Frame,
        config: ControllerConfig,
        q_posture: np.ndarray,
        compensate_gravity: bool = True,
        torque_limit_fraction: float = 1.0,
    ):
        super().__init__()
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()
        self._world = plant.world_frame()
        self._frame = task_frame
        self._n = plant.num_positions()
        self._K = np.concatenate([config.rotational_stiffness, config.translational_stiffness])
        self._damping_ratio = config.damping_ratio
        self._B = 2.0 * config.damping_ratio * np.sqrt(self._K)
        # Equal gains on all three axes of a block are frame-independent: skip the rotations.
        self._isotropic = bool(np.all(self._K[:3] == self._K[0]) and np.all(self._K[3:] == self._K[3]))
        self._k_posture = config.nullspace_stiffness
        self._d_posture = config.nullspace_damping
        # The model's viscous joint damping, cancelled by feedforward where configured.
        self._joint_damping = np.zeros(self._n)
        if config.compensate_joint_damping:
            for actuator in _actuators(plant):
                joint = actuator.joint()
                self._joint_damping[joint.velocity_start()] = joint.default_damping()
        self._q_posture = np.asarray(q_posture, dtype=float)
        self._compensate_gravity = compensate_gravity
        self._torque_limit = torque_limit_fraction * np.array([a.effort_limit() for a in _actuators(plant)])
        self._state = self.DeclareVectorInputPort("arm_state", 2 * self._n)
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._V_WC = self.DeclareVectorInputPort("V_WC", 6)
        self._lateral_scale = self.DeclareVectorInputPort("lateral_stiffness_scale", 1)
        self.DeclareVectorOutputPort("torque", self._n, self._calc_torque)

    def arm_state_input(self):
        return self._state

    def pose_input(self):
        return self._X_WC

    def velocity_input(self):
        return self._V_WC

    def lateral_stiffness_scale_input(self):
        return self._lateral_scale

    def _calc_torque(self, context: Context, output: BasicVector) -> None:
        x = self._state.Eval(context)
        q, v = x[: self._n], x[self._n :]
        X_WC: RigidTransform = self._X_WC.Eval(context)
        V_WC = self._V_WC.Eval(context)
        plant, ctx = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(ctx, x)

        X_WT = self._frame.CalcPoseInWorld(ctx)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frame, _ORIGIN, self._world, self._world)
        # M and Lambda^-1 are symmetric positive definite: LAPACK's Cholesky solve costs
        # a quarter of np.linalg.solve's call overhead, and this runs every step.
        M_inv_JT = _spd_solve(plant.CalcMassMatrix(ctx), J.T)
        Lambda_inv = J @ M_inv_JT

        error = np.concatenate(
            [rotation_error(X_WC.rotation(), X_WT.rotation()), X_WC.translation() - X_WT.translation()]
        )
        velocity_error = V_WC - J @ v
        K, B, isotropic = self._K, self._B, self._isotropic
        scale = float(self._lateral_scale.Eval(context)[0])
        if scale != 1.0:  # the reference stiffens (or softens) x-y in the task frame
            K = K.copy()
            K[3:5] *= scale
            B = 2.0 * self._damping_ratio * np.sqrt(K)
            isotropic = False
        if isotropic:
            F = K * error + B * velocity_error
        else:
            # Gains are diagonal in the task frame T: K_W = R_WT K_T R_WT^T per 3x3 block.
            R_WT = X_WT.rotation().matrix()
            F = np.concatenate(
                [
                    R_WT @ (K[:3] * (R_WT.T @ error[:3]) + B[:3] * (R_WT.T @ velocity_error[:3])),
                    R_WT @ (K[3:] * (R_WT.T @ error[3:]) + B[3:] * (R_WT.T @ velocity_error[3:])),
                ]
            )
        # J^T Lambda F + N^T tau_posture with the dynamically consistent null-space
        # projector N^T = I - J^T Lambda J M^-1, folded into one 6x6 solve.
        tau_posture = self._k_posture * (self._q_posture - q) - self._d_posture * v
        task = _spd_solve(Lambda_inv, F - M_inv_JT.T @ tau_posture)
        tau = J.T @ task + tau_posture + plant.CalcBiasTerm(ctx) + self._joint_damping * v
        if self._compensate_gravity:
            tau -= plant.CalcGravityGeneralizedForces(ctx)
        output.SetFromVector(np.minimum(np.maximum(tau, -self._torque_limit), self._torque_limit))


def _spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    _, x, info = lapack.dposv(A, b)
    if info != 0:
        raise RuntimeError(f"impedance controller: a matrix that must be positive definite is not (LAPACK info {info})")
    return x


def _actuators(plant: MultibodyPlant):
    return [plant.get_joint_actuator(JointActuatorIndex(i)) for i in range(plant.num_actuators())]
