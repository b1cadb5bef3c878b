"""The probe's geometry and motions, written once over the :class:`Robot` primitives.

:class:`SurfaceBelief` is where the controller takes the work surface to be, and what
follows from it: the head top, the seated depth and what counts as engaged. It is a
value of one trial (a touch-off replaces it), never state of the robot.

:class:`Probe` is the half that does not care which robot runs it: the descent's plan,
the settle, the tilt scan and the measurement of a probe record, so the simulation and
the robot run exactly the same motions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.control.record import ProbeResult, in_frame_of
from forcealign.control.robot import Robot
from forcealign.control.search import ForceRegulated, contact_offset
from forcealign.control.trajectory import PoseTrajectory, tip_pose_over
from forcealign.scenario import SCAN_DIRECTIONS, FastenerConfig, PlanarPose, ScanConfig, ScenarioConfig


@dataclass(frozen=True)
class SurfaceBelief:
    """The work surface at ``surface_height`` (m in W) as the controller believes it, with
    the fastener, the engaged window and the surface height of the scenario."""

    surface_height: float
    fastener: FastenerConfig
    engaged_depth_fraction: float
    configured_surface_height: float  # m in W: the scenario's surface, where the models' scans were taken

    @classmethod
    def of(cls, scenario: ScenarioConfig, surface_height: float | None = None) -> SurfaceBelief:
        """The scenario's belief; ``surface_height`` where a touch-off found the surface elsewhere."""
        configured = scenario.scene.surface_height
        height = configured if surface_height is None else surface_height
        return cls(height, scenario.fastener, scenario.probe.engaged_depth_fraction, configured)

    def configured_z(self, z: float) -> float:
        """A height ``z`` (m in W) as it would read over the configured surface: the same
        height above the surface as believed."""
        return z - (self.surface_height - self.configured_surface_height)

    @property
    def head_top(self) -> float:
        return self.surface_height + self.fastener.head_height

    @property
    def seated_tip_z(self) -> float:
        return self.head_top - self.fastener.socket_depth

    def is_engaged(self, tip_z: float) -> bool:
        """The tip is inside the depth window of a seated bit: at least the engaged fraction
        of the socket depth below the head top, and not as deep as a bit beside the head."""
        engaged_below = self.head_top - self.engaged_depth_fraction * self.fastener.socket_depth
        return bool(self._engaged_above() <= tip_z <= engaged_below)

    def landed_beside(self, tip_z: float) -> bool:
        """The bit is deeper than the head allows: it missed the head and rests on the surface."""
        return bool(tip_z < self._engaged_above())

    def _engaged_above(self) -> float:
        # A bit that misses the head and lands on the surface is deeper than seated.
        fastener = self.fastener
        return self.seated_tip_z - 0.5 * (fastener.head_height - fastener.socket_depth)


class Probe:
    """The probe's motions on ``robot`` under ``scenario``'s protocol, with ``belief`` (default:
    the scenario's) for where the surface and the head are."""

    def __init__(self, robot: Robot, scenario: ScenarioConfig, belief: SurfaceBelief | None = None):
        self.robot = robot
        self.scenario = scenario
        self.belief = belief if belief is not None else SurfaceBelief.of(scenario)

    def believing(self, belief: SurfaceBelief) -> Probe:
        """The same motions with another belief (a touch-off's)."""
        return Probe(self.robot, self.scenario, belief)

    @property
    def duration(self) -> float:
        probe = self.scenario.probe
        return probe.descent_duration + probe.settle_duration

    @property
    def contact_duration(self) -> float:
        probe = self.scenario.probe
        return probe.descent_duration * (1.0 - probe.approach_fraction)

    def start(self, trajectory: PoseTrajectory, force_limit: float = math.inf) -> PoseTrajectory:
        """Begin a trial on ``trajectory`` (``Robot.start``), clear of the head as believed."""
        return self.robot.start(trajectory, force_limit, obstacle_top=self.belief.head_top)

    def contact_phase(self, estimate: PlanarPose) -> tuple[RigidTransform, RigidTransform]:
        """Start (at rest at the standoff) and end (overtravel below seated) of the
        slow descent over ``estimate``, which lasts :attr:`contact_duration`."""
        probe = self.scenario.probe
        return (
            tip_pose_over(estimate, self.belief.head_top + probe.standoff),
            tip_pose_over(estimate, self.belief.seated_tip_z - probe.overtravel),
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
        X_start = tip_pose_over(estimate, self.belief.head_top + probe.approach_height)
        return (
            PoseTrajectory(X_start).then_move_to(X_standoff, approach_time).then_move_to(X_end, self.contact_duration)
        )

    def is_engaged(self) -> bool:
        """The tip, where it is now, sits in the socket's engaged window."""
        return self.belief.is_engaged(float(self.robot.tip_pose().translation()[2]))

    def peak_force(self) -> float:
        """Largest |force| on the bit since the trial started."""
        _, wrenches = self.robot.wrench_history(-math.inf)
        return float(np.linalg.norm(wrenches[:, :3], axis=1).max()) if len(wrenches) else 0.0

    def settle(self, deadline: float) -> None:
        """Hold until ``deadline``, or only until the wrench has converged if the
        protocol says so (every force component within settled_band over settled_window)."""
        probe, robot = self.scenario.probe, self.robot
        if not probe.stop_when_settled:
            robot.advance_to(deadline)
            return
        step = robot.sample_period
        check_every = max(probe.settled_window / 4.0, step)
        window_samples = int(round(probe.settled_window / step)) + 1

        def converged() -> bool:
            # The last window_samples samples (the newest may lag the clock by a step).
            _, wrenches = robot.wrench_history(robot.time - (window_samples + 1.5) * step)
            recent = wrenches[-window_samples:, :3]
            return len(recent) == window_samples and bool(np.all(np.ptp(recent, axis=0) < probe.settled_band))

        while robot.time < deadline - 1e-9 and not converged():
            robot.advance_to(min(robot.time + check_every, deadline))

    def scan(self, yaw: float, config: ScanConfig) -> np.ndarray:
        """A tilt scan from rest: tilt about the horizontal axis at yaw + k 60 degrees,
        hold, read where the contact sits, level again, for each k. Returns
        :data:`forcealign.scenario.SCAN_COLUMNS`: the tip height before the scan, then per tilt the contact
        offset from the bit axis in the frame at ``yaw`` and the axial force.

        The tip height is measured from the surface as believed and given at the
        configured surface height (:meth:`SurfaceBelief.configured_z`), so a scan of a
        head on a surface the touch-off found 2 mm off reads as the models' training
        scans, collected on the configured surface, read."""
        robot = self.robot
        X_level = robot.commanded_pose()
        trajectory = PoseTrajectory(X_level, start_time=robot.time)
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
        features = [self.belief.configured_z(float(robot.tip_pose().translation()[2]))]
        robot.follow(ForceRegulated(trajectory, config.axial))
        bit_length = self.scenario.fastener.bit_length
        frame = PlanarPose(theta=yaw)
        for t in read_times:
            robot.advance_to(t)
            wrench = self.reading(config.read_samples)
            features += [*in_frame_of(frame, contact_offset(wrench, bit_length, config.min_contact_force)), wrench[2]]
        robot.advance_to(trajectory.end_time)
        return np.array(features)

    def reading(self, samples: int = 1) -> np.ndarray:
        """The wrench now, or the mean of the last ``samples`` readings."""
        robot = self.robot
        if samples == 1:
            return robot.wrench()
        _, wrenches = robot.wrench_history(robot.time - (samples + 1.5) * robot.sample_period)
        if len(wrenches) < samples:
            raise RuntimeError(f"{samples} readings to average, but only {len(wrenches)} since the motion began")
        return wrenches[-samples:].mean(axis=0)

    def measure(self, result: ProbeResult, since: float = 0.0) -> None:
        """Fill ``result`` from the current state and the wrench recorded from ``since`` on."""
        probe, robot = self.scenario.probe, self.robot
        times, wrenches = robot.wrench_history(since)
        final = self.reading(probe.read_samples)
        force = np.linalg.norm(wrenches[:, :3], axis=1)

        X_WT = robot.tip_pose()
        quaternion = X_WT.rotation().ToQuaternion().wxyz()
        tip_z = X_WT.translation()[2]
        result.wrench = tuple(float(v) for v in final)
        result.q = tuple(float(v) for v in robot.joint_positions())
        x, y, z = (float(v) for v in X_WT.translation())
        result.tip_position = (x, y, z)
        w, qx, qy, qz = (float(v) for v in (quaternion if quaternion[0] >= 0 else -quaternion))
        result.tip_quaternion = (w, qx, qy, qz)
        result.engaged = self.belief.is_engaged(tip_z)
        result.peak_force = float(force.max()) if len(force) else 0.0

        in_contact = np.flatnonzero(force > probe.contact_threshold)
        if len(in_contact):
            result.first_contact_time = float(times[in_contact[0]])
            unsettled = np.flatnonzero(np.linalg.norm(wrenches[:, :3] - final[:3], axis=1) > probe.settle_tolerance)
            settled_at = times[unsettled[-1] + 1] if len(unsettled) and unsettled[-1] + 1 < len(times) else times[0]
            result.settle_time = float(max(settled_at - result.first_contact_time, 0.0))

        stride = max(1, int(round(1.0 / (probe.series_rate * robot.sample_period))))
        result.series_time = [float(t) for t in times[::stride]]
        result.series_wrench = [[float(v) for v in row] for row in wrenches[::stride]]
