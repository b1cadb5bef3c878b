"""One probe episode in simulation: config in, sample record out.

The bit starts directly above the *estimated* screw pose (true pose plus the
misalignment), descends under accommodation control to just below the seated
depth over the estimate, and waits for the wrench to settle (paper II-B: 4 s
descent, 2 s settle). :class:`SimulatedRobot` is the simulated
:class:`forcealign.control.robot.Robot` in any engine: the episode, the cell a trial
runs in and the reset are here once, the motions are the engine-neutral
:class:`forcealign.control.probe.Probe`, and the record
(:class:`forcealign.control.record.ProbeResult`) is what every engine and a real robot
fill. :class:`ProbeSimulator` is the Drake engine; MuJoCo's is
``forcealign.sim.mujoco_robot`` (``forcealign.sim.engines`` picks by name).

Frames: W is the world (arm base at the origin, z up). The misalignment is the
pose estimate's error in W: estimate = true + (dx, dy, dtheta). The socket tip
frame T has z along the bit, pointing down, and yaw equal to the estimate's.
"""

from __future__ import annotations

import math
import time
from abc import abstractmethod
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Context

from forcealign.control.ik import IkFailure, joint_velocity_for_tip, solve_tip_pose
from forcealign.control.probe import Probe
from forcealign.control.record import ProbeResult, describe_failure, in_frame_of
from forcealign.control.robot import Robot
from forcealign.control.trajectory import PoseTrajectory, Reference
from forcealign.geometry.hexagon import circumradius
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.sim.scene import ProbeScene, build_probe_scene
from forcealign.sim.world import ARM_LINKS, SensorModel, WorldDraw, draw_world, nominal_world


@dataclass(frozen=True)
class ProbeRequest:
    misalignment: PlanarPose
    screw_pose: PlanarPose | None = None  # None: the scenario's screw pose


class SimulatedRobot(Robot):
    """A simulated arm, in any engine: the probe episode (:meth:`run`), the cell a trial
    runs in and the reset that places the arm on its reference. The controller's laws are
    the same in every engine (``forcealign.control.laws``: Drake's systems call them, the
    MuJoCo arms call them in batches); an engine supplies the world they act on (how the
    arm is placed, how time advances, where the joints and the tip are) and holds the
    controller's and the sensor's state."""

    def __init__(self, scenario: ScenarioConfig, tareable: bool = False):
        self.scenario = scenario
        self._tareable = tareable  # the sensor read through its model, so that tare() can zero it
        self.probe = Probe(self, scenario)  # a probe episode's motions, with the scenario's belief
        # A single probe (simulate, sweep) runs in cell 0; a collection or an evaluation picks each one's cell.
        self._world = draw_world(scenario, 0)
        self._episodes = 0
        self._screw_pose = scenario.scene.screw_pose
        self._ik: tuple[MultibodyPlant, Context] | None = None  # a context of the control plant for a reset's kinematics

    # What an engine supplies.

    @abstractmethod
    def _rebuild(self, world: WorldDraw) -> None:
        """Build the engine's cell (and the controller's diagram) for ``world``'s physics."""

    @property
    @abstractmethod
    def control_plant(self) -> MultibodyPlant:
        """The controller's Drake model of the arm and tool, for the inverse kinematics of a reset."""

    @property
    @abstractmethod
    def tip_frame(self) -> Frame:
        """The task frame T in :attr:`control_plant`."""

    @property
    @abstractmethod
    def reads_sensor_model(self) -> bool:
        """The controller reads the sensor through its model (``SensorModel``, ``SensorLaw``)."""

    @abstractmethod
    def _sensor_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The sensor model's (drift_S, tare_S) now."""

    @abstractmethod
    def _start_sensor(self, bias_S: tuple[float, ...], seed: int, episode: int, carried: tuple[np.ndarray, np.ndarray] | None) -> None:
        """The sensor model's draw for this episode, and the drift and tare carried from the last."""

    @abstractmethod
    def _zero_sensor(self, reading_W: np.ndarray) -> None:
        """Zero the sensor model on ``reading_W`` (F_So_W, what it read at rest in free space)."""

    @abstractmethod
    def _reset_command(self, trajectory: PoseTrajectory, force_limit: float) -> None:
        """The accommodation controller on ``trajectory`` from now, moving with it."""

    @abstractmethod
    def _place(self, t0: float, q0: np.ndarray, v0: np.ndarray, true_pose: PlanarPose) -> None:
        """Reset the world to time ``t0``: the arm at (q0, v0), the screw at ``true_pose``,
        the drawn cell's link masses; the controller's and the sensor model's state at their defaults."""

    @abstractmethod
    def _initialize(self) -> None:
        """Start the episode from the state :meth:`reset` has set."""

    @abstractmethod
    def _clear_log(self) -> None:
        """Forget the wrench history."""

    def use_world(self, world: WorldDraw) -> None:
        """The cell the next episodes run in (``forcealign.sim.world.draw_world``); the
        cell is rebuilt only when its physics differ, the rest is set at each reset."""
        if world.build_key != self._world.build_key:
            self._rebuild(world)
        self._world = world
        self._episodes = 0

    def run(self, request: ProbeRequest) -> ProbeResult:
        start = time.perf_counter()
        true_pose = request.screw_pose or self.scenario.scene.screw_pose
        estimate = true_pose + request.misalignment
        result = ProbeResult(
            status="ok",
            error="",
            screw_pose=true_pose.as_tuple(),
            estimated_pose=estimate.as_tuple(),
            misalignment=request.misalignment.as_tuple(),
            misalignment_E=(*_planar(in_frame_of(estimate, np.array(request.misalignment.as_tuple()[:2]))), request.misalignment.theta),
        )
        probe = self.probe
        try:
            self.reset(true_pose, probe.plan(estimate), carry_sensor=False)
            with self.recording():
                self.advance_to(self.scenario.probe.descent_duration)
                probe.settle(probe.duration)
                probe.measure(result)
                if self.scenario.probe.scan is not None:
                    result.scan = tuple(float(v) for v in probe.scan(estimate.theta, self.scenario.probe.scan))
        except (RuntimeError, IkFailure) as exc:
            result.status, result.error = "failed", describe_failure(exc)
        result.sim_time = self.time
        result.compute_time = time.perf_counter() - start
        return result

    # The Robot primitives (forcealign.control.robot.Robot) that every engine shares.

    @property
    def sample_period(self) -> float:
        return self.scenario.simulation.time_step

    def place_screw(self, pose: PlanarPose) -> None:
        """Where the next :meth:`start` stands the screw (the world, not the controller, knows this)."""
        self._screw_pose = pose

    def start(self, trajectory: PoseTrajectory, force_limit: float = math.inf, obstacle_top: float = -math.inf) -> PoseTrajectory:
        # The simulation needs no move to the start: the reset places the arm on the reference.
        self.reset(self._screw_pose, trajectory, force_limit, believed_head_top=obstacle_top if math.isfinite(obstacle_top) else None)
        return trajectory

    def tare(self, since: float, until: float) -> None:
        if not self.reads_sensor_model:
            raise RuntimeError("this simulation reads an ideal sensor that cannot be tared: build it with tareable=True")
        wrenches = self.readings_between(since, until)
        if not len(wrenches):
            raise RuntimeError(f"no readings from {since:.3f} s to {until:.3f} s to tare the sensor on")
        self._zero_sensor(wrenches.mean(axis=0))

    def pickup_time(self, trajectory: PoseTrajectory, screw_pose: PlanarPose, believed_head_top: float) -> float:
        """Where an episode picks the reference up: its start, or with
        ``probe.pickup_clearance`` the last step before the reference tip falls to that
        height over the head (the one standing at ``screw_pose``). No part of the bit can
        touch anything above the head top, so until then the arm only tracks the reference
        in free space, a state :meth:`reset` sets directly instead of simulating."""
        clearance = self.scenario.probe.pickup_clearance
        if clearance is None:
            return trajectory.start_time
        # Free space is judged against the real head (the drawn cell's), not the believed one.
        world = self._world.scenario
        real_head_top = world.scene.surface_height + world.fastener.head_height
        p_start = trajectory.pose(trajectory.start_time).translation()
        reach = circumradius(world.fastener.head_across_flats) + circumradius(world.fastener.socket_across_flats) + world.fastener.socket_wall_thickness
        over_head = math.hypot(p_start[0] - screw_pose.x, p_start[1] - screw_pose.y) < reach
        if over_head and p_start[2] <= real_head_top:
            raise RuntimeError(
                f"the reference starts at or below the real head top ({real_head_top:.4f} m): the surface is "
                f"{(real_head_top - believed_head_top) * 1e3:+.1f} mm off the believed one, more than the standoff"
            )
        p_end = trajectory.pose(trajectory.end_time).translation()
        # A reference that never comes down to there (a hold in free space, to read the
        # sensor) has nothing to skip to: it is simulated whole.
        if p_start[2] <= real_head_top + clearance or p_end[2] > real_head_top + clearance:
            return trajectory.start_time
        step = self.scenario.simulation.time_step
        return step * math.floor(trajectory.time_at_height(real_head_top + clearance) / step + 1e-9)

    def reset(
        self,
        true_pose: PlanarPose,
        trajectory: PoseTrajectory,
        force_limit: float = math.inf,
        believed_head_top: float | None = None,
        carry_sensor: bool = True,
    ) -> None:
        """Screw at ``true_pose``; the arm on the reference at :meth:`pickup_time`, moving
        with it (at rest where the reference is). ``believed_head_top``: where the
        controller takes the head top to be (default: the scenario's), for the error of a
        reference that starts inside the real head. ``carry_sensor``: the sensor keeps its
        drift and tare from the last episode (the descents of one trial); a probe of its
        own (:meth:`run`: a sweep point, a collected row) starts from the cell's draw."""
        # First, so that an episode that fails to start reports no force from the last one.
        self._clear_log()
        carried = self._sensor_state() if self.reads_sensor_model and self._episodes and carry_sensor else None
        t0 = self.pickup_time(trajectory, true_pose, self.probe.belief.head_top if believed_head_top is None else believed_head_top)
        plant, tip_frame = self.control_plant, self.tip_frame
        if self._ik is None or self._ik[0] is not plant:
            self._ik = (plant, plant.CreateDefaultContext())
        context = self._ik[1]
        q0 = solve_tip_pose(plant, tip_frame, trajectory.pose(t0), np.array(self.scenario.scene.arm_home), context=context)
        v0 = joint_velocity_for_tip(plant, tip_frame, q0, trajectory.velocity(t0), context=context)
        self._place(t0, q0, v0, true_pose)
        if self.reads_sensor_model:
            self._episodes += 1
            world = self._world
            self._start_sensor(world.sensor_bias, world.noise_seed, self._episodes, carried)
        self._reset_command(trajectory, force_limit)
        self._initialize()


class ProbeSimulator(SimulatedRobot):
    """The Drake simulation: one diagram of the plant, the sensor and the controller,
    built once; each :meth:`run` resets the context and simulates."""

    def __init__(self, scenario: ScenarioConfig, meshcat: Meshcat | None = None, tareable: bool = False):
        super().__init__(scenario, tareable)
        self._meshcat = meshcat
        self.scene: ProbeScene = build_probe_scene(scenario, meshcat, self._world, tareable)
        self._simulator = Simulator(self.scene.diagram)
        self._link_masses = [self.scene.plant.GetBodyByName(name).default_mass() for name in ARM_LINKS]

    def _rebuild(self, world: WorldDraw) -> None:
        self.scene = build_probe_scene(self.scenario, self._meshcat, world, self._tareable)
        self._simulator = Simulator(self.scene.diagram)

    def _root(self) -> Context:
        return self._simulator.get_mutable_context()

    # The controller and the sensor's model: Drake systems in the scene's diagram.

    @property
    def control_plant(self) -> MultibodyPlant:
        return self.scene.control_plant

    @property
    def tip_frame(self) -> Frame:
        return self.scene.control_arm.tip_frame

    @property
    def reads_sensor_model(self) -> bool:
        return isinstance(self.scene.reading, SensorModel)

    @property
    def accommodation_context(self) -> Context:
        return self.scene.accommodation.GetMyMutableContextFromRoot(self._root())

    def _sensor_context(self) -> Context:
        return self.scene.reading.GetMyMutableContextFromRoot(self._root())

    def _sensor_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._sensor_model.state(self._sensor_context())

    def _start_sensor(self, bias_S: tuple[float, ...], seed: int, episode: int, carried: tuple[np.ndarray, np.ndarray] | None) -> None:
        context = self._sensor_context()
        self._sensor_model.set_episode(context, bias_S, seed, episode)
        if carried is not None:
            self._sensor_model.restore(context, carried)

    @property
    def _sensor_model(self) -> SensorModel:
        reading = self.scene.reading
        assert isinstance(reading, SensorModel)
        return reading

    def _reset_command(self, trajectory: PoseTrajectory, force_limit: float) -> None:
        self.scene.accommodation.reset(self.accommodation_context, trajectory, force_limit)

    def follow(self, reference: Reference) -> None:
        self.scene.accommodation.set_trajectory(self.accommodation_context, reference)

    def commanded_pose(self) -> RigidTransform:
        return self.scene.accommodation.commanded_pose(self.accommodation_context)

    def aborted(self) -> bool:
        return self.scene.accommodation.aborted(self.accommodation_context)

    def wrench(self) -> np.ndarray:
        reading = self.scene.reading
        return reading.get_output_port().Eval(reading.GetMyContextFromRoot(self._root())).copy()

    def _zero_sensor(self, reading_W: np.ndarray) -> None:
        self._sensor_model.tare(self._sensor_context(), reading_W)

    @property
    def time(self) -> float:
        return self._simulator.get_context().get_time()

    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        if poll_period is None:
            self._simulator.AdvanceTo(t)
            return True
        while self.time < t - 1e-9:
            self._simulator.AdvanceTo(min(self.time + poll_period, t))
            if self.aborted():
                return False
        return True

    def tip_pose(self) -> RigidTransform:
        plant = self.scene.plant
        return self.scene.arm.tip_frame.CalcPoseInWorld(plant.GetMyContextFromRoot(self._simulator.get_context()))

    def joint_positions(self) -> np.ndarray:
        plant = self.scene.plant
        return plant.GetPositions(plant.GetMyContextFromRoot(self._simulator.get_context()), self.scene.arm.arm)

    def wrench_history(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        log = self.scene.wrench_log.FindLog(self._simulator.get_context())
        times = log.sample_times()
        keep = times >= since - 1e-9
        return times[keep], log.data().T[keep]

    @contextmanager
    def recording(self):
        visualizer = self.scene.meshcat_visualizer
        if visualizer is None:
            yield
            return
        visualizer.StartRecording(set_transforms_while_recording=False)
        try:
            yield
        finally:
            visualizer.StopRecording()
            visualizer.PublishRecording()

    @property
    def context(self):
        """The diagram's root context, as the last episode left it."""
        return self._simulator.get_context()

    def _clear_log(self) -> None:
        self.scene.wrench_log.FindMutableLog(self._simulator.get_mutable_context()).Clear()

    def _place(self, t0: float, q0: np.ndarray, v0: np.ndarray, true_pose: PlanarPose) -> None:
        scene = self.scene
        context = self._simulator.get_mutable_context()
        scene.diagram.SetDefaultContext(context)
        context.SetTime(t0)
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        scene.plant.SetPositions(plant_context, scene.arm.arm, q0)
        scene.plant.SetVelocities(plant_context, scene.arm.arm, v0)
        scene.plant.SetPositions(plant_context, scene.screw, np.array(true_pose.as_tuple()))
        scene.screw_joint.Lock(plant_context)
        world = self._world
        if world.link_mass_scale != nominal_world(self.scenario).link_mass_scale:
            for name, mass, scale in zip(ARM_LINKS, self._link_masses, world.link_mass_scale):
                scene.plant.GetBodyByName(name).SetMass(plant_context, mass * scale)

    def _initialize(self) -> None:
        self._simulator.Initialize()


def _planar(vector: np.ndarray) -> tuple[float, float]:
    return float(vector[0]), float(vector[1])
