"""The probe diagram: plant, scene graph, accommodation + impedance control, wrist sensor.

Built once per scenario and reused for every episode: the screw sits on a locked
planar joint, so moving it per sample is a context change, not a rebuild.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Meshcat, MeshcatVisualizer, SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import FixedOffsetFrame, ModelInstanceIndex, PlanarJoint, SpatialInertia, UnitInertia
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, OutputPort
from pydrake.systems.primitives import VectorLogSink

from forcealign.control.accommodation import AccommodationController
from forcealign.control.controller import Controller, add_controller
from forcealign.control.impedance import CartesianImpedanceController
from forcealign.models.arm import SENSOR_JOINT, ArmHandles, add_arm_with_tool, build_control_plant
from forcealign.scenario import ScenarioConfig
from forcealign.sim.parts import register_screw, register_socket, register_surface
from forcealign.sim.world import SensorModel, WorldDraw, nominal_world
from forcealign.sim.wrist_sensor import WristForceTorqueSensor


@dataclass
class ProbeScene:
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ArmHandles
    screw: ModelInstanceIndex
    screw_joint: PlanarJoint
    control_plant: MultibodyPlant
    control_arm: ArmHandles
    accommodation: AccommodationController
    impedance: CartesianImpedanceController
    sensor: WristForceTorqueSensor
    reading: LeafSystem  # what the controller reads: the sensor, or its model (SensorModel) under a perturbation
    wrench_log: VectorLogSink
    meshcat_visualizer: MeshcatVisualizer | None


def plant_config(scenario: ScenarioConfig) -> MultibodyPlantConfig:
    sim, contact = scenario.simulation, scenario.contact
    return MultibodyPlantConfig(
        time_step=sim.time_step,
        discrete_contact_approximation=sim.solver,
        contact_model=sim.contact_model,
        penetration_allowance=contact.penetration_allowance,
        stiction_tolerance=contact.stiction_tolerance,
        sap_near_rigid_threshold=sim.sap_near_rigid_threshold,
        # Sampled ports keep the previous episode's last reaction force in the
        # reset context; unsampled ones are computed from the current state, at no
        # extra cost because the step's contact solution is cached.
        use_sampled_output_ports=False,
    )


@dataclass
class ProbeWorld:
    """The physical half of the probe diagram: the plant with the arm, tool, screw and
    work surface, and the wrist sensor; what a controller, ours or a robot driver's,
    is attached to."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ArmHandles
    screw: ModelInstanceIndex
    screw_joint: PlanarJoint
    sensor: WristForceTorqueSensor


def add_probe_world(builder: DiagramBuilder, scenario: ScenarioConfig, screw_tilt: tuple[float, float] = (0.0, 0.0)) -> ProbeWorld:
    """The plant of ``scenario``; ``screw_tilt`` (rad, a rotation vector about W's x and y)
    tilts the screw about its foot on the surface."""
    plant, scene_graph = AddMultibodyPlant(plant_config(scenario), builder)
    arm = add_arm_with_tool(plant, scenario.fastener)
    register_socket(plant, arm.tool, scenario.fastener, scenario.contact)

    screw = plant.AddModelInstance("screw")
    screw_body = plant.AddRigidBody(
        "screw", screw, SpatialInertia(0.02, np.zeros(3), UnitInertia.SolidCylinder(0.005, 0.02, [0, 0, 1]))
    )
    surface_frame = plant.AddFrame(
        FixedOffsetFrame("work_surface", plant.world_frame(), RigidTransform([0.0, 0.0, scenario.scene.surface_height]))
    )
    if screw_tilt == (0.0, 0.0):
        screw_joint = plant.AddJoint(PlanarJoint("screw_pose", surface_frame, screw_body.body_frame()))
    else:
        # The planar joint places the screw's foot; the screw stands on it at the tilt.
        foot = plant.AddRigidBody("screw_foot", screw, SpatialInertia(1e-3, np.zeros(3), UnitInertia.SolidSphere(0.001)))
        screw_joint = plant.AddJoint(PlanarJoint("screw_pose", surface_frame, foot.body_frame()))
        tilt = np.array([*screw_tilt, 0.0])
        angle = float(np.linalg.norm(tilt))
        R_tilt = RotationMatrix(AngleAxis(angle, tilt / angle))
        plant.WeldFrames(foot.body_frame(), screw_body.body_frame(), RigidTransform(R_tilt, np.zeros(3)))
    screw_ids = register_screw(plant, screw_body, scenario.fastener, scenario.contact)
    nominal = scenario.scene.screw_pose
    surface_ids = register_surface(plant, (nominal.x, nominal.y), scenario.scene.surface_height, scenario.contact)
    plant.Finalize()
    # The head stands on the surface by construction; their contact is not physics we model.
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeBetween(GeometrySet(list(screw_ids)), GeometrySet(list(surface_ids)))
    )
    sensor = builder.AddSystem(WristForceTorqueSensor(plant, plant.GetJointByName(SENSOR_JOINT), arm.tool))
    builder.Connect(plant.get_reaction_forces_output_port(), sensor.reaction_forces_input())
    builder.Connect(plant.get_body_poses_output_port(), sensor.body_poses_input())
    return ProbeWorld(plant, scene_graph, arm, screw, screw_joint, sensor)


@dataclass(frozen=True)
class ControlSide:
    """What the controller reads (the sensor, or its model) and the controller reading it."""

    reading: LeafSystem
    sensor_model: SensorModel | None  # its body_poses input is the caller's to connect
    controller: Controller
    control_plant: MultibodyPlant
    control_arm: ArmHandles


def add_control_side(
    builder: DiagramBuilder, scenario: ScenarioConfig, sensor: LeafSystem, arm_state: OutputPort, tool_pose: int, tareable: bool
) -> ControlSide:
    """The controller's half of the Drake simulation (MuJoCo arms run the same laws without
    a diagram): ``sensor``'s wrench (F_So_W, its output port) read through the sensor's
    model where ``tareable`` or the scenario perturbs the sensor (``tool_pose``: the index,
    in the body poses the caller connects, of the body S is fixed in), and the controller
    from ``scenario`` reading it, on ``arm_state``. The caller connects the controller's torque."""
    reading = sensor
    model = None
    if tareable or not scenario.perturbation.sensor.nominal:
        model = builder.AddSystem(SensorModel(scenario.simulation.time_step, scenario.perturbation.sensor, tool_pose))
        builder.Connect(sensor.get_output_port(), model.get_input_port(0))
        reading = model
    control_plant, control_arm = build_control_plant(scenario.fastener)
    controller = add_controller(builder, control_plant, control_arm.tip_frame, scenario, period=scenario.simulation.time_step, arm_state=arm_state)
    builder.Connect(reading.get_output_port(), controller.wrench)
    return ControlSide(reading, model, controller, control_plant, control_arm)


def build_probe_scene(
    scenario: ScenarioConfig, meshcat: Meshcat | None = None, world_draw: WorldDraw | None = None, tareable: bool = False
) -> ProbeScene:
    """The probe diagram: the controller from ``scenario`` (what the controller believes),
    the plant from ``world_draw`` (a perturbed trial's cell; default: the same scenario).
    ``tareable`` reads the sensor through its model even when it is nominal, so the
    controller can zero it (``SensorModel.tare``); a perturbed sensor always is."""
    builder = DiagramBuilder()
    drawn = world_draw or nominal_world(scenario)
    world = add_probe_world(builder, drawn.scenario, drawn.screw_tilt)
    plant, scene_graph, arm, sensor = world.plant, world.scene_graph, world.arm, world.sensor
    side = add_control_side(builder, scenario, sensor, plant.get_state_output_port(arm.arm), int(arm.tool.index()), tareable)
    if side.sensor_model is not None:
        builder.Connect(plant.get_body_poses_output_port(), side.sensor_model.body_poses_input())
    reading, controller = side.reading, side.controller
    builder.Connect(controller.torque, plant.get_actuation_input_port(arm.arm))
    # Every step is logged: the peak force needs the full rate; the series is downsampled later.
    wrench_log = builder.AddSystem(VectorLogSink(6, publish_period=scenario.simulation.time_step))
    builder.Connect(reading.get_output_port(), wrench_log.get_input_port())

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    return ProbeScene(
        diagram=diagram,
        plant=plant,
        scene_graph=scene_graph,
        arm=arm,
        screw=world.screw,
        screw_joint=world.screw_joint,
        control_plant=side.control_plant,
        control_arm=side.control_arm,
        accommodation=controller.accommodation,
        impedance=controller.impedance,
        sensor=sensor,
        reading=reading,
        wrench_log=wrench_log,
        meshcat_visualizer=visualizer,
    )

