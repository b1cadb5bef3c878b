"""Cartesian impedance control of the socket tip, paper Eq. 2, as a Drake system (the law
itself is :func:`forcealign.control.laws.impedance_torque`).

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

from forcealign.control import laws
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
        self._gains = gains_of_plant(plant, config, q_posture, torque_limit_fraction)
        self._compensate_gravity = compensate_gravity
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
        plant, ctx = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(ctx, x)
        X_WT = self._frame.CalcPoseInWorld(ctx)
        J = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, self._frame, _ORIGIN, self._world, self._world)
        bias = plant.CalcBiasTerm(ctx)
        if self._compensate_gravity:
            bias = bias - plant.CalcGravityGeneralizedForces(ctx)
        tau = laws.impedance_torque(
            self._gains, q, v, X_WT.rotation().matrix(), X_WT.translation(), J, plant.CalcMassMatrix(ctx), bias,
            rotation_error(X_WC.rotation(), X_WT.rotation()), X_WC.translation(),
            self._V_WC.Eval(context), float(self._lateral_scale.Eval(context)[0]),
        )
        output.SetFromVector(tau)


def gains_of_plant(
    plant: MultibodyPlant, config: ControllerConfig, q_posture: np.ndarray, torque_limit_fraction: float = 1.0
) -> laws.ImpedanceGains:
    """Eq. 2's gains from ``config``, with the joint damping and effort limits of the
    controller's model ``plant``: what the Drake system and the MuJoCo arms both use."""
    actuators = _actuators(plant)
    damping = np.zeros(plant.num_velocities())
    for actuator in actuators:
        joint = actuator.joint()
        damping[joint.velocity_start()] = joint.default_damping()
    efforts = np.array([a.effort_limit() for a in actuators])
    return laws.ImpedanceGains.of(config, q_posture, damping, efforts, torque_limit_fraction)


def _actuators(plant: MultibodyPlant):
    return [plant.get_joint_actuator(JointActuatorIndex(i)) for i in range(plant.num_actuators())]
