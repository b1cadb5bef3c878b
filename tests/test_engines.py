"""Both physics engines behind one robot: the MuJoCo cell is the Drake model's, and a
probe, a scan and a fastening trial behave alike in each (contact found, engaged when
aligned, the wrench's signs), and agree with each other where the physics should."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from forcealign.fasten import registry
from forcealign.fasten.records import FasteningTrial
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.models.arm import build_control_plant
from forcealign.scenario import EngineName, PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim import engines
from forcealign.sim.episode import ProbeRequest
from forcealign.sim.mujoco_cell import build_cell
from forcealign.sim.mujoco_robot import MujocoSimulator
from forcealign.sim.world import WorldDraw

ENGINES: tuple[EngineName, ...] = ("drake", "mujoco")
OFFSET = 0.004  # m: the bit lands on the head, off its axis


def _scenario(engine: EngineName, base: ScenarioConfig | None = None) -> ScenarioConfig:
    return apply_overrides(base or ScenarioConfig(), [f"simulation.engine={engine}"])


@pytest.fixture(scope="module")
def probes():
    """Per engine: the aligned probe and one 4 mm off along +x and along -y."""
    runs = {}
    for engine in ENGINES:
        simulator = engines.simulator(_scenario(engine))
        for key, misalignment in {"aligned": PlanarPose(), "x": PlanarPose(x=OFFSET), "-y": PlanarPose(y=-OFFSET)}.items():
            runs[engine, key] = simulator.run(ProbeRequest(misalignment))
    return runs


def test_the_registry_builds_each_engines_simulator():
    assert isinstance(engines.simulator(_scenario("mujoco")), MujocoSimulator)
    assert type(engines.simulator(_scenario("drake"))).__name__ == "ProbeSimulator"
    with pytest.raises(ValueError, match="Meshcat"):
        engines.simulator(_scenario("mujoco"), meshcat=object())  # type: ignore[arg-type]


def test_the_mujoco_cell_is_the_drake_models_arm():
    scenario = ScenarioConfig()
    cell = build_cell(scenario)
    model = cell.model
    plant, arm = build_control_plant(scenario.fastener)
    context = plant.CreateDefaultContext()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    lower, upper = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    # Joint limits in rad (MJCF's default unit is degrees).
    assert np.allclose(model.jnt_range[: len(lower)], np.column_stack([lower, upper]))
    for body in [*(plant.get_body(i) for i in plant.GetBodyIndices(arm.arm)), arm.tool]:
        index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body.name())
        inertia = body.default_spatial_inertia()
        assert model.body_mass[index] == pytest.approx(inertia.get_mass(), rel=1e-12), body.name()
        assert np.allclose(model.body_ipos[index], inertia.get_com(), atol=1e-12), body.name()
    for _ in range(3):
        q = rng.uniform(0.8 * lower, 0.8 * upper)
        v = rng.normal(size=7)
        plant.SetPositions(context, q)
        plant.SetVelocities(context, v)
        data.qpos[cell.qpos], data.qvel[cell.dof] = q, v
        mujoco.mj_forward(model, data)
        X_WS = arm.sensor_frame.CalcPoseInWorld(context)
        assert np.allclose(data.xpos[cell.tool_body], X_WS.translation(), atol=1e-12)
        assert np.allclose(data.xmat[cell.tool_body].reshape(3, 3), X_WS.rotation().matrix(), atol=1e-12)
        M = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, M)
        assert np.allclose(M, plant.CalcMassMatrix(context), atol=1e-10)
        # MuJoCo's bias force is Drake's C(q, v) v less the gravity force.
        assert np.allclose(data.qfrc_bias, plant.CalcBiasTerm(context) - plant.CalcGravityGeneralizedForces(context), atol=1e-9)
        assert np.allclose(model.dof_damping, [plant.GetJointByName(f"iiwa_joint_{i}").default_damping() for i in range(1, 8)])


@pytest.mark.parametrize("engine", ENGINES)
def test_an_aligned_probe_finds_contact_and_seats(probes, engine):
    result = probes[engine, "aligned"]
    assert result.ok, result.error
    assert result.first_contact_time > 0.0
    assert result.engaged
    fx, fy, fz = result.wrench[:3]
    assert fz > 3.0 and fz > 5.0 * max(abs(fx), abs(fy)), result.wrench  # the head pushes the bit up (+z in W)
    assert result.peak_force < 40.0


@pytest.mark.parametrize("engine", ENGINES)
def test_an_offset_probe_rests_on_the_head_pushed_the_way_it_is_off(probes, engine):
    # The paper's Figure 3: the lateral force follows the offset's sign, the axial force dominates.
    head_top = ScenarioConfig().scene.surface_height + ScenarioConfig().fastener.head_height
    for key, axis, sign in (("x", 0, 1.0), ("-y", 1, -1.0)):
        result = probes[engine, key]
        assert result.ok and not result.engaged
        assert result.tip_position[2] == pytest.approx(head_top, abs=0.5e-3)
        fz, lateral = result.wrench[2], result.wrench[axis]
        assert math.copysign(1.0, lateral) == sign and fz > 5.0 * abs(lateral), (key, result.wrench)


@pytest.mark.parametrize("key", ["aligned", "x", "-y"])
def test_the_engines_agree_on_the_settled_wrench_and_the_depth(probes, key):
    drake, mujoco_run = probes["drake", key], probes["mujoco", key]
    assert drake.engaged == mujoco_run.engaged
    assert np.abs(np.subtract(drake.wrench[:3], mujoco_run.wrench[:3])).max() < 0.4, (drake.wrench, mujoco_run.wrench)
    assert np.abs(np.subtract(drake.wrench[3:], mujoco_run.wrench[3:])).max() < 0.02
    assert abs(drake.tip_position[2] - mujoco_run.tip_position[2]) < 0.2e-3


def test_a_scan_in_each_engine_reads_the_same_head():
    scenario = load_scenario("scan")
    misalignment = PlanarPose(x=0.002, y=0.001, theta=0.1)
    scans = {}
    for engine in ENGINES:
        result = engines.simulator(_scenario(engine, scenario)).run(ProbeRequest(misalignment))
        assert result.ok, result.error
        scans[engine] = np.array(result.scan)
    drake, mujoco_scan = scans["drake"], scans["mujoco"]
    head_top = scenario.scene.surface_height + scenario.fastener.head_height
    for scan in scans.values():
        assert scan[0] == pytest.approx(head_top, abs=0.3e-3)  # the bit rests on the head's top
        assert np.all(scan[3::3] > 3.0)  # every tilt presses on the head
    offsets = np.abs(np.concatenate([drake[1::3] - mujoco_scan[1::3], drake[2::3] - mujoco_scan[2::3]]))
    assert np.median(offsets) < 0.6e-3 and offsets.max() < 2.5e-3, offsets


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("strategy", ["paper", "scan-turn"])
def test_a_fastening_trial_engages_in_each_engine(engine, strategy):
    true_pose = ScenarioConfig().scene.screw_pose
    method = registry.method(strategy, reference="oracle", true_pose=true_pose, scenario_overrides=[f"simulation.engine={engine}"])
    assert method.scenario.simulation.engine == engine
    simulator = FasteningSimulator(method.scenario, method.fastening, method.predictor())
    result = simulator.run(FasteningTrial(trial_id=0, true_pose=true_pose, estimate=true_pose + PlanarPose(x=0.003, y=-0.002, theta=0.3)))
    assert result.success, result
    assert result.attempts == 2  # the first descent misses, the oracle's correction engages
    assert not result.attempt_log[0].engaged and result.attempt_log[1].engaged
    assert result.peak_force < 40.0


def test_a_drawn_cell_applies_in_mujoco_and_the_nominal_one_comes_back():
    scenario = ScenarioConfig()
    simulator = MujocoSimulator(scenario)
    before = simulator.run(ProbeRequest(PlanarPose(x=0.002))).to_dict()
    nominal = build_cell(scenario).model
    tilted = WorldDraw(apply_overrides(scenario, ["fastener.head_across_flats=0.0145"]), screw_tilt=(0.02, 0.0),
                       link_mass_scale=(1.1,) * 7)
    simulator.use_world(tilted)
    assert simulator.run(ProbeRequest(PlanarPose())).ok
    model = simulator.cell.model
    link = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "iiwa_link_3")
    assert model.body_mass[link] == pytest.approx(1.1 * nominal.body_mass[link])
    R = np.zeros(9)  # the head's axis leans by the drawn tilt
    mujoco.mju_quat2Mat(R, model.body_quat[simulator.cell.screw_body])
    assert math.acos(R.reshape(3, 3)[2, 2]) == pytest.approx(0.02, abs=1e-9)
    # Only the masses drawn: the same cell, its derived constants recomputed; back to nominal, they return.
    simulator.use_world(WorldDraw(scenario))
    simulator.use_world(WorldDraw(scenario, link_mass_scale=(0.9,) * 7))
    simulator.run(ProbeRequest(PlanarPose()))
    assert simulator.cell.model.body_mass[link] == pytest.approx(0.9 * nominal.body_mass[link])
    simulator.use_world(WorldDraw(scenario))
    after = simulator.run(ProbeRequest(PlanarPose(x=0.002))).to_dict()
    assert np.array_equal(simulator.cell.model.body_invweight0, nominal.body_invweight0)
    for record in (before, after):
        record.pop("compute_time")
    assert after == before


def test_the_sensor_bias_turns_with_the_wrist_in_both_engines():
    """A perturbed sensor in its own frame: in free space, before any contact, the reading is
    the bias rotated into W (the tool's pose fed to the sensor's model), the same in each engine."""
    base = apply_overrides(ScenarioConfig(), ["perturbation.sensor.force_bias=0.4", "perturbation.sensor.torque_bias=0.02"])
    first = {}
    for engine in ENGINES:
        simulator = engines.simulator(_scenario(engine, base))
        result = simulator.run(ProbeRequest(PlanarPose(x=0.004)))
        assert result.ok
        times, wrenches = simulator.wrench_history(-math.inf)
        first[engine] = wrenches[0]
        bias_S = np.array(simulator._world.sensor_bias)
        R_WS = simulator.tip_pose().rotation().matrix()  # the tip frame turns as S does (no yaw offset)
        assert np.allclose(wrenches[0][:3], R_WS @ bias_S[:3], atol=0.05), (engine, wrenches[0], R_WS @ bias_S[:3])
    assert np.allclose(first["drake"], first["mujoco"], atol=0.02)


def test_a_mujoco_scenario_refuses_what_mujoco_cannot_simulate():
    with pytest.raises(ValueError, match="MuJoCo has one friction coefficient"):
        _scenario("mujoco", apply_overrides(ScenarioConfig(), ["contact.dynamic_friction=0.5"]))
    with pytest.raises(ValueError, match="under two of its steps"):
        _scenario("mujoco", apply_overrides(ScenarioConfig(), ["perturbation.world.modulus_scale=[0.5, 4.0]"]))
    _scenario("drake", apply_overrides(ScenarioConfig(), ["perturbation.world.modulus_scale=[0.5, 4.0]"]))


def test_mujoco_reads_the_modulus_as_contact_stiffness():
    soft = apply_overrides(ScenarioConfig(), ["simulation.engine=mujoco", "contact.hydroelastic_modulus=1.25e9"])
    timeconst = build_cell(soft).model.geom_solref[0, 0]
    assert timeconst == pytest.approx(2.0 * ScenarioConfig().mujoco.solref_timeconst)  # a quarter of the modulus


@pytest.mark.parametrize("engine", ENGINES)
def test_a_chamfered_socket_seats_when_aligned_and_rests_on_the_head_when_not(engine):
    scenario = apply_overrides(ScenarioConfig(), [
        f"simulation.engine={engine}", "simulation.time_step=0.01", "fastener.socket_chamfer=0.0005", "fastener.socket_across_flats=0.0146"])
    simulator = engines.simulator(scenario)
    aligned, off = simulator.run(ProbeRequest(PlanarPose())), simulator.run(ProbeRequest(PlanarPose(x=0.004)))
    assert aligned.ok and aligned.engaged and aligned.peak_force < 40.0
    assert off.ok and not off.engaged and off.wrench[2] > 3.0


def test_every_realistic_cell_of_the_scan_sets_builds_and_probes_in_mujoco():
    """The scan sets' realistic cells (presets/datasets.yaml) drawn as a collection draws
    them: each builds in MuJoCo (a drawn cell is checked as drawn), and a scan runs in one."""
    from forcealign.data import preset
    from forcealign.sim.world import draw_world

    scenario = preset("scan-coarse").with_overrides(["simulation.engine=mujoco"]).scenario_config()
    draws = [draw_world(scenario, index, "sample") for index in range(100)]
    moduli = [draw.scenario.contact.hydroelastic_modulus for draw in draws]
    assert max(moduli) > 1.8 * scenario.contact.hydroelastic_modulus  # the stiff end of the range is drawn
    for draw in draws:
        assert draw.scenario.perturbation.world.nominal
        build_cell(draw.scenario, draw.screw_tilt)
    simulator = MujocoSimulator(scenario)
    simulator.use_world(draws[int(np.argmax(moduli))])
    result = simulator.run(ProbeRequest(PlanarPose(x=0.002, theta=0.2)))
    assert result.ok, result.error
    assert len(result.scan) == 19 and np.isfinite(result.scan[0])
