"""The impedance controller (paper Eq. 2) about the bit axis, where the task-space inertia is small."""

from __future__ import annotations

import math

import pytest
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.control.probe import Probe
from forcealign.control.trajectory import PoseTrajectory, tip_pose_over
from forcealign.scenario import PlanarPose, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeSimulator


def _yaw(R: RotationMatrix) -> float:
    m = R.matrix()
    return math.atan2(m[1, 0], m[0, 0])


@pytest.mark.parametrize("compensate", [False, True])
def test_the_tools_yaw_follows_its_command_when_the_joint_damping_is_compensated(compensate):
    # A 20 degree yaw command over 0.3 s in free air, 20 mm over the head. About the bit
    # axis the task-space inertia is ~6e-4 kg m^2, so the model's 0.5 N m s/rad of joint
    # damping, uncompensated, leaves the yaw with a time constant near a second.
    scenario = apply_overrides(load_scenario("scan"), [f"controller.compensate_joint_damping={str(compensate).lower()}"])
    simulator = ProbeSimulator(scenario)
    simulator.place_screw(scenario.scene.screw_pose)
    probe = Probe(simulator, scenario)
    probe.start(PoseTrajectory(tip_pose_over(scenario.scene.screw_pose + PlanarPose(theta=0.3), probe.belief.head_top + 0.02)))
    simulator.advance_to(0.5)
    X = simulator.commanded_pose()
    X_turned = RigidTransform(RotationMatrix.MakeZRotation(math.radians(-20.0)).multiply(X.rotation()), X.translation())
    simulator.follow(PoseTrajectory(X, start_time=simulator.time).then_move_to(X_turned, 0.3).then_hold(1.0))
    simulator.advance_to(1.5)  # 1 s after the command started
    behind = math.degrees(abs(_yaw(simulator.tip_pose().rotation()) - _yaw(X_turned.rotation())))
    if compensate:
        assert behind < 1.0, behind
    else:
        assert behind > 5.0, behind


def test_the_robot_refuses_joint_damping_compensation_before_it_connects():
    # Feeding the model's damping forward is positive velocity feedback on an arm damped less.
    from forcealign.robot.config import RobotConfig
    from forcealign.robot.lcm import LcmRobot

    scenario = apply_overrides(load_scenario("scan"), ["controller.compensate_joint_damping=true"])
    with pytest.raises(ValueError, match="compensate_joint_damping = true"):
        LcmRobot(scenario, RobotConfig(), bus=None)  # type: ignore[arg-type]


def test_a_reference_scales_the_lateral_stiffness_in_the_task_frame_and_nothing_else():
    # At rest at the posture, with the command off the tip: the torque beyond the zero-error
    # one is J^T Lambda K e, so scaling K_x and K_y in the task frame scales the x-y part and
    # leaves an error along the bit (z) alone.
    import numpy as np

    from forcealign.control.impedance import CartesianImpedanceController
    from forcealign.models.arm import build_control_plant

    scenario = load_scenario("scan")
    plant, arm = build_control_plant(scenario.fastener)
    q = np.array(scenario.scene.arm_home)
    controller = CartesianImpedanceController(plant, arm.tip_frame, scenario.controller, q)
    context = controller.CreateDefaultContext()
    controller.arm_state_input().FixValue(context, np.concatenate([q, np.zeros(plant.num_velocities())]))
    controller.velocity_input().FixValue(context, np.zeros(6))
    plant_context = plant.CreateDefaultContext()
    plant.SetPositions(plant_context, q)
    X_WT = arm.tip_frame.CalcPoseInWorld(plant_context)

    def torque(offset_T, scale):
        p_WC = X_WT.translation() + X_WT.rotation().matrix() @ np.asarray(offset_T)
        controller.pose_input().FixValue(context, RigidTransform(X_WT.rotation(), p_WC))
        controller.lateral_stiffness_scale_input().FixValue(context, [scale])
        return controller.get_output_port().Eval(context)

    rest = torque((0.0, 0.0, 0.0), 1.0)
    for offset_T, factor in (((1e-3, 0.0, 0.0), 4.0), ((0.0, -1e-3, 0.0), 4.0), ((0.0, 0.0, 1e-3), 1.0)):
        np.testing.assert_allclose(torque(offset_T, 4.0) - rest, factor * (torque(offset_T, 1.0) - rest), rtol=1e-9, atol=1e-12)
    assert np.array_equal(torque((0.0, 0.0, 0.0), 4.0), rest)  # no error, no difference
