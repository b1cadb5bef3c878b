"""The iiwa 7 with the socket bit welded at its wrist force/torque sensor, as a Drake model.

Used twice: in the simulation plant (which adds the socket's contact geometry, see
``forcealign.sim.parts.register_socket``) and in the controller's own plant
(kinematics and inertia only), as a real controller holds a model of the robot and
nothing of the world. Both the simulation and the robot over LCM build the
controller's plant here, and both remove the tool's weight from a sensor reading with
:func:`weight_wrench`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Body, FixedOffsetFrame, Frame, ModelInstanceIndex, SpatialInertia, WeldJoint

from forcealign import models
from forcealign.geometry.hexagon import circumradius
from forcealign.scenario import FastenerConfig

ARM_JOINTS = tuple(f"iiwa_joint_{i}" for i in range(1, 8))
JOINTS = len(ARM_JOINTS)
# The flange face (media flange) sits this far along iiwa_link_7's z from its origin.
FLANGE_OFFSET = 0.045
SENSOR_JOINT = "wrist_ft_sensor"


@dataclass(frozen=True)
class ArmHandles:
    arm: ModelInstanceIndex
    tool: Body
    sensor_frame: Frame
    tip_frame: Frame


def tool_inertia(fastener: FastenerConfig) -> SpatialInertia:
    """A solid rod from the sensor face (origin) along +z: crude but mass-correct."""
    radius = circumradius(fastener.socket_across_flats) + fastener.socket_wall_thickness
    about_com = SpatialInertia.SolidCylinderWithMass(radius, fastener.bit_length, fastener.bit_mass, [0, 0, 1])
    return about_com.Shift([0.0, 0.0, -fastener.bit_length / 2.0])


def add_arm_with_tool(plant: MultibodyPlant, fastener: FastenerConfig, tip_yaw: float = 0.0) -> ArmHandles:
    """Add the arm (base welded at the world origin) and the tool, without collision
    geometry. ``tip_yaw`` turns the tip frame about the bit's axis: by a multiple of 60
    degrees the hexagonal socket is the same, but the arm reaches a given tip pose with
    joint 7 half a turn away."""
    parser = Parser(plant)
    models.register(parser.package_map())
    (arm,) = parser.AddModels(url=models.IIWA7_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", arm), RigidTransform())

    tool_instance = plant.AddModelInstance("socket_bit")
    tool = plant.AddRigidBody("socket_bit", tool_instance, tool_inertia(fastener))
    X_7S = RigidTransform(RollPitchYaw(0.0, 0.0, 0.0), [0.0, 0.0, FLANGE_OFFSET])
    # The weld is the sensor: its reaction force is what a wrist F/T sensor reads.
    plant.AddJoint(WeldJoint(SENSOR_JOINT, plant.GetFrameByName("iiwa_link_7", arm), tool.body_frame(), X_7S))
    tip_frame = plant.AddFrame(
        FixedOffsetFrame(
            "socket_tip", tool.body_frame(), RigidTransform(RotationMatrix.MakeZRotation(tip_yaw), [0.0, 0.0, fastener.bit_length])
        )
    )
    return ArmHandles(arm=arm, tool=tool, sensor_frame=tool.body_frame(), tip_frame=tip_frame)


def build_control_plant(fastener: FastenerConfig, tip_yaw: float = 0.0) -> tuple[MultibodyPlant, ArmHandles]:
    """The controller's model: arm and tool inertia, no world, no geometry (``tip_yaw``: see :func:`add_arm_with_tool`)."""
    plant = MultibodyPlant(time_step=0.0)
    handles = add_arm_with_tool(plant, fastener, tip_yaw=tip_yaw)
    plant.Finalize()
    return plant, handles


def weight_wrench(weight: np.ndarray, p_SoScm: np.ndarray) -> np.ndarray:
    """The wrench a tool's weight puts on the sensor, force then torque about So; the
    weight and the tool's centre of mass from So are in one frame, the result in it too."""
    return np.concatenate([weight, _cross(p_SoScm, weight)])


def rotate_wrench(R_AB: np.ndarray, F_B: np.ndarray) -> np.ndarray:
    """A wrench (force then torque) expressed in frame B, re-expressed in A (R_AB a 3x3 matrix).
    The moment point stays where it was: only the components turn."""
    return np.concatenate([R_AB @ F_B[:3], R_AB @ F_B[3:]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors; np.cross costs ~20x more per call, and this runs every step."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])
