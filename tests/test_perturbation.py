"""Off-nominal cells (scenario.perturbation): per-trial draws, the sensor model, the world
the plant is built from beside the controller's belief, heavy-tailed estimates, averaged
readings, and the robustness study's rows."""

import math
import pickle
import re
from pathlib import Path

import numpy as np
import pytest

from forcealign.control.probe import Probe, SurfaceBelief
from forcealign.control.touch_off import touch_surface
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.loop import FasteningLoop
from forcealign.fasten.predictors import OraclePredictor
from forcealign.fasten.records import FasteningTrial
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.fasten.tasks import load_task, make_trials
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeRequest, ProbeSimulator
from forcealign.sim.world import draw_world

NOISE = ["perturbation.sensor.force_noise=0.1", "perturbation.sensor.torque_noise=0.005"]


def test_a_nominal_scenario_draws_the_nominal_world_and_builds_no_sensor_model():
    scenario = ScenarioConfig()
    world = draw_world(scenario, 7)
    assert world.scenario == scenario and world.screw_tilt == (0.0, 0.0) and world.sensor_bias == (0.0,) * 6
    simulator = ProbeSimulator(scenario)
    assert simulator.scene.reading is simulator.scene.sensor
    noisy = ProbeSimulator(apply_overrides(scenario, NOISE))
    assert noisy.scene.reading is not noisy.scene.sensor


def test_draws_depend_only_on_seed_and_trial_and_each_quantity_has_its_own_slot():
    friction = apply_overrides(ScenarioConfig(), ["perturbation.world.friction=[0.2, 0.8]"])
    both = apply_overrides(friction, ["perturbation.world.surface_height_error=0.002"])
    draws = [draw_world(friction, i).scenario.contact.static_friction for i in range(20)]
    assert draws == [draw_world(both, i).scenario.contact.static_friction for i in range(20)]  # adding one moves no other
    samples = [draw_world(friction, i, "sample").scenario.contact.static_friction for i in range(20)]
    assert not set(samples) & set(draws)  # a dataset's sample i is not an evaluation's trial i
    assert all(0.2 <= mu <= 0.8 for mu in draws) and len(set(draws)) == 20
    reseeded = apply_overrides(friction, ["perturbation.seed=1"])
    assert draws != [draw_world(reseeded, i).scenario.contact.static_friction for i in range(20)]
    heights = [draw_world(both, i).scenario.scene.surface_height for i in range(50)]
    assert max(np.abs(heights)) <= 0.002 and np.std(heights) > 0.0005


def test_the_sensor_model_adds_the_stated_noise_and_a_constant_bias_per_trial():
    scenario = apply_overrides(ScenarioConfig(), [*NOISE, "perturbation.sensor.force_bias=0.3"])
    simulator = ProbeSimulator(scenario)
    noisy = []
    for trial in range(2):
        simulator.use_world(draw_world(scenario, trial))
        result = simulator.run(ProbeRequest(PlanarPose(x=0.02)))  # beside the head: free space, then the surface
        series = np.array(result.series_wrench)
        free = series[: len(series) // 4]  # before any contact: only what the sensor adds
        noisy.append(free)
        assert np.allclose(free[:, :3].std(axis=0), 0.1, rtol=0.35), free[:, :3].std(axis=0)
        assert np.allclose(free[:, 3:].std(axis=0), 0.005, rtol=0.35)
        # The bias is the sensor's, in S; the tool points down, so its size shows in W unchanged.
        bias_S = np.array(draw_world(scenario, trial).sensor_bias[:3])
        assert np.linalg.norm(free[:, :3].mean(axis=0)) == pytest.approx(np.linalg.norm(bias_S), abs=0.08)
    assert not np.allclose(noisy[0], noisy[1])


def _free_space_mean(simulator: ProbeSimulator, yaw: float, duration: float = 0.3) -> np.ndarray:
    """Start at rest high over the head at ``yaw`` (a new episode of the same trial), hold
    ``duration`` and return the mean reading (F_So_W)."""
    from forcealign.control.trajectory import PoseTrajectory, tip_pose_over

    screw = simulator.scenario.scene.screw_pose
    X_high = tip_pose_over(PlanarPose(x=screw.x, y=screw.y, theta=yaw), simulator.probe.belief.head_top + 0.03)
    simulator.start(PoseTrajectory(X_high).then_hold(duration))
    simulator.advance_to(simulator.time + duration)
    return simulator.wrench_history(-math.inf)[1].mean(axis=0)


def test_the_bias_turns_with_the_wrist_and_a_tare_zeroes_it_in_the_sensor_frame():
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.sensor.force_bias=0.5", "perturbation.sensor.torque_bias=0.02"])
    simulator = ProbeSimulator(scenario, tareable=True)
    simulator.use_world(draw_world(scenario, 2))
    at_0 = _free_space_mean(simulator, 0.0)
    at_60 = _free_space_mean(simulator, math.radians(60.0))
    R = np.array([[0.5, -math.sqrt(0.75), 0.0], [math.sqrt(0.75), 0.5, 0.0], [0.0, 0.0, 1.0]])
    assert np.linalg.norm(at_0[:3]) > 0.2 and np.allclose(at_60[:3], R @ at_0[:3], atol=1e-6)
    assert np.allclose(at_60[3:], R @ at_0[3:], atol=1e-8)
    # Tared at 60 degrees, it reads nothing there and nothing back at 0: the tare is in S too.
    simulator.tare(simulator.time - 0.2, simulator.time)
    assert np.abs(_free_space_mean(simulator, math.radians(60.0))).max() < 1e-6
    assert np.abs(_free_space_mean(simulator, 0.0)).max() < 1e-6
    # A new trial starts from its own draw, untared.
    simulator.use_world(draw_world(scenario, 2))
    assert np.allclose(_free_space_mean(simulator, 0.0), at_0, atol=1e-9)


def test_the_bias_drifts_as_a_random_walk_that_a_tare_restarts_from_zero():
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.sensor.force_drift=0.05", "perturbation.sensor.torque_drift=0.002"])
    simulator = ProbeSimulator(scenario, tareable=True)
    endpoints = []
    for trial in range(12):
        simulator.use_world(draw_world(scenario, trial))
        _free_space_mean(simulator, 0.0, duration=4.0)
        endpoints.append(simulator.wrench()[:3])
    # After 4 s each force axis has walked 0.05 N x sqrt(4 s) = 0.1 N (1 sigma).
    assert np.std(endpoints) == pytest.approx(0.1, rel=0.35)
    # Tared, the sensor reads only what drifted since: 0.05 N x sqrt(0.07 s), about 0.013 N, where it read 8 s of walk.
    _free_space_mean(simulator, 0.0, duration=4.0)  # 8 s of walk by now: about 0.14 N per axis
    untared = simulator.wrench().copy()
    simulator.tare(simulator.time - 0.05, simulator.time)
    _free_space_mean(simulator, 0.0, duration=0.02)
    assert np.abs(untared[:3]).max() > 0.1 and np.abs(simulator.wrench()[:3]).max() < 0.04
    # The walk goes on from where the last episode left it, not from zero: a second later it has moved on by about 0.05 N.
    before = simulator.wrench().copy()
    _free_space_mean(simulator, 0.0, duration=1.0)
    assert 0.005 < np.abs(simulator.wrench()[:3] - before[:3]).max() < 0.2


def test_an_ideal_sensor_refuses_a_tare():
    simulator = ProbeSimulator(ScenarioConfig())
    _free_space_mean(simulator, 0.0, duration=0.1)
    with pytest.raises(RuntimeError, match="tareable"):
        simulator.tare(0.0, 0.1)


def test_a_delayed_sensor_reads_the_contact_late():
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.sensor.delay_steps=3"])
    exact, late = ProbeSimulator(ScenarioConfig()), ProbeSimulator(scenario)
    first = exact.run(ProbeRequest(PlanarPose())).first_contact_time
    delayed = late.run(ProbeRequest(PlanarPose())).first_contact_time
    step = scenario.simulation.time_step
    assert delayed - first == pytest.approx(3 * step, abs=1.1 * step)


def test_the_plant_is_built_from_the_drawn_world_and_the_controller_keeps_its_belief():
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.world.surface_height_error=0.002", "perturbation.world.screw_tilt=0.035"])
    simulator = ProbeSimulator(scenario)
    world = draw_world(scenario, 3)
    simulator.use_world(world)
    simulator.run(ProbeRequest(PlanarPose()))
    plant = simulator.scene.plant
    X_WS = plant.GetBodyByName("screw").EvalPoseInWorld(plant.GetMyContextFromRoot(simulator.context))
    assert X_WS.translation()[2] == pytest.approx(world.scenario.scene.surface_height, abs=1e-9)
    tilt = math.acos(np.clip(X_WS.rotation().matrix()[2, 2], -1.0, 1.0))
    assert tilt == pytest.approx(math.hypot(*world.screw_tilt), abs=1e-9) and tilt > 0.0
    assert simulator.probe.belief.head_top == ScenarioConfig().scene.surface_height + ScenarioConfig().fastener.head_height  # the belief


def test_link_masses_are_scaled_in_the_context_only():
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.world.link_mass_error=0.1"])
    simulator = ProbeSimulator(scenario)
    world = draw_world(scenario, 0)
    simulator.use_world(world)
    simulator.run(ProbeRequest(PlanarPose()))
    body = simulator.scene.plant.GetBodyByName("iiwa_link_4")
    mass = body.get_mass(simulator.scene.plant.GetMyContextFromRoot(simulator.context))
    assert mass == pytest.approx(body.default_mass() * world.link_mass_scale[3]) and mass != body.default_mass()


def test_a_heavy_tail_moves_the_stated_share_of_estimates_beyond_the_range_and_leaves_the_rest():
    task = load_task("xyt")
    tailed = task.model_copy(update={"noise": task.noise.model_copy(update={"tail_fraction": 0.1})})
    plain, heavy = make_trials(task, 1000, 0), make_trials(tailed, 1000, 0)
    moved = [(a, b) for a, b in zip(plain, heavy) if a != b]
    assert 60 <= len(moved) <= 140
    for _, b in moved:
        error = math.hypot(b.estimate.x - b.true_pose.x, b.estimate.y - b.true_pose.y)
        assert 0.015 - 1e-12 <= error <= 0.025 + 1e-12
    assert all(a.true_pose == b.true_pose for a, b in zip(plain, heavy))


def test_averaging_the_scan_readings_beats_the_noise_down():
    averaged = load_scenario("scan", list(NOISE))  # the scan preset reads each tilt as a mean of 15
    assert averaged.probe.scan is not None and averaged.probe.scan.read_samples > 1
    single = apply_overrides(averaged, ["probe.scan.read_samples=1"])
    spread = {}
    for name, scenario in (("single", single), ("averaged", averaged)):
        simulator = ProbeSimulator(scenario)
        scans = []
        for trial in range(4):
            simulator.use_world(draw_world(scenario, trial))
            scans.append(simulator.run(ProbeRequest(PlanarPose(x=0.003))).scan)
        spread[name] = float(np.nanmean(np.nanstd(np.array(scans)[:, 1:].reshape(4, 6, 3)[:, :, :2], axis=0)))
    assert spread["averaged"] < 0.6 * spread["single"], spread


def test_fastening_under_a_perturbation_runs_each_trial_in_its_own_world():
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.world.friction=[0.3, 0.8]"])
    true = scenario.scene.screw_pose
    simulator = FasteningSimulator(scenario, FasteningConfig(), OraclePredictor(true))
    results = [simulator.run(FasteningTrial(i, true, true + PlanarPose(x=0.004))) for i in range(2)]
    assert all(r.success and r.attempts <= 2 for r in results)
    # The plant the last trial ran on is that trial's cell.
    plant = simulator.robot.scene.plant
    inspector = simulator.robot.scene.scene_graph.model_inspector()
    head = plant.GetCollisionGeometriesForBody(plant.GetBodyByName("screw"))[0]
    mu = inspector.GetProximityProperties(head).GetProperty("material", "coulomb_friction").static_friction()
    assert mu == pytest.approx(draw_world(scenario, 1).scenario.contact.static_friction)
    assert mu != pytest.approx(draw_world(scenario, 0).scenario.contact.static_friction)


def test_the_robustness_study_runs_both_rows_on_the_same_trials_and_resumes(tmp_path):
    import json

    from figure_checks import assert_figure
    from forcealign.fasten.tasks import NoiseDistribution, TaskSpec
    from forcealign.pipeline.robustness import MethodSetup, run
    from forcealign.reports.robustness import write_report

    # Estimates within 0.3 mm: the zero predictor's first descent engages, so a row takes seconds.
    within = TaskSpec(name="within", noise=NoiseDistribution(dx_range=(-3e-4, 3e-4), dy_range=(-3e-4, 3e-4), dtheta_range=(-0.02, 0.02)))

    methods = [MethodSetup("paper", reference="zero")]
    seen: list[list[tuple[str, int]]] = []

    def on_rows(rows):  # as the command does: the table and figure of the rows so far
        seen.append([(r.perturbation, r.summary.trials) for r in rows])
        stored = json.loads((tmp_path / "robustness.json").read_text())
        assert [(r["perturbation"], r["summary"]["trials"]) for r in stored] == seen[-1]  # written before the callback
        write_report(rows, tmp_path)

    kwargs = dict(out=tmp_path, methods=methods, perturbations=["wrench-bias", "estimate-tails"], levels=("realistic",),
                  task=within, trials=2, workers=1, progress=False, log=lambda _: None)
    rows = run(**kwargs, on_rows=on_rows)
    assert [(r.perturbation, r.level, r.method, r.summary.trials) for r in rows] == [
        ("wrench-bias", "realistic", "paper", 2),
        ("estimate-tails", "realistic", "paper", 2),
    ]
    assert seen == [[("wrench-bias", 2)], [("wrench-bias", 2), ("estimate-tails", 2)]]
    table = (tmp_path / "robustness.md").read_text()
    # A reference row says what answered in the model's place.
    assert "| wrench-bias | realistic | paper (zero) | 2 |" in table and "| estimate-tails | realistic | paper (zero) | 2 |" in table
    assert MethodSetup("scan-turn", reference="oracle", oracle_error=(0.003, 0.0006)).reference_label == "oracle, 3.0 / 0.6 mm"
    assert MethodSetup("scan-turn", reference="oracle").reference_label == "oracle" and MethodSetup("paper", Path("m")).reference_label == ""
    assert "Source:" in table
    assert_figure(tmp_path / "robustness.png")
    # A hand-written page's marked block takes the table; the rest of the page stays.
    from forcealign.reports.document import TABLE_BEGIN, TABLE_END
    from forcealign.reports.robustness import update_document

    page = tmp_path / "page.md"
    page.write_text(f"# Notes\n\nbefore\n{TABLE_BEGIN}\n| old | table |\n{TABLE_END}\nafter\n")
    update_document(page, rows)
    written = page.read_text()
    assert written.startswith("# Notes\n\nbefore\n") and written.endswith(f"{TABLE_END}\nafter\n") and "| old |" not in written
    assert "| wrench-bias | realistic | paper (zero) | 2 |" in written and "Source:" not in written
    update_document(page, rows)
    assert page.read_text() == written  # rewriting it again changes nothing
    # A marker quoted inside a sentence is not a block's line.
    quoted = f"See `{TABLE_BEGIN}` below.\n{TABLE_BEGIN}\n| old |\n{TABLE_END}\n"
    page.write_text(quoted)
    update_document(page, rows)
    assert page.read_text().startswith(f"See `{TABLE_BEGIN}` below.\n{TABLE_BEGIN}\n| perturbation |") and "| old |" not in page.read_text()
    page.write_text("no block here\n")
    with pytest.raises(ValueError, match="needs one block from the line"):
        update_document(page, rows)
    assert page.read_text() == "no block here\n"  # a refused page is left as it was
    journal = (tmp_path / "wrench-bias" / "realistic" / "paper" / "trials.jsonl").read_text()
    assert run(**kwargs)[0].summary == rows[0].summary  # resumed: nothing new to run
    assert (tmp_path / "wrench-bias" / "realistic" / "paper" / "trials.jsonl").read_text() == journal
    # A method's own trial count (the paper's method at fewer trials beside scan and turn) overrides the study's.
    fewer = run(**{**kwargs, "methods": [MethodSetup("paper", reference="zero", trials=1)]})
    assert [r.summary.trials for r in fewer] == [1, 1]
    assert (tmp_path / "wrench-bias" / "realistic" / "paper" / "trials.jsonl").read_text() == journal  # the first trial, reread


@pytest.mark.parametrize("tare_window", [0.0, 0.1])
def test_the_loop_tares_the_sensor_in_free_space_before_the_first_descent(tare_window):
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.sensor.force_bias=1.0", "perturbation.sensor.torque_bias=0.03"])
    true = scenario.scene.screw_pose
    config = FasteningConfig(tare_window=tare_window)
    simulator = FasteningSimulator(scenario, config, OraclePredictor(true))
    trial = 4
    result = simulator.run(FasteningTrial(trial, true, true + PlanarPose(x=0.003)))
    assert result.success, result.to_dict()
    times, wrenches = simulator.robot.wrench_history(-math.inf)
    # The first descent's readings just after the tare window, still in free space over the head.
    free = wrenches[(times > times[0] + 0.1 + 1e-9) & (times <= times[0] + 0.2 + 1e-9)]
    bias = np.linalg.norm(draw_world(scenario, trial).sensor_bias[:3])
    assert len(free) and bias > 0.5
    if tare_window:
        assert np.abs(free).max() < 1e-3
    else:
        assert np.linalg.norm(free[:, :3].mean(axis=0)) == pytest.approx(bias, abs=1e-3)


def test_the_tare_window_lies_within_the_dwell():
    with pytest.raises(ValueError, match="tare_window = 0.3 s must lie within dwell = 0.2 s"):
        FasteningConfig(tare_window=0.3)


def test_the_realistic_cell_is_every_single_perturbation_at_once():
    from forcealign.pipeline.perturbations import load_perturbation, perturbation_presets

    cell = load_perturbation("realistic-cell")
    singles = [preset for name, preset in perturbation_presets().items() if not preset.combines]
    assert set(cell.combines) == {preset.name for preset in singles}
    for level in ("realistic", "twice"):
        every = [line for preset in singles for line in (*preset.at(level).scenario, *preset.at(level).task)]
        assert sorted((*cell.at(level).scenario, *cell.at(level).task)) == sorted(every)
    drawn = apply_overrides(ScenarioConfig(), list(cell.realistic.scenario))
    assert not drawn.perturbation.sensor.nominal and not drawn.perturbation.world.nominal


def test_an_unknown_perturbation_names_the_valid_ones():
    from forcealign.pipeline.perturbations import load_perturbation

    with pytest.raises(ValueError, match="unknown perturbation 'noise'; the perturbations are: wrench-noise, wrench-bias"):
        load_perturbation("noise")


def test_touching_off_the_surface_finds_its_real_height_and_fastens_where_the_configured_one_misleads():
    from forcealign.fasten.config import ScanTurnConfig
    from forcealign.scenario import load_scenario

    scenario = apply_overrides(load_scenario("scan"), ["perturbation.world.surface_height_error=0.002"])
    true = scenario.scene.screw_pose + PlanarPose(x=0.003)

    fastener = scenario.fastener
    # Engaged means within 1 mm below the seated depth: a surface more than that low misleads.
    for trial_id in [i for i in range(40) if draw_world(scenario, i).scenario.scene.surface_height < -0.0012][:1]:
        real_surface = draw_world(scenario, trial_id).scenario.scene.surface_height
        trial = FasteningTrial(trial_id, true, true + PlanarPose(x=0.004, theta=0.3))
        strategy = ScanTurnConfig(touch_off=True)
        touching = FasteningSimulator(scenario, FasteningConfig(strategy=strategy), OraclePredictor(true, "misalignment_E"))
        result = touching.run(trial)
        assert result.success and result.attempts <= 2, result.to_dict()
        # The touch-off alone, in the same cell: it finds the real surface, which the trial then believes.
        simulator = touching.robot
        simulator.use_world(draw_world(scenario, trial_id))
        configured = Probe(simulator, scenario)
        at = trial.estimate + PlanarPose(x=strategy.touch_off_offsets[0][0], y=strategy.touch_off_offsets[0][1])
        touched = touch_surface(configured, at, strategy.touch_off_reach, strategy.axial.max_speed, FasteningConfig().force_limit)
        assert touched.surface_height == pytest.approx(real_surface, abs=2e-4)
        # A bit seated on the real head: the configured surface misjudges it, the touched one does not.
        seated = real_surface + fastener.head_height - fastener.socket_depth
        assert not configured.belief.is_engaged(seated) and touched.is_engaged(seated)


def test_a_scan_reads_the_tip_height_from_the_surface_it_believes_in_so_a_touched_off_surface_reads_as_the_configured_one():
    # The scan models were trained on the configured surface; a touch-off that found the
    # surface 1.5 mm low must hand them the same tip height as a nominal cell would.
    configured = load_scenario("scan")
    low = -0.0015
    cell = apply_overrides(configured, [f"scene.surface_height={low}"])
    true = configured.scene.screw_pose
    estimate = true + PlanarPose(x=0.004, y=-0.002)

    def tip_height(scenario, believed):
        simulator = ProbeSimulator(scenario)
        probe = Probe(simulator, configured, SurfaceBelief.of(configured, believed))
        simulator.reset(true, probe.plan(estimate))
        simulator.advance_to(configured.probe.descent_duration)
        probe.settle(probe.duration)
        return probe.scan(estimate.theta, configured.probe.scan)[0]

    nominal = tip_height(configured, None)
    assert tip_height(cell, low) == pytest.approx(nominal, abs=0.1e-3)
    # Believing the configured surface instead, the scan reads the real 1.5 mm drop.
    assert tip_height(cell, None) == pytest.approx(nominal + low, abs=0.2e-3)


def test_a_touch_off_that_meets_the_head_touches_the_next_side_instead():
    from forcealign.control.touch_off import HeadInTheWay
    from forcealign.fasten.config import ScanTurnConfig
    from forcealign.fasten.strategies import ScanTurnStrategy, TrialContext

    scenario = load_scenario("scan")
    true = scenario.scene.screw_pose
    estimate = true + PlanarPose(y=-0.028)  # in the tails: the first touch point, 40 mm on in +y, is 12 mm from the head
    simulator = ProbeSimulator(scenario)
    simulator.place_screw(true)
    config, fastening = ScanTurnConfig(), FasteningConfig()
    probe = Probe(simulator, scenario)
    first = config.touch_off_offsets[0]
    with pytest.raises(HeadInTheWay, match="the head"):
        touch_surface(probe, estimate + PlanarPose(x=first[0], y=first[1]), config.touch_off_reach, config.axial.max_speed, fastening.force_limit)
    context = TrialContext(simulator, probe, OraclePredictor(true, "misalignment_E"), fastening)
    ScanTurnStrategy(config).start(context, estimate)
    assert context.probe.belief.surface_height == pytest.approx(scenario.scene.surface_height, abs=2e-4)
    # It touched the second side, 40 mm the other way.
    assert simulator.tip_pose().translation()[1] == pytest.approx(estimate.y + config.touch_off_offsets[1][1], abs=1e-3)


def test_a_surface_further_off_than_half_the_reach_is_found_by_two_touches_that_agree():
    from forcealign.control.touch_off import HeadInTheWay
    from forcealign.fasten.config import ScanTurnConfig
    from forcealign.fasten.strategies import ScanTurnStrategy, TrialContext

    configured = load_scenario("scan")
    high = 0.0035  # above touch_off_reach / 2 over the configured surface: one touch takes it for the head
    cell = apply_overrides(configured, [f"scene.surface_height={configured.scene.surface_height + high}"])
    true = configured.scene.screw_pose
    estimate = true + PlanarPose(x=0.004, y=-0.003)
    simulator = ProbeSimulator(cell)
    simulator.place_screw(true)
    fastening = FasteningConfig()

    def context() -> TrialContext:
        return TrialContext(simulator, Probe(simulator, configured), OraclePredictor(true, "misalignment_E"), fastening)

    # One touch point alone: nothing to agree with, so it is refused, saying how high it felt.
    alone = context()
    one = ScanTurnConfig(touch_off_offsets=(ScanTurnConfig().touch_off_offsets[0],))
    with pytest.raises(HeadInTheWay, match=r"every touch-off felt something too high .*\(3\.[4-6] mm above it\) and no second") as felt:
        ScanTurnStrategy(one).start(alone, estimate)
    assert felt.value.height == pytest.approx(configured.scene.surface_height + high, abs=2e-4)
    sent_back = pickle.loads(pickle.dumps(felt.value))  # as a worker's error returns
    assert (str(sent_back), sent_back.height) == (str(felt.value), felt.value.height)
    # In the loop that refusal is the controller's, counted as such, not a broken simulation.
    refused = FasteningLoop(simulator, configured, FasteningConfig(strategy=one), OraclePredictor(true, "misalignment_E")).run(
        FasteningTrial(0, true, estimate))
    assert (refused.status, refused.success, refused.failure_cause) == ("ok", False, "surface_not_found")
    assert "no second touch-off could confirm it" in refused.error and refused.attempts == 0
    # The default offsets: the second touch agrees with the first, and the trial believes the surface there.
    config = ScanTurnConfig()
    both = context()
    ScanTurnStrategy(config).start(both, estimate)
    assert both.probe.belief.surface_height == pytest.approx(configured.scene.surface_height + high, abs=2e-4)
    assert simulator.tip_pose().translation()[1] == pytest.approx(estimate.y + config.touch_off_offsets[1][1], abs=1e-3)


def test_a_surface_beyond_the_touch_offs_reach_is_refused_without_reaching_further():
    from forcealign.control.touch_off import HeadInTheWay, TouchOffFailed
    from forcealign.fasten.config import ScanTurnConfig

    configured = load_scenario("scan")
    config = ScanTurnConfig()
    low = config.touch_off_reach + 0.004  # the real surface lies below everything the touch-off looks at
    cell = apply_overrides(configured, [f"scene.surface_height={configured.scene.surface_height - low}"])
    true = configured.scene.screw_pose
    estimate = true + PlanarPose(x=0.003, y=0.002)
    simulator = ProbeSimulator(cell)
    simulator.place_screw(true)
    fastening = FasteningConfig(strategy=config)
    first = config.touch_off_offsets[0]
    with pytest.raises(TouchOffFailed, match=re.escape(f"found no surface within {config.touch_off_reach * 1e3:.1f} mm below the believed")) as refused:
        touch_surface(Probe(simulator, configured), estimate + PlanarPose(x=first[0], y=first[1]), config.touch_off_reach,
                      config.axial.max_speed, fastening.force_limit)
    assert not isinstance(refused.value, HeadInTheWay)
    # It looked down to the reach and no further: the bit stopped in free space above the real surface.
    lowest = simulator.tip_pose().translation()[2]
    assert lowest == pytest.approx(configured.scene.surface_height - config.touch_off_reach, abs=0.5e-3)
    assert lowest > cell.scene.surface_height + 0.003
    # In the loop the refusal is the controller's: no descent, counted as a surface not found.
    trial = FasteningLoop(simulator, configured, fastening, OraclePredictor(true, "misalignment_E")).run(
        FasteningTrial(0, true, estimate))
    assert (trial.status, trial.success, trial.failure_cause, trial.attempts) == ("ok", False, "surface_not_found", 0)
    assert "found no surface within" in trial.error


def test_a_tare_at_the_start_of_the_descent_takes_the_bias_out_of_the_scan():
    base = load_scenario("scan")
    biased = apply_overrides(base, ["perturbation.sensor.force_bias=0.3", "perturbation.sensor.torque_bias=0.01"])
    true = base.scene.screw_pose
    estimate = true + PlanarPose(x=0.002, y=-0.001)

    def scan(scenario, tare):
        simulator = ProbeSimulator(scenario, tareable=True)
        probe = simulator.probe
        simulator.use_world(draw_world(scenario, 5))
        simulator.reset(true, probe.plan(estimate))
        started = simulator.time
        if tare:  # the loop's tare: the descent's first 0.1 s, in free space over the head
            simulator.advance_to(started + 0.1)
            simulator.tare(started, started + 0.1)
        simulator.advance_to(scenario.probe.descent_duration)
        probe.settle(probe.duration)
        return probe.scan(estimate.theta, scenario.probe.scan)

    nominal, raw, tared = scan(base, False), scan(biased, False), scan(biased, True)
    offsets = lambda features: features[1:].reshape(6, 3)[:, :2]  # noqa: E731
    raw_error = np.nanmax(np.abs(offsets(raw) - offsets(nominal)))
    tared_error = np.nanmax(np.abs(offsets(tared) - offsets(nominal)))
    assert raw_error > 0.002  # 0.3 N on a 0.1 m bit is millimetres of contact offset
    assert tared_error < 0.05 * raw_error, (raw_error, tared_error)


def test_a_probe_of_its_own_starts_from_the_cells_draw_not_from_the_last_episodes_drift():
    # A sweep runs probe after probe in one cell: each must read the bias drawn for the
    # cell, not the walk the earlier probes left behind.
    scenario = apply_overrides(ScenarioConfig(), ["perturbation.sensor.force_drift=0.5"])
    simulator = ProbeSimulator(scenario)
    _free_space_mean(simulator, 0.0, duration=8.0)
    walked = simulator.wrench()[:3].copy()  # 0.5 N x sqrt(8 s): about 1.4 N per axis
    result = simulator.run(ProbeRequest(PlanarPose()))
    first = np.asarray(result.series_wrench)[0, :3]  # in free space, above the head
    assert np.abs(walked).max() > 0.5
    assert np.abs(first).max() < 0.3, (walked, first)


def test_the_re_tare_is_skipped_where_something_holds_the_bit_off_its_command():
    # The loop believes the configured surface. Where the real one is 7 mm higher, the
    # standoff (3 mm over the believed head top) lies 4 mm inside the head: the bit rests
    # on it there (4 mm off centre: the rim on the head top), off its command, and a tare
    # would zero the contact force.
    from forcealign.control.trajectory import PoseTrajectory, tip_pose_over
    from forcealign.fasten.config import ScanTurnConfig
    from forcealign.fasten.loop import FasteningLoop
    from forcealign.fasten.predictors import ZeroPredictor

    configured = apply_overrides(load_scenario("scan"), ["perturbation.sensor.force_bias=0.3"])
    true = configured.scene.screw_pose
    config = FasteningConfig(strategy=ScanTurnConfig())

    def after_the_dwell(surface_height):
        simulator = ProbeSimulator(apply_overrides(configured, [f"scene.surface_height={surface_height}"]), tareable=True)
        simulator.place_screw(true)
        probe = Probe(simulator, configured)
        probe.start(PoseTrajectory(tip_pose_over(true, probe.belief.head_top + 0.02)))
        simulator.advance_to(0.5)
        tared = FasteningLoop(simulator, configured, config, ZeroPredictor())._reposition(probe, true + PlanarPose(x=0.004))
        lag = np.linalg.norm(simulator.tip_pose().translation() - simulator.commanded_pose().translation())
        return tared, lag, np.linalg.norm(simulator.wrench()[:3])

    free_tared, free_lag, free_force = after_the_dwell(0.0)
    held_tared, held_lag, held_force = after_the_dwell(0.007)
    assert free_tared and free_lag < config.free_space_lag and free_force < 0.15  # tared: the 0.3 N bias is gone
    # Not tared away, and said so (the next attempt's record carries it as tare_skipped).
    assert not held_tared and held_lag > config.free_space_lag and held_force > 1.0, (held_lag, held_force)
