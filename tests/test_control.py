"""Controller pieces in isolation: accommodation law, rotation error, IK, trajectory."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from forcealign.control.accommodation import AccommodationController
from forcealign.control.ik import IkFailure, joint_velocity_for_tip, solve_tip_pose
from forcealign.control.trajectory import PoseTrajectory, minimum_jerk, rotation_error, tip_pose_over
from forcealign.models.arm import build_control_plant
from forcealign.scenario import PlanarPose, ScenarioConfig

PERIOD = 0.001


def _run_accommodation(force: float, gain: float, trajectory: PoseTrajectory, until: float) -> RigidTransform:
    builder = DiagramBuilder()
    controller = builder.AddSystem(AccommodationController(PERIOD, gain))
    source = builder.AddSystem(ConstantVectorSource([0.0, 0.0, force, 0.0, 0.0, 0.0]))
    builder.Connect(source.get_output_port(), controller.wrench_input())
    diagram = builder.Build()
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    controller.reset(controller.GetMyMutableContextFromRoot(context), trajectory)
    simulator.AdvanceTo(until)
    return controller.GetOutputPort("X_WC").Eval(controller.GetMyContextFromRoot(context))


def _descent() -> PoseTrajectory:
    return PoseTrajectory(RigidTransform([0.5, 0.0, 0.1])).then_move_to(
        RigidTransform(RotationMatrix.MakeZRotation(0.3), [0.5, 0.0, 0.0]), 1.0
    )


def test_free_motion_tracks_the_reference_exactly():
    X = _run_accommodation(0.0, 0.15, _descent(), 1.2)
    assert np.allclose(X.translation(), [0.5, 0.0, 0.0], atol=1e-9)
    assert np.allclose(X.rotation().matrix(), RotationMatrix.MakeZRotation(0.3).matrix(), atol=1e-9)


@pytest.mark.parametrize("force", [2.0, 10.0])
def test_contact_force_scales_progress_by_exp_minus_gain_force(force):
    gain = 0.15
    X = _run_accommodation(force, gain, _descent(), 1.2)
    progress = (0.1 - X.translation()[2]) / 0.1
    assert progress == pytest.approx(math.exp(-gain * force), rel=1e-6)
    angle = RotationMatrix(X.rotation()).ToAngleAxis().angle()
    assert angle == pytest.approx(0.3 * math.exp(-gain * force), rel=1e-6)


def test_rotation_error_is_correct_near_180_degrees():
    R = RotationMatrix.MakeZRotation(math.radians(179.0))
    error = rotation_error(R, RotationMatrix())
    assert np.allclose(error, [0.0, 0.0, math.radians(179.0)], atol=1e-9)
    # The small-angle vee(skew) form would report sin(179 deg) ~ 0.017 rad here.
    assert np.linalg.norm(error) > 3.0


def test_minimum_jerk_starts_and_ends_at_rest():
    eps = 1e-6
    assert minimum_jerk(0.0) == 0.0 and minimum_jerk(1.0) == 1.0
    assert minimum_jerk(eps) / eps < 1e-6
    assert (1.0 - minimum_jerk(1.0 - eps)) / eps < 1e-6
    assert minimum_jerk(0.5) == pytest.approx(0.5)


def test_ik_reaches_a_probe_start_pose_and_is_deterministic():
    scenario = ScenarioConfig()
    plant, arm = build_control_plant(scenario.fastener)
    target = tip_pose_over(PlanarPose(x=0.57, y=-0.03, theta=0.4), 0.04)
    q1 = solve_tip_pose(plant, arm.tip_frame, target, np.array(scenario.scene.arm_home))
    q2 = solve_tip_pose(plant, arm.tip_frame, target, np.array(scenario.scene.arm_home))
    assert np.array_equal(q1, q2)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q1)
    X = arm.tip_frame.CalcPoseInWorld(context)
    assert np.allclose(X.translation(), target.translation(), atol=1e-8)
    assert np.allclose(X.rotation().matrix(), target.rotation().matrix(), atol=1e-8)


def test_ik_leaves_no_pull_toward_the_seed_in_the_null_space():
    """The redundancy is resolved: at the answer, the seed's offset has no part in the
    Jacobian's null space (checked with an SVD pseudo-inverse, not the solver's own
    projector); a context handed in gives the same answer as a fresh one."""
    scenario = ScenarioConfig()
    plant, arm = build_control_plant(scenario.fastener)
    seed = np.array(scenario.scene.arm_home)
    target = tip_pose_over(PlanarPose(x=0.53, y=0.02, theta=-0.3), 0.02)
    q = solve_tip_pose(plant, arm.tip_frame, target, seed)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kQDot, arm.tip_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    null_projector = np.eye(len(q)) - np.linalg.pinv(J) @ J
    assert np.linalg.norm(null_projector @ (seed - q)) < 1e-8
    assert np.linalg.norm(seed - q) > 1e-3  # the arm did move: the check is not of the seed itself
    assert np.array_equal(solve_tip_pose(plant, arm.tip_frame, target, seed, context=context), q)


def test_the_null_space_part_is_the_pseudo_inverses_away_from_and_at_a_singular_arm():
    """The IK's pull toward its seed: from two 6x6 solves where J J^T is well conditioned,
    and at the stretched-out arm (q = 0, J of rank 5) the pseudo-inverse's, still a projection."""
    from forcealign.control.ik import _null_space_part

    scenario = ScenarioConfig()
    plant, arm = build_control_plant(scenario.fastener)
    context = plant.CreateDefaultContext()
    offset = np.random.default_rng(3).normal(size=plant.num_positions())
    for q in (np.array(scenario.scene.arm_home), np.zeros(plant.num_positions())):
        plant.SetPositions(context, q)
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kQDot, arm.tip_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
        )
        part = _null_space_part(J, offset)
        expected = (np.eye(len(q)) - np.linalg.pinv(J) @ J) @ offset
        assert np.allclose(part, expected, atol=1e-9)
        assert np.allclose(_null_space_part(J, part), part, atol=1e-9)  # a projection
        assert np.linalg.norm(J @ part) < 1e-9  # moves no part of the tip
    assert np.linalg.matrix_rank(J) < 6  # the second arm pose is singular


def test_ik_outside_workspace_fails_with_a_clear_error():
    scenario = ScenarioConfig()
    plant, arm = build_control_plant(scenario.fastener)
    with pytest.raises(IkFailure, match="outside the arm's workspace"):
        solve_tip_pose(plant, arm.tip_frame, RigidTransform([2.0, 0.0, 0.0]), np.array(scenario.scene.arm_home))


def test_displacements_add_up_to_the_pose_change():
    trajectory = _descent().then_move_to(RigidTransform(RotationMatrix.MakeXRotation(0.2), [0.4, 0.1, 0.05]), 0.5)
    times = np.arange(0.0, 1.7, PERIOD)
    total_dw, total_dp = np.zeros(3), np.zeros(3)
    for t in times:
        dw, dp = trajectory.displacement(t, t + PERIOD)
        total_dw, total_dp = total_dw + dw, total_dp + dp
    start, end = trajectory.pose(0.0), trajectory.pose(2.0)
    assert np.allclose(total_dp, end.translation() - start.translation(), atol=1e-12)
    # Rotation vectors add exactly only about a fixed axis: check each segment's own.
    dw_first, _ = trajectory.displacement(0.0, 1.0)
    assert np.allclose(dw_first, [0.0, 0.0, 0.3], atol=1e-12)


def test_reference_velocity_is_the_derivative_of_the_pose():
    trajectory = _descent().then_move_to(RigidTransform(RotationMatrix.MakeZRotation(0.4), [0.5, 0.1, 0.05]), 0.5)
    h = 1e-6
    for t in (0.1, 0.5, 0.93, 1.2, 1.45):
        dw, dp = trajectory.displacement(t - h, t + h)
        assert np.allclose(trajectory.velocity(t), np.concatenate([dw, dp]) / (2 * h), atol=1e-6)
    assert np.all(trajectory.velocity(trajectory.end_time + 0.1) == 0.0)


def test_time_at_height_finds_the_crossing_and_rejects_heights_never_reached():
    trajectory = _descent()
    z_start, z_end = trajectory.pose(0.0).translation()[2], trajectory.pose(trajectory.end_time).translation()[2]
    z = 0.3 * z_start + 0.7 * z_end
    t = trajectory.time_at_height(z)
    assert trajectory.pose(t).translation()[2] == pytest.approx(z, abs=1e-6)
    with pytest.raises(ValueError, match="never descends through"):
        trajectory.time_at_height(z_start + 0.01)


def test_joint_velocity_for_tip_moves_the_tip_at_the_requested_velocity():
    scenario = ScenarioConfig()
    plant, arm = build_control_plant(scenario.fastener)
    q = solve_tip_pose(plant, arm.tip_frame, tip_pose_over(PlanarPose(x=0.55), 0.01), np.array(scenario.scene.arm_home))
    V = np.array([0.0, 0.0, 0.2, 0.003, -0.002, -0.01])
    v = joint_velocity_for_tip(plant, arm.tip_frame, q, V)
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, q)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kV, arm.tip_frame, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    assert np.allclose(J @ v, V, atol=1e-12)


def test_lookups_by_bisection_agree_with_a_scan_of_every_segment():
    """pose, velocity and displacement find their segments by bisection: at and around every
    segment boundary, before the start and after the end, they equal a plain scan."""
    trajectory = (
        PoseTrajectory(RigidTransform([0.5, 0.0, 0.1]), start_time=0.3)
        .then_move_to(RigidTransform(RotationMatrix.MakeZRotation(0.4), [0.52, 0.01, 0.06]), 0.7)
        .then_hold(0.25)
        .then_move_to(RigidTransform(RotationMatrix.MakeXRotation(0.1), [0.5, -0.02, 0.04]), 0.4)
        .then_move_to(RigidTransform([0.51, 0.0, 0.03]), 0.05)
    )
    segments = trajectory._segments

    def scan_pose(t):
        for seg in segments:
            if t < seg.start_time + seg.duration:
                return seg.pose(seg.progress(t))
        return trajectory._X_end  # the target as given, after the end

    def scan_displacement(t0, t1):
        dw, dp = np.zeros(3), np.zeros(3)
        for seg in segments:
            if seg.start_time + seg.duration <= t0 or seg.start_time >= t1:
                continue
            ds = seg.progress(t1) - seg.progress(t0)
            dp += ds * seg.translation
            dw += (ds * seg.angle) * seg.axis_W
        return dw, dp

    boundaries = [segments[0].start_time] + [seg.start_time + seg.duration for seg in segments]
    times = sorted({0.0, 2.5, *boundaries, *(b + d for b in boundaries for d in (-1e-12, 1e-12, -0.01, 0.01, 0.02))})
    for t in times:
        assert np.array_equal(trajectory.pose(t).GetAsMatrix4(), scan_pose(t).GetAsMatrix4()), t
        for t1 in (t + 0.01, t + 0.3):
            dw, dp = trajectory.displacement(t, t1)
            expected = scan_displacement(t, t1)
            assert np.array_equal(dw, expected[0]) and np.array_equal(dp, expected[1]), (t, t1)
    inside = trajectory.velocity(0.5)
    assert np.linalg.norm(inside) > 0.0 and np.array_equal(trajectory.velocity(10.0), np.zeros(6))
