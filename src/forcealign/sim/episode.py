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
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator

from forcealign.control.ik import IkFailure, solve_tip_pose
from forcealign.control.trajectory import PoseTrajectory
from forcealign.scenario import PlanarPose, ScenarioConfig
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

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        return asdict(self)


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

    def plan(self, estimate: PlanarPose) -> PoseTrajectory:
        """Fast to a standoff over the head, then slowly through the contact.

        The impact impulse of a stiff contact scales with the approach speed
        (about m_eff v / time_step), so the slow phase is what keeps the peak
        force under the paper's 40 N.
        """
        probe = self.scenario.probe
        approach_time = probe.approach_fraction * probe.descent_duration
        return (
            PoseTrajectory(tip_pose_over(estimate, self.head_top + probe.approach_height))
            .then_move_to(tip_pose_over(estimate, self.head_top + probe.standoff), approach_time)
            .then_move_to(
                tip_pose_over(estimate, self.seated_tip_z - probe.overtravel), probe.descent_duration - approach_time
            )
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
        )
        try:
            self._reset(true_pose, self.plan(estimate))
            visualizer = self.scene.meshcat_visualizer
            if visualizer is not None:
                visualizer.StartRecording(set_transforms_while_recording=False)
            self._simulator.AdvanceTo(self.duration)
            if visualizer is not None:
                visualizer.StopRecording()
                visualizer.PublishRecording()
            self._measure(result)
        except (RuntimeError, IkFailure) as exc:
            result.status, result.error = "failed", f"{type(exc).__name__}: {exc}".splitlines()[0][:500]
        result.sim_time = self._simulator.get_context().get_time()
        result.compute_time = time.perf_counter() - start
        return result

    def _reset(self, true_pose: PlanarPose, trajectory: PoseTrajectory) -> None:
        scene = self.scene
        q0 = solve_tip_pose(
            scene.control_plant,
            scene.control_arm.tip_frame,
            trajectory.pose(0.0),
            np.array(self.scenario.scene.arm_home),
        )
        context = self._simulator.get_mutable_context()
        scene.diagram.SetDefaultContext(context)
        context.SetTime(0.0)
        plant_context = scene.plant.GetMyMutableContextFromRoot(context)
        scene.plant.SetPositions(plant_context, scene.arm.arm, q0)
        scene.plant.SetPositions(plant_context, scene.screw, np.array(true_pose.as_tuple()))
        scene.screw_joint.Lock(plant_context)
        scene.accommodation.reset(scene.accommodation.GetMyMutableContextFromRoot(context), trajectory)
        scene.wrench_log.FindMutableLog(context).Clear()
        self._simulator.Initialize()

    def _measure(self, result: ProbeResult) -> None:
        scene, probe = self.scene, self.scenario.probe
        context = self._simulator.get_context()
        plant_context = scene.plant.GetMyContextFromRoot(context)
        log = scene.wrench_log.FindLog(context)
        times, wrenches = log.sample_times(), log.data().T
        final = scene.sensor.get_output_port().Eval(scene.sensor.GetMyContextFromRoot(context))
        force = np.linalg.norm(wrenches[:, :3], axis=1)

        X_WT = scene.arm.tip_frame.CalcPoseInWorld(plant_context)
        quaternion = X_WT.rotation().ToQuaternion().wxyz()
        tip_z = X_WT.translation()[2]
        result.wrench = tuple(float(v) for v in final)
        result.q = tuple(float(v) for v in scene.plant.GetPositions(plant_context, scene.arm.arm))
        result.tip_position = tuple(float(v) for v in X_WT.translation())
        result.tip_quaternion = tuple(float(v) for v in (quaternion if quaternion[0] >= 0 else -quaternion))
        result.engaged = bool(self._engaged_above <= tip_z <= self._engaged_below)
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
