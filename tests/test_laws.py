"""The controller's laws as array code (``forcealign.control.laws``): a batch is each arm's
law, the rotations are right at every angle, and MuJoCo arms stepped together in lockstep
give each probe the record it gets alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from forcealign.control import laws
from forcealign.control.impedance import gains_of_plant
from forcealign.control.trajectory import rotation_error
from forcealign.models.arm import build_control_plant
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeRequest
from forcealign.sim.mujoco_cell import build_control_model
from forcealign.sim.mujoco_robot import MujocoBatch, MujocoSimulator, _WrenchLog
from forcealign.sim.world import draw_world
from test_data_helpers import CHEAP


def _random_rotations(rng, n, near_pi=False):
    rotations = []
    for _ in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = math.pi - rng.uniform(0.0, 1e-6) if near_pi else rng.uniform(0.0, math.pi)
        rotations.append(RotationMatrix(AngleAxis(angle, axis)))
    return rotations


@pytest.mark.parametrize("near_pi", [False, True])
def test_the_quaternion_error_is_drakes_rotation_error_at_every_angle(near_pi):
    """quaternion_error(q_C, q_T), batched, is the angle-axis vector of R_WC R_WT^T that
    Drake's ``trajectory.rotation_error`` gives, for relative turns up to 180 degrees and
    for either sign of either quaternion."""
    rng = np.random.default_rng(1)
    targets = _random_rotations(rng, 20)
    turns = _random_rotations(rng, 20, near_pi)
    commands = [turn.multiply(target) for turn, target in zip(turns, targets)]
    signs = rng.choice([-1.0, 1.0], size=(20, 2))
    q_C = np.stack([r.ToQuaternion().wxyz() for r in commands]) * signs[:, :1]
    q_T = np.stack([r.ToQuaternion().wxyz() for r in targets]) * signs[:, 1:]
    vectors = laws.quaternion_error(q_C, q_T)
    for k, (command, target) in enumerate(zip(commands, targets)):
        expected = rotation_error(command, target)
        if near_pi:  # at 180 degrees +axis and -axis are one rotation
            assert abs(np.linalg.norm(vectors[k]) - np.linalg.norm(expected)) < 1e-9
            assert abs(abs(vectors[k] @ expected) - np.linalg.norm(expected) ** 2) < 1e-6
        else:
            assert np.allclose(vectors[k], expected, atol=1e-10)
        assert np.array_equal(laws.quaternion_error(q_C[k], q_T[k]), vectors[k])  # one arm, the batch's row
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    assert np.array_equal(laws.quaternion_error(identity, identity), np.zeros(3))


def test_a_batch_of_arms_is_each_arms_law():
    rng = np.random.default_rng(2)
    scenario = ScenarioConfig()
    plant, arm = build_control_plant(scenario.fastener)
    gains = gains_of_plant(plant, scenario.controller, np.array(scenario.scene.arm_home))
    n = 5
    spd = rng.normal(size=(n, 7, 7))
    M = spd @ np.swapaxes(spd, 1, 2) + 7 * np.eye(7)
    inputs = dict(
        q=rng.normal(size=(n, 7)), v=rng.normal(size=(n, 7)),
        R_WT=np.stack([r.matrix() for r in _random_rotations(rng, n)]), p_WT=rng.normal(size=(n, 3)),
        J=rng.normal(size=(n, 6, 7)), M=M, bias=rng.normal(size=(n, 7)),
        p_WC=rng.normal(size=(n, 3)), V_WC=rng.normal(size=(n, 6)),
    )
    R_WC = np.stack([r.matrix() for r in _random_rotations(rng, n)])
    inputs["rotation_error"] = np.stack(
        [rotation_error(RotationMatrix(R_WC[k]), RotationMatrix(inputs["R_WT"][k])) for k in range(n)]
    )
    scales = np.array([1.0, 2.0, 1.0, 0.5, 1.0])
    batched = laws.impedance_torque(gains, **inputs, lateral_scale=scales)
    for k in range(n):
        one = laws.impedance_torque(gains, **{key: value[k] for key, value in inputs.items()}, lateral_scale=float(scales[k]))
        assert np.allclose(batched[k], one, rtol=1e-9, atol=1e-9)
    # The torque limit holds, and a stiffer lateral scale changes the torque.
    assert np.all(np.abs(batched) <= gains.torque_limit + 1e-12)
    other = laws.impedance_torque(gains, **inputs, lateral_scale=np.ones(n))
    assert not np.allclose(other[1], batched[1])
    # An arm's torque does not depend on the others' scales (bit for bit).
    assert np.array_equal(other[0], batched[0]) and np.array_equal(other[2], batched[2])

    state = np.stack([laws.initial_state(rng.normal(size=3), r.ToQuaternion().wxyz(), np.zeros(6)) for r in _random_rotations(rng, n)])
    state[2, 14] = 1.0  # arm 2 has aborted
    wrench = rng.normal(size=(n, 6)) * 3.0
    dw, dp = rng.normal(size=(n, 3)) * 1e-3, rng.normal(size=(n, 3)) * 1e-3
    dw[4] = 0.0  # no turn
    limits = np.array([np.inf, np.inf, np.inf, 0.1, np.inf])
    accommodated = np.array([True, False, True, True, True])
    updated = laws.accommodate(state, wrench, dw, dp, gain=0.5, force_limit=limits, accommodated=accommodated, period=0.02)
    for k in range(n):
        one = laws.accommodate(state[k], wrench[k], dw[k], dp[k], gain=0.5, force_limit=limits[k], accommodated=accommodated[k], period=0.02)
        assert np.allclose(updated[k], one, atol=1e-15)
    force = np.linalg.norm(wrench[:, :3], axis=1)
    assert updated[0, 13] == pytest.approx(math.exp(-0.5 * force[0]))
    assert updated[1, 13] == 1.0  # not accommodated: the reference's own step
    assert updated[2, 13] == 0.0 and np.array_equal(updated[2, :7], state[2, :7])  # the latch holds the command
    assert updated[3, 14] == 1.0 and updated[3, 13] == 0.0  # over the limit: latched
    assert np.array_equal(updated[4, 3:7], state[4, 3:7])
    assert np.allclose(np.linalg.norm(updated[:, 3:7], axis=1), 1.0)
    assert np.allclose(updated[0, :3], state[0, :3] + updated[0, 13] * dp[0])


MISALIGNMENTS = [PlanarPose(), PlanarPose(x=0.004), PlanarPose(y=-0.003, theta=0.2), PlanarPose(x=0.0006, y=0.0004, theta=-0.04), PlanarPose(x=0.02)]


def test_arms_in_lockstep_give_each_probe_its_record_alone():
    """Five probes of a realistic cell (each in its own drawn cell: noise, bias, drift, delay,
    masses, friction, stiffness, tilt) in a batch of three arms: each record equals the
    probe's on an arm of its own, bit for bit."""
    scenario = apply_overrides(ScenarioConfig(), [
        "simulation.engine=mujoco", *CHEAP, "perturbation.sensor.force_noise=0.1", "perturbation.sensor.force_bias=0.3",
        "perturbation.sensor.force_drift=0.017", "perturbation.sensor.delay_steps=1", "perturbation.world.friction=[0.45, 0.8]",
        "perturbation.world.modulus_scale=[0.5, 2.0]", "perturbation.world.screw_tilt=0.035", "perturbation.world.link_mass_error=0.1",
    ])
    jobs = [(draw_world(scenario, k, "sample"), ProbeRequest(m)) for k, m in enumerate(MISALIGNMENTS)]
    batched = MujocoBatch(scenario, 3).run(jobs)
    alone = MujocoSimulator(scenario)
    for (world, request), record in zip(jobs, batched):
        alone.use_world(world)
        expected = alone.run(request)
        assert not isinstance(record, BaseException)
        assert record.status == "ok"
        for field in ("wrench", "q", "tip_position", "engaged", "peak_force", "series_wrench"):
            assert getattr(record, field) == getattr(expected, field), field
    records = [r for r in batched if not isinstance(r, BaseException)]
    assert records[0].engaged and not records[1].engaged  # aligned seats, 4 mm off rests on the head
    assert records[1].wrench[0] > 0.0 and records[1].wrench[2] > 5.0 * abs(records[1].wrench[0])  # Figure 3's signs
    assert records[4].tip_position[2] < records[1].tip_position[2]  # 20 mm off: beside the head, lower


def test_a_probe_that_fails_in_a_batch_fails_alone():
    """A request the arm cannot reach fails its own record; the others finish."""
    scenario = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", *CHEAP])
    jobs = [(draw_world(scenario, 0, "sample"), ProbeRequest(m)) for m in (PlanarPose(x=0.002), PlanarPose(x=3.0), PlanarPose())]
    records = MujocoBatch(scenario, 3).run(jobs)
    assert [getattr(r, "status", None) for r in records] == ["ok", "failed", "ok"]
    assert records[2].engaged


def test_a_batch_needs_an_arm():
    with pytest.raises(ValueError, match="batch size = 0"):
        MujocoBatch(apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco"]), 0)


def test_arms_of_different_periods_in_one_process_keep_their_own_records():
    """A scan-preset probe (10 ms periods) is the same before and after a default probe
    (20 ms) has run in the process: each tick's arrays are the shape of its own arms."""
    scan = apply_overrides(load_scenario("scan"), ["simulation.engine=mujoco", "probe.settle_duration=0.5"])
    default = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", *CHEAP])
    request = ProbeRequest(PlanarPose(x=0.0005, y=-0.0004, theta=0.05))
    first = MujocoSimulator(scan).run(request)
    MujocoSimulator(default).run(request)
    again = MujocoSimulator(scan).run(request)
    assert first.ok and first.scan == again.scan and first.wrench == again.wrench


def test_an_arm_whose_law_fails_mid_batch_fails_alone(monkeypatch):
    """One arm's mass matrix stops being positive definite half-way: its probe fails with
    the law's error, the other arms' records are those they get alone."""
    scenario = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", *CHEAP])
    jobs = [(draw_world(scenario, 0, "sample"), ProbeRequest(m)) for m in (PlanarPose(x=0.002), PlanarPose(y=0.001), PlanarPose())]
    batch = MujocoBatch(scenario, 3)
    sick = batch.arms[1]
    lockstep = batch._lockstep
    healthy_inputs = lockstep._law_inputs

    def law_inputs(arms, rows):
        inputs = healthy_inputs(arms, rows)
        if sick in arms and sick._t_period > 0.5:
            inputs[5][list(arms).index(sick)] = 0.0  # its mass matrix
        return inputs

    monkeypatch.setattr(lockstep, "_law_inputs", law_inputs)
    records = batch.run(jobs)
    assert records[1].status == "failed" and "positive definite" in records[1].error
    alone = MujocoSimulator(scenario)
    for k in (0, 2):
        alone.use_world(jobs[k][0])
        expected = alone.run(jobs[k][1])
        assert records[k].ok and records[k].wrench == expected.wrench and records[k].series_wrench == expected.series_wrench


def test_an_arm_that_raises_mid_batch_ends_its_probe_and_the_batch_runs_again(monkeypatch):
    """Anything one arm's step raises (here a ValueError from its MuJoCo steps) is that
    probe's: the others finish with their records, and the same batch runs again at once."""
    import threading

    scenario = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", *CHEAP])
    jobs = [(draw_world(scenario, 0, "sample"), ProbeRequest(m)) for m in (PlanarPose(x=0.002), PlanarPose(y=0.001), PlanarPose())]
    batch = MujocoBatch(scenario, 3)
    sick = batch.arms[0]
    healthy_step = sick._step_world

    def step(tau):
        if sick._t_period > 0.4:
            raise ValueError("injected")
        healthy_step(tau)

    monkeypatch.setattr(sick, "_step_world", step)
    outcomes = []
    runner = threading.Thread(target=lambda: outcomes.extend([batch.run(jobs), batch.run(jobs)]), daemon=True)
    runner.start()
    runner.join(120.0)
    assert not runner.is_alive(), "the batch hung after an arm raised"
    for records in outcomes:
        assert isinstance(records[0], ValueError) and str(records[0]) == "injected"
        assert records[1].ok and records[2].ok and records[2].engaged
    assert outcomes[0][1].wrench == outcomes[1][1].wrench
    outside = batch.arms[1].run(ProbeRequest(PlanarPose()))  # an arm of a batch, used on its own: refused, not hung
    assert outside.status == "failed" and "only inside MujocoBatch.run" in outside.error


def test_a_control_model_of_many_arms_gives_each_arm_what_a_model_of_it_alone_gives():
    """One MuJoCo model holding three arms (a lockstep's controller): each arm's Jacobian at
    its tip, mass matrix and bias at its own (q, v) equal, bit for bit, a one-arm model's."""
    import mujoco

    fastener = ScenarioConfig().fastener
    many, one = build_control_model(fastener, 3), build_control_model(fastener, 1)
    rng = np.random.default_rng(4)
    q, v = rng.uniform(-1.0, 1.0, (3, many.nv)), rng.uniform(-0.5, 0.5, (3, many.nv))
    data = mujoco.MjData(many.model)
    data.qpos[:], data.qvel[:] = q.reshape(-1), v.reshape(-1)
    mujoco.mj_forward(many.model, data)
    M_many = np.zeros((many.model.nv, many.model.nv))
    mujoco.mj_fullM(many.model, data, M_many)
    alone = mujoco.MjData(one.model)
    for k in range(3):
        alone.qpos[:], alone.qvel[:] = q[k], v[k]
        mujoco.mj_forward(one.model, alone)
        M = np.zeros((one.nv, one.nv))
        mujoco.mj_fullM(one.model, alone, M)
        block = slice(k * many.nv, (k + 1) * many.nv)
        assert np.array_equal(M_many[block, block], M)
        others = np.delete(M_many[block, :], np.arange(block.start, block.stop), axis=1)
        assert not others.any()  # nothing couples one arm to another
        assert np.array_equal(data.qfrc_bias[block], alone.qfrc_bias)
        point = alone.xpos[one.tool_bodies[0]].copy()
        jacp, jacr = np.zeros((3, one.nv)), np.zeros((3, one.nv))
        mujoco.mj_jac(one.model, alone, jacp, jacr, point, int(one.tool_bodies[0]))
        jacp_many, jacr_many = np.zeros((3, many.model.nv)), np.zeros((3, many.model.nv))
        mujoco.mj_jac(many.model, data, jacp_many, jacr_many, point, int(many.tool_bodies[k]))
        assert np.array_equal(jacp_many[:, block], jacp) and np.array_equal(jacr_many[:, block], jacr)
        assert np.array_equal(data.xpos[many.tool_bodies[k]], point)


def test_the_wrench_log_grows_and_reads_what_a_filter_of_every_entry_reads():
    log = _WrenchLog(capacity=4)
    times = np.arange(0, 50) * 0.02
    wrenches = np.random.default_rng(1).normal(size=(len(times), 6))
    for t, w in zip(times, wrenches):
        log.append(t, w)
    assert len(log) == len(times) and np.array_equal(log.last(), wrenches[-1])
    for since in (-1.0, 0.0, 0.3, 0.3 + 5e-10, 0.31, 0.98, 5.0):
        got_t, got_w = log.since(since)
        keep = times >= since - 1e-9
        assert np.array_equal(got_t, times[keep]) and np.array_equal(got_w, wrenches[keep]), since
    got_t, _ = log.since(0.0)
    got_t[0] = -7.0  # a copy: the log is not changed through it
    assert log.since(0.0)[0][0] == 0.0
    log.clear()
    assert len(log) == 0 and log.since(-1.0)[0].shape == (0,)


def test_an_interrupt_in_a_batch_ends_the_run_and_the_batch_runs_again(monkeypatch):
    """A KeyboardInterrupt raised inside one probe is not that probe's record: it leaves
    run() (so a collection stops and journals nothing for the batch), and the batch runs
    the same jobs again afterwards with the records they get alone."""
    scenario = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", *CHEAP])
    jobs = [(draw_world(scenario, 0, "sample"), ProbeRequest(m)) for m in (PlanarPose(x=0.002), PlanarPose())]
    batch = MujocoBatch(scenario, 2)
    sick = batch.arms[1]
    healthy_end = sick._end_period

    def end():
        healthy_end()
        if sick._t_period > 0.3:
            raise KeyboardInterrupt

    monkeypatch.setattr(sick, "_end_period", end)
    with pytest.raises(KeyboardInterrupt):
        batch.run(jobs)
    monkeypatch.setattr(sick, "_end_period", healthy_end)
    again = batch.run(jobs)
    alone = MujocoSimulator(scenario)
    for (world, request), record in zip(jobs, again):
        alone.use_world(world)
        assert record.ok and record.wrench == alone.run(request).wrench


def test_a_reference_whose_settings_change_is_read_every_period():
    """The lateral stiffness scale and the accommodation flag are read from the reference
    each control period (as Drake's systems read them), not once when it is followed."""
    from forcealign.control.trajectory import PoseTrajectory

    scenario = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", *CHEAP])
    arm = MujocoSimulator(scenario)

    class Softening(PoseTrajectory):
        @property
        def lateral_stiffness_scale(self) -> float:
            return 1.0 if arm.time < self.start_time + 0.1 else 0.25

    arm.run(ProbeRequest(PlanarPose()))
    reference = Softening(arm.commanded_pose(), start_time=arm.time)
    reference.then_hold(0.3)
    arm.follow(reference)
    arm.advance_to(reference.start_time + 0.05)
    seen_early = float(arm._lockstep.lateral[arm._slot])
    arm.advance_to(reference.start_time + 0.2)
    assert seen_early == 1.0 and arm._lockstep.lateral[arm._slot] == 0.25
