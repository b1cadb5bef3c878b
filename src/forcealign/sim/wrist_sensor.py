"""A wrist force/torque sensor read from the weld between flange and tool.

Drake's reaction-forces port gives, per joint, the spatial force on the child body
at the joint's child frame Jc, expressed in Jc. Our weld's Jc is the tool frame S
(the sensor face). In static equilibrium

    F_flange + F_contact + m_tool g = m_tool a,

so with the tool's weight removed (as a real sensor is biased after mounting the
tool) the contact wrench on the tool about So is

    F_contact = -F_flange - m_tool g,   M_contact = -M_flange - p_SoScm x (m_tool g).

The output is expressed in the world frame W: the robot knows R_WS from its
kinematics, and the paper's Figure 3 reads world components. Order: fx, fy, fz
(N), tx, ty, tz (N m), i.e. F_So_W with force first.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Body, Joint
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from forcealign.models.arm import weight_wrench


class WristForceTorqueSensor(LeafSystem):
    def __init__(self, plant: MultibodyPlant, sensor_joint: Joint, tool: Body):
        super().__init__()
        self._joint_index = int(sensor_joint.index())
        self._body_index = int(tool.index())
        inertia = tool.default_spatial_inertia()
        gravity = plant.gravity_field().gravity_vector()
        self._weight_W = inertia.get_mass() * gravity
        self._p_SoScm_S = inertia.get_com()
        self._reactions = self.DeclareAbstractInputPort(
            "reaction_forces", AbstractValue.Make([SpatialForce()] * plant.num_joints())
        )
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()] * plant.num_bodies())
        )
        self.DeclareVectorOutputPort("wrench", 6, self._calc)

    def reaction_forces_input(self):
        return self._reactions

    def body_poses_input(self):
        return self._poses

    def _calc(self, context: Context, output: BasicVector) -> None:
        F_S_S = self._reactions.Eval(context)[self._joint_index]
        # As a plain matrix: RotationMatrix @ vector costs twice numpy's product, three times a step.
        R_WS = self._poses.Eval(context)[self._body_index].rotation().matrix()
        flange_W = np.concatenate([R_WS @ F_S_S.translational(), R_WS @ F_S_S.rotational()])
        output.SetFromVector(-flange_W - weight_wrench(self._weight_W, R_WS @ self._p_SoScm_S))
