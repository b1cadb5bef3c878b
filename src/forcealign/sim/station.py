"""A simulated iiwa station that behaves, on the bus, like drake-iiwa-driver and a wrist F/T sensor.

Its own Drake plant (the arm with the tool, the screw and the work surface, as the
probe scene has them) is driven by Drake's ``SimIiwaDriver`` in torque-only mode:
the commanded torque plus gravity compensation, as the iiwa's own controller does
under FRI. Commands come in through Drake's ``IiwaCommandReceiver``; status goes out
every driver period through Drake's ``IiwaStatusSender``; the sensor publishes
``lcmt_force_torque`` in its own frame, with the tool's weight in it and an optional
bias, as a real sensor that has not been tared does. Nothing connects it to a
controller but the LCM messages.

:class:`StationBus` runs it in lockstep with the robot side
(:class:`forcealign.robot.lcm.LcmRobot`, which never imports this) on one in-process
``memq://`` bus: each wait of the robot is one driver period of the station, so a
hardware-in-the-loop trial is deterministic and runs faster than real time.
"""

from __future__ import annotations

import numpy as np
from drake import lcmt_force_torque, lcmt_iiwa_command, lcmt_iiwa_status
from pydrake.common.value import AbstractValue
from pydrake.lcm import DrakeLcm
from pydrake.manipulation import IiwaCommandReceiver, IiwaControlMode, IiwaDriver, IiwaStatusSender, SimIiwaDriver
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, Context, DiagramBuilder, LeafSystem
from pydrake.systems.lcm import LcmInterfaceSystem, LcmPublisherSystem, LcmSubscriberSystem
from pydrake.systems.primitives import Gain

from forcealign.models.arm import ARM_JOINTS, JOINTS, build_control_plant, rotate_wrench, weight_wrench
from forcealign.robot.config import RobotConfig
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides
from forcealign.sim.scene import add_probe_world


class ForceTorqueMessage(LeafSystem):
    """The sensor's reading as ``lcmt_force_torque``: the contact wrench on the tool
    about So (input in W, as the simulated sensor gives it) re-expressed in the sensor
    frame S, plus the tool's weight and ``bias`` unless the sensor is ``tared``."""

    def __init__(self, plant, tool, bias: np.ndarray, tared: bool):
        super().__init__()
        self._body_index = int(tool.index())
        inertia = tool.default_spatial_inertia()
        self._weight_W = inertia.get_mass() * plant.gravity_field().gravity_vector()
        self._p_SoScm_S = inertia.get_com()
        self._bias = np.asarray(bias, dtype=float)
        self._tared = tared
        self._wrench = self.DeclareVectorInputPort("wrench_W", 6)
        self._poses = self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareAbstractOutputPort("message", lambda: AbstractValue.Make(lcmt_force_torque()), self._calc)

    def set_bias(self, bias: np.ndarray) -> None:
        if self._tared:
            raise ValueError("a tared sensor adds no bias: build the station with tared=False to move its bias")
        self._bias = np.asarray(bias, dtype=float)

    def wrench_input(self):
        return self._wrench

    def body_poses_input(self):
        return self._poses

    def _calc(self, context: Context, output) -> None:
        R_SW = self._poses.Eval(context)[self._body_index].rotation().inverse().matrix()
        wrench_W = self._wrench.Eval(context)
        reading = rotate_wrench(R_SW, wrench_W)
        if not self._tared:
            weight_S = R_SW @ self._weight_W
            reading = reading + weight_wrench(weight_S, self._p_SoScm_S) + self._bias
        message = lcmt_force_torque()
        message.timestamp = int(round(context.get_time() * 1e3))  # ms, the message's unit
        message.fx, message.fy, message.fz, message.tx, message.ty, message.tz = (float(v) for v in reading)
        output.set_value(message)


class SimulatedStation:
    """The station, on ``lcm``, with the screw at ``scenario.scene.screw_pose`` until :meth:`place_screw`."""

    def __init__(
        self,
        scenario: ScenarioConfig,
        config: RobotConfig,
        lcm: DrakeLcm,
        *,
        bias: np.ndarray | None = None,
        tared: bool = False,
    ):
        period = config.status_period
        # The plant steps at the driver's period: a command holds for exactly one step.
        self.scenario = apply_overrides(scenario, [f"simulation.time_step={period}"])
        self.config = config
        self.lcm = lcm
        builder = DiagramBuilder()
        world = add_probe_world(builder, self.scenario)
        self._world = world
        self._driver_plant, _ = build_control_plant(self.scenario.fastener)
        driver = SimIiwaDriver.AddToBuilder(
            builder,
            world.plant,
            world.arm.arm,
            IiwaDriver(control_mode="torque_only", lcm_status_period=period),
            self._driver_plant,
        )
        subscriber = builder.AddSystem(
            LcmSubscriberSystem.Make(config.command_channel, lcmt_iiwa_command, lcm, use_cpp_serializer=True)
        )
        receiver = builder.AddSystem(IiwaCommandReceiver(JOINTS, IiwaControlMode.kTorqueOnly))
        builder.Connect(subscriber.get_output_port(), receiver.GetInputPort("lcmt_iiwa_command"))
        builder.Connect(driver.GetOutputPort("position_measured"), receiver.GetInputPort("position_measured"))
        builder.Connect(receiver.GetOutputPort("torque"), driver.GetInputPort("torque"))

        status = builder.AddSystem(IiwaStatusSender(JOINTS))
        for name in ("position_commanded", "position_measured", "velocity_estimated", "torque_external"):
            builder.Connect(driver.GetOutputPort(name), status.GetInputPort(name))
        # The iiwa reports measured and commanded torques with the opposite sign (Drake's BuildIiwaControl does the same).
        for name in ("torque_commanded", "torque_measured"):
            flip = builder.AddSystem(Gain(-1.0, JOINTS))
            builder.Connect(driver.GetOutputPort(name), flip.get_input_port())
            builder.Connect(flip.get_output_port(), status.GetInputPort(name))
        self._clock = builder.AddSystem(_Clock())
        builder.Connect(self._clock.get_output_port(), status.GetInputPort("time_measured"))
        status_publisher = builder.AddSystem(
            LcmPublisherSystem.Make(
                config.status_channel, lcmt_iiwa_status, lcm, publish_period=period, use_cpp_serializer=True
            )
        )
        builder.Connect(status.get_output_port(), status_publisher.get_input_port())

        sensor = builder.AddSystem(
            ForceTorqueMessage(world.plant, world.arm.tool, np.zeros(6) if bias is None else bias, tared)
        )
        builder.Connect(world.sensor.get_output_port(), sensor.wrench_input())
        builder.Connect(world.plant.get_body_poses_output_port(), sensor.body_poses_input())
        self._sensor_message = sensor
        self.wrench_stalled = False  # a sensor that went quiet, for the wrench watchdog
        self.braked = False
        builder.AddSystem(LcmInterfaceSystem(lcm))
        self._diagram = builder.Build()
        self._simulator = Simulator(self._diagram)
        self._screw = scenario.scene.screw_pose
        self.reset()

    @property
    def time(self) -> float:
        return self._simulator.get_context().get_time()

    def place_screw(self, pose: PlanarPose) -> None:
        """Stand the screw at ``pose`` (the arm is left where it is)."""
        self._screw = pose
        world = self._world
        context = world.plant.GetMyMutableContextFromRoot(self._simulator.get_mutable_context())
        world.screw_joint.Unlock(context)
        world.plant.SetPositions(context, world.screw, np.array(pose.as_tuple()))
        world.screw_joint.Lock(context)

    def set_sensor_bias(self, bias_S: np.ndarray) -> None:
        """What the untared sensor adds from now on, in S (N, N m): a bias that moved since the controller's tare."""
        self._sensor_message.set_bias(bias_S)

    def reset(self, q: np.ndarray | None = None) -> None:
        """Time 0, the arm at rest at ``q`` (default: the scenario's home), no command yet."""
        world = self._world
        context = self._simulator.get_mutable_context()
        self._diagram.SetDefaultContext(context)
        context.SetTime(0.0)
        self.wrench_stalled = False
        self.braked = False
        plant_context = world.plant.GetMyMutableContextFromRoot(context)
        world.plant.SetPositions(plant_context, world.arm.arm, np.array(self.scenario.scene.arm_home) if q is None else q)
        world.plant.SetPositions(plant_context, world.screw, np.array(self._screw.as_tuple()))
        world.screw_joint.Lock(plant_context)
        for joint in self._arm_joints():
            joint.Unlock(plant_context)
        self._simulator.Initialize()

    def brake(self) -> None:
        """Stop the arm where it is, as the iiwa's brakes do: its joints locked at rest from now
        on (until :meth:`reset`), whatever is commanded. Status and wrench go on."""
        context = self._world.plant.GetMyMutableContextFromRoot(self._simulator.get_mutable_context())
        for joint in self._arm_joints():
            joint.Lock(context)
        self.braked = True

    def _arm_joints(self) -> list:
        world = self._world
        return [world.plant.GetJointByName(name, world.arm.arm) for name in ARM_JOINTS]

    def step(self) -> None:
        """One driver period: apply the last command received, simulate, publish status and wrench."""
        self._simulator.AdvanceTo(self.time + self.config.status_period)
        if not self.wrench_stalled:
            sensor = self._sensor_message
            message = sensor.get_output_port().Eval(sensor.GetMyContextFromRoot(self._simulator.get_context()))
            self.lcm.Publish(self.config.wrench_channel, message.encode())

    def joint_positions(self) -> np.ndarray:
        world = self._world
        return world.plant.GetPositions(world.plant.GetMyContextFromRoot(self._simulator.get_context()), world.arm.arm)

    def joint_velocities(self) -> np.ndarray:
        world = self._world
        return world.plant.GetVelocities(world.plant.GetMyContextFromRoot(self._simulator.get_context()), world.arm.arm)


def drain(lcm: DrakeLcm) -> None:
    """Handle what waits on ``lcm`` until nothing is left (a memq:// bus delivers only when handled)."""
    while lcm.HandleSubscriptions(0) > 0:
        pass


class _Clock(LeafSystem):
    """The station's time, as the status message's ``time_measured`` (s)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("time", 1, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_time())


class StationBus:
    """A :class:`forcealign.robot.lcm.Bus` for a station in the same process: one
    ``memq://`` bus, and each wait lets one driver period of the station pass. With
    ``stalled`` the station's time still passes but it publishes nothing (a driver that
    went quiet), for the watchdog."""

    url = "memq:// (simulated station)"
    realtime = False

    def __init__(self, station: SimulatedStation):
        self.station = station
        self.lcm = station.lcm
        self.stalled = False
        self._stalled_time = 0.0

    def wait(self, timeout: float) -> None:
        self._drain()  # commands to the station
        if self.stalled:
            self._stalled_time += self.station.config.status_period
        else:
            self.station.step()
        self._drain()  # status and wrench to the robot

    def now(self) -> float:
        return self.station.time + self._stalled_time

    def _drain(self) -> None:
        drain(self.lcm)
