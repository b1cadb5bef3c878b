"""One probe episode: config in, sample record out.

The bit starts directly above the *estimated* screw pose (true pose plus the
misalignment), descends under accommodation control to just below the seated
depth over the estimate, and waits for the wrench to settle (paper II-B: 4 s
descent, 2 s settle). :class:`ProbeResult` is engine-neutral: a second physics
engine or a real robot only has to fill the same record.

Frames: W is the world (arm base at the origin, z up). The misalignment is the
pose estimate's error in W: estimate = true + (dx, dy, dtheta). The socket tip
frame T has z along the bit, pointing down, and yaw equal to the estimate's.
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from forcealign.control.ik import IkFailure, joint_velocity_for_tip, solve_tip_pose
from forcealign.control.search import ForceRegulated, contact_offset
from forcealign.control.trajectory import PoseTrajectory
from forcealign.scenario import SCAN_DIRECTIONS, SCAN_WIDTH, PlanarPose, ScanConfig, ScenarioConfig
from forcealign.sim.scene import ProbeScene, build_probe_scene

NAN6 = (math.nan,) * 6


@dataclass(frozen=True)
class ProbeRequest:
    misalignment: PlanarPose
    screw_pose: PlanarPose | None = None  # None: the scenario's screw pose


@dataclass
class ProbeResult:
    """What one probe records. Wrenches are F_So_W: contact on the bit, about the
    sensor origin So, in W, ordered (fx, fy, fz, tx, ty, tz) in N and N m."""

    status: str  # "ok" or "failed"
    error: str
    screw_pose: tuple[float, float, float]
    estimated_pose: tuple[float, float, float]
    misalignment: tuple[float, float, float]
    # The misalignment in the estimate's frame E (x along the estimate's flats): the
    # frame the bit, and so a scan, sees the head in.
    misalignment_E: tuple[float, float, float] = (math.nan,) * 3
    wrench: tuple[float, ...] = NAN6
    q: tuple[float, ...] = (math.nan,) * 7
    tip_position: tuple[float, float, float] = (math.nan,) * 3
    tip_quaternion: tuple[float, float, float, float] = (math.nan,) * 4  # wxyz, w >= 0
    engaged: bool = False
    peak_force: float = math.nan
    first_contact_time: float = math.nan
    settle_time: float = math.nan  # s from first contact until |F - F_final| stays in tolerance
    sim_time: float = 0.0
    compute_time: float = 0.0
    series_time: list[float] = field(default_factory=list)
    series_wrench: list[list[float]] = field(default_factory=list)
    # tip z, then per tilt (cop_x, cop_y, fz) in E; NaN where not scanned (probe.scan null)
    scan: tuple[float, ...] = (math.nan,) * SCAN_WIDTH

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        return asdict(self)


def describe_failure(exc: BaseException) -> str:
    """The first line of a simulation failure, short enough for a record."""
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:500]


def in_frame_of(pose: PlanarPose, vector_W: np.ndarray) -> np.ndarray:
    """A planar vector of W re-expressed in the frame of ``pose`` (rotated by -theta)."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return np.array([c * vector_W[0] + s * vector_W[1], -s * vector_W[0] + c * vector_W[1]])


def tip_pose_over(pose: PlanarPose, z: float) -> RigidTransform:
    """Socket tip at height z over a planar pose, bit pointing down, flats at pose.theta."""
    R = RotationMatrix.MakeZRotation(pose.theta).multiply(RotationMatrix.MakeXRotation(math.pi))
    return RigidTransform(R, [pose.x, pose.y, z])


class ProbeSimulator:
    """Builds the probe diagram once; each :meth:`run` resets the context and simulates."""

    def __init__(self, scenario: ScenarioConfig, meshcat: Meshcat | None = None):
        self.scenario = scenario
        self.scene: ProbeScene = build_probe_scene(scenario, meshcat)
        self._simulator = Simulator(self.scene.diagram)
        fastener, surface = scenario.fastener, scenario.scene.surface_height
        self.head_top = surface + fastener.head_height
        self.seated_tip_z = self.head_top - fastener.socket_depth
        self._engaged_below = self.head_top - scenario.probe.engaged_depth_fraction * fastener.socket_depth
        # A bit that misses the head and lands on the surface is deeper than seated.
        self._engaged_above = self.seated_tip_z - 0.5 * (fastener.head_height - fastener.socket_depth)

    @property
    def duration(self) -> float:
        probe = self.scenario.probe
        return probe.descent_duration + probe.settle_duration

    @property
    def contact_duration(self) -> float:
        probe = self.scenario.probe
        return probe.descent_duration * (1.0 - probe.approach_fraction)

    def contact_phase(self, estimate: PlanarPose) -> tuple[RigidTransform, RigidTransform]:
        """Start (at rest at the standoff) and end (overtravel below seated) of the
        slow descent over ``estimate``, which lasts :attr:`contact_duration`."""
        probe = self.scenario.probe
        return (
            tip_pose_over(estimate, self.head_top + probe.standoff),
            tip_pose_over(estimate, self.seated_tip_z - probe.overtravel),
        )

    def plan(self, estimate: PlanarPose) -> PoseTrajectory:
        """Fast to a standoff over the head, then slowly through the contact.

        The impact impulse of a stiff contact scales with the approach speed
        (about m_eff v / time_step), so the slow phase is what keeps the peak
        force under the paper's 40 N. With approach_fraction 0 the bit starts at
        the standoff: the contact phase, which alone shapes the settled wrench, is
        unchanged and the free-space approach costs nothing.
        """
        probe = self.scenario.probe
        X_standoff, X_end = self.contact_phase(estimate)
        approach_time = probe.descent_duration - self.contact_duration
        if approach_time == 0.0:
            return PoseTrajectory(X_standoff).then_move_to(X_end, self.contact_duration)
        X_start = tip_pose_over(estimate, self.head_top + probe.approach_height)
        return (
            PoseTrajectory(X_start).then_move_to(X_standoff, approach_time).then_move_to(X_end, self.contact_duration)
        )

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
            misalignment_E=(
                *(float(v) for v in in_frame_of(estimate, np.array(request.misalignment.as_tuple()[:2]))),
                request.misalignment.theta,
            ),
        )
        try:
            self.reset(true_pose, self.plan(estimate))
            with self.recording():
                self.advance_to(self.scenario.probe.descent_duration)
                self.settle(self.duration)
                self.measure(result)
                if self.scenario.probe.scan is not None:
                    result.scan = tuple(float(v) for v in self.scan(estimate.theta, self.scenario.probe.scan))
        except (RuntimeError, IkFailure) as exc:
            result.status, result.error = "failed", describe_failure(exc)
        result.sim_time = self.time
        result.compute_time = time.perf_counter() - start
        return result

    # The pieces below are the episode's building blocks, shared with the fastening loop.

    @property
    def time(self) -> float:
        return self._simulator.get_context().get_time()

    @property
    def context(self):
        """The diagram's root context, as the last episode left it."""
        return self._simulator.get_context()

    @property
    def accommodation_context(self):
        return self.scene.accommodation.GetMyMutableContextFromRoot(self._simulator.get_mutable_context())

    @contextmanager
    def recording(self):
        """Record what runs inside into the Meshcat animation, if there is a Meshcat."""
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

    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        """Simulate to ``t``; with ``poll_period``, stop early (returning False) once the
        accommodation controller's force limit has latched an abort."""
        if poll_period is None:
            self._simulator.AdvanceTo(t)
            return True
        accommodation, context = self.scene.accommodation, self.accommodation_context
        while self.time < t - 1e-9:
            self._simulator.AdvanceTo(min(self.time + poll_period, t))
            if accommodation.aborted(context):
                return False
        return True

    def wrench(self) -> np.ndarray:
        """F_So_W now: what the wrist sensor reads."""
        sensor = self.scene.sensor
        return sensor.get_output_port().Eval(sensor.GetMyContextFromRoot(self._simulator.get_context())).copy()

    def tip_pose(self) -> RigidTransform:
        """X_WT now, from the arm's joint angles."""
        plant = self.scene.plant
        return self.scene.arm.tip_frame.CalcPoseInWorld(plant.GetMyContextFromRoot(self._simulator.get_context()))

    def is_engaged(self, tip_z: float) -> bool:
        return bool(self._engaged_above <= tip_z <= self._engaged_below)

    def landed_beside(self, tip_z: float) -> bool:
        """The bit is deeper than the head allows: it missed the head and rests on the surface."""
        return bool(tip_z < self._engaged_above)

    def peak_force(self) -> float:
        """Largest |force| on the bit since the last reset."""
        data = self.scene.wrench_log.FindLog(self._simulator.get_context()).data()
        return float(np.linalg.norm(data[:3], axis=0).max()) if data.shape[1] else 0.0

    def scan(self, yaw: float, config: ScanConfig) -> np.ndarray:
        """A tilt scan from rest: tilt about the horizontal axis at yaw + k 60 degrees,
        hold, read where the contact sits, level again, for each k. Returns
        :data:`forcealign.scenario.SCAN_COLUMNS`: the tip height before the scan, then per tilt the contact
        offset from the bit axis in the frame at ``yaw`` and the axial force."""
        accommodation, context = self.scene.accommodation, self.accommodation_context
        X_level = accommodation.commanded_pose(context)
        trajectory = PoseTrajectory(X_level, start_time=self.time)
        read_times = []
        for k in range(SCAN_DIRECTIONS):
            angle = yaw + k * math.pi / 3.0
            axis = np.array([math.cos(angle), math.sin(angle), 0.0])
            X_tilted = RigidTransform(
                RotationMatrix(AngleAxis(config.tilt, axis)).multiply(X_level.rotation()), X_level.translation()
            )
            trajectory.then_move_to(X_tilted, config.move_duration).then_hold(config.hold_duration)
            read_times.append(trajectory.end_time)
            trajectory.then_move_to(X_level, config.move_duration)
        features = [self.tip_pose().translation()[2]]
        accommodation.set_trajectory(context, ForceRegulated(trajectory, config.axial))
        bit_length = self.scenario.fastener.bit_length
        frame = PlanarPose(theta=yaw)
        for t in read_times:
            self._simulator.AdvanceTo(t)
            wrench = self.wrench()
            features += [*in_frame_of(frame, contact_offset(wrench, bit_length, config.min_contact_force)), wrench[2]]
        self._simulator.AdvanceTo(trajectory.end_time)
        return np.array(features)

    def settle(self, deadline: float) -> None:
        """Hold until ``deadline``, or only until the wrench has converged if the
        protocol says so (every force component within settled_band over settled_window)."""
        probe = self.scenario.probe
        if not probe.stop_when_settled:
            self._simulator.AdvanceTo(deadline)
            return
        step = self.scenario.simulation.time_step
        check_every = max(probe.settled_window / 4.0, step)
        window_samples = int(round(probe.settled_window / step)) + 1
        log = self.scene.wrench_log.FindLog(self._simulator.get_context())

        def converged() -> bool:
            recent = log.data()[:3, -window_samples:]
            return recent.shape[1] == window_samples and bool(np.all(np.ptp(recent, axis=1) < probe.settled_band))

        while self.time < deadline - 1e-9 and not converged():
            self._simulator.AdvanceTo(min(self.time + check_every, deadline))

    def pickup_time(self, trajectory: PoseTrajectory) -> float:
        """Where an episode picks the reference up: its start, or with
        ``probe.pickup_clearance`` the last step before the reference tip falls to that
        height over the head. No part of the bit can touch anything above the head top,
        so until then the arm only tracks the reference in free space, a state
        :meth:`reset` sets directly instead of simulating."""
        clearance = self.scenario.probe.pickup_clearance
        if clearance is None:
            return trajectory.start_time
        step = self.scenario.simulation.time_step
        return step * math.floor(trajectory.time_at_height(self.head_top + clearance) / step + 1e-9)

    def reset(self, true_pose: PlanarPose, trajectory: PoseTrajectory, force_limit: float = math.inf) -> None:
        """Screw at ``true_pose``; the arm on the reference at :meth:`pickup_time`, moving
        with it (at rest where the reference is)."""
        scene = self.scene
        context = self._simulator.get_mutable_context()
        # First, so that an episode that fails to start reports no force from the last one.
        scene.wrench_log.FindMutableLog(context).Clear()
        t0 = self.pickup_time(trajectory)
        tip_frame = scene.control_arm.tip_frame
        q0 = solve_tip_pose(scene.control_plant, tip_frame, trajectory.pose(t0), np.array(self.scenario.scene.arm_home))
        v0 = joint_velocity_for_tip(scene.control_plant, tip_frame, q0, trajectory.velocity(t0))
        scene.diagram.SetDefaultContext(context)
        context.SetTime(t0)
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        scene.plant.SetPositions(plant_context, scene.arm.arm, q0)
        scene.plant.SetVelocities(plant_context, scene.arm.arm, v0)
        scene.plant.SetPositions(plant_context, scene.screw, np.array(true_pose.as_tuple()))
        scene.screw_joint.Lock(plant_context)
        scene.accommodation.reset(self.accommodation_context, trajectory, force_limit)
        self._simulator.Initialize()

    def measure(self, result: ProbeResult, since: float = 0.0) -> None:
        """Fill ``result`` from the current state and the wrench logged from ``since`` on."""
        scene, probe = self.scene, self.scenario.probe
        context = self._simulator.get_context()
        plant_context = scene.plant.GetMyContextFromRoot(context)
        log = scene.wrench_log.FindLog(context)
        keep = log.sample_times() >= since - 1e-9
        times, wrenches = log.sample_times()[keep], log.data().T[keep]
        final = self.wrench()
        force = np.linalg.norm(wrenches[:, :3], axis=1)

        X_WT = self.tip_pose()
        quaternion = X_WT.rotation().ToQuaternion().wxyz()
        tip_z = X_WT.translation()[2]
        result.wrench = tuple(float(v) for v in final)
        result.q = tuple(float(v) for v in scene.plant.GetPositions(plant_context, scene.arm.arm))
        result.tip_position = tuple(float(v) for v in X_WT.translation())
        result.tip_quaternion = tuple(float(v) for v in (quaternion if quaternion[0] >= 0 else -quaternion))
        result.engaged = self.is_engaged(tip_z)
        result.peak_force = float(force.max()) if len(force) else 0.0

        in_contact = np.flatnonzero(force > probe.contact_threshold)
        if len(in_contact):
            result.first_contact_time = float(times[in_contact[0]])
            unsettled = np.flatnonzero(np.linalg.norm(wrenches[:, :3] - final[:3], axis=1) > probe.settle_tolerance)
            settled_at = times[unsettled[-1] + 1] if len(unsettled) and unsettled[-1] + 1 < len(times) else times[0]
            result.settle_time = float(max(settled_at - result.first_contact_time, 0.0))

        stride = max(1, int(round(1.0 / (probe.series_rate * self.scenario.simulation.time_step))))
        result.series_time = [float(t) for t in times[::stride]]
        result.series_wrench = [[float(v) for v in row] for row in wrenches[::stride]]
