"""The fastening loop itself, checked without learning: an oracle that knows the true
misalignment, a predictor that always says zero, a force-limit abort, a simulation failure."""

import math

import numpy as np
import pytest

from forcealign.control.trajectory import move_duration
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.predictors import OraclePredictor, ZeroPredictor
from forcealign.fasten.records import FasteningTrial
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.geometry.hexagon import head_fits_socket
from forcealign.scenario import PlanarPose, ScenarioConfig

NOMINAL = ScenarioConfig().scene.screw_pose


def _trials(count: int, seed: int, vary_screw: bool) -> list[FasteningTrial]:
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(count):
        true = NOMINAL + PlanarPose(x=rng.uniform(-0.05, 0.05), y=rng.uniform(-0.05, 0.05)) if vary_screw else NOMINAL
        noise = PlanarPose(x=rng.uniform(-0.015, 0.015), y=rng.uniform(-0.015, 0.015), theta=rng.uniform(-math.pi / 6, math.pi / 6))
        trials.append(FasteningTrial(i, true, true + noise))
    return trials


@pytest.mark.parametrize("vary_screw", [False, True], ids=["fixed", "xy"])
def test_an_oracle_fastens_every_trial_in_at_most_two_attempts(vary_screw):
    # Told no pose: the simulation tells the oracle each trial's as it stands the screw there.
    simulator = FasteningSimulator(ScenarioConfig(), FasteningConfig(), OraclePredictor())
    for trial in _trials(4, seed=1 + vary_screw, vary_screw=vary_screw):
        result = simulator.run(trial)
        assert result.status == "ok", result.error
        assert result.success and result.attempts <= 2, result.to_dict()
        assert result.failure_cause == ""
        assert result.peak_force < 40.0
        final = np.subtract(result.final_estimate, result.true_pose)
        assert np.allclose(final, 0.0, atol=1e-9)


def test_an_oracle_with_an_error_answers_with_its_far_and_near_spreads_and_the_same_answers_on_a_rerun():
    true = NOMINAL + PlanarPose(x=0.004, y=-0.002, theta=0.3)
    aim = true + PlanarPose(x=0.006, y=0.001, theta=-0.2)
    bit = np.array(aim.as_tuple())
    oracle = OraclePredictor(target="misalignment_E", error=(0.003, 0.0006))
    with pytest.raises(RuntimeError, match="has not been told the true pose"):
        oracle.estimate({"estimated_pose": bit})
    exact = OraclePredictor(true, "misalignment_E").estimate({"estimated_pose": bit}).mean

    def answers(trial_id: int, prior: float, estimate: PlanarPose = aim, count: int = 400) -> np.ndarray:
        oracle.start_trial(trial_id, true, estimate)
        return np.array([oracle.estimate({"estimated_pose": bit, "prior_radius": np.asarray(prior)}).mean for _ in range(count)])

    far, near = answers(3, np.inf), answers(3, 0.003)
    for said, spread in ((far, 0.003), (near, 0.0006)):
        error = said - exact
        assert np.all(np.abs(error.mean(axis=0)[:2]) < 0.25 * spread)  # unbiased
        assert np.allclose(error.std(axis=0)[:2], spread, rtol=0.15)
        assert np.all(error[:, 2] == 0.0)  # the yaw is answered exactly
    assert np.array_equal(answers(3, np.inf), far)  # the same trial again: the same stream
    assert not np.array_equal(answers(4, np.inf), far)  # another trial number: another
    assert not np.array_equal(answers(3, np.inf, aim + PlanarPose(x=1e-4)), far)  # another trial (another seed's): another
    # The paper's loop gives no prior: its answers are the far ones.
    oracle.start_trial(3, true, aim)
    assert np.array_equal(oracle.estimate({"estimated_pose": bit}).mean, far[0])
    # An oracle of one fixed pose keeps it, and still draws each trial's errors from that trial's stream.
    fixed = OraclePredictor(true, "misalignment_E", error=(0.003, 0.0006))
    fixed.start_trial(3, true, aim)
    assert np.array_equal(fixed.estimate({"estimated_pose": bit}).mean, far[0])
    exact_fixed = OraclePredictor(true, "misalignment_E")
    exact_fixed.start_trial(3, NOMINAL, aim)  # told another pose: its own stands
    assert np.array_equal(exact_fixed.estimate({"estimated_pose": bit}).mean, exact)
    with pytest.raises(ValueError, match="each spread must be a finite number"):
        OraclePredictor(error=(0.003, float("nan")))


def test_an_evaluation_with_an_oracle_of_stated_error_does_not_depend_on_the_worker_count(tmp_path):
    from forcealign.evaluate import evaluate
    from forcealign.fasten import registry

    # The paper's loop on the fixed pose: cheap probes, and a 2 mm error makes it re-align.
    method = registry.method("paper", reference="oracle", oracle_error=(0.002, 0.0))
    runs = {
        (workers, seed): evaluate(method.predictor, "fixed", tmp_path / f"w{workers}-s{seed}", trials=3, workers=workers, seed=seed,
                                  scenario=method.scenario, fastening=method.fastening, progress=False)
        for workers, seed in ((1, 5), (2, 5))
    }
    assert runs[1, 5] == runs[2, 5]
    assert runs[1, 5].mean_attempts is not None and runs[1, 5].mean_attempts > 1.0  # the error made it re-align


def test_with_zero_predictions_success_is_what_the_clearance_allows():
    fastener = ScenarioConfig().fastener
    simulator = FasteningSimulator(ScenarioConfig(), FasteningConfig(max_attempts=2), ZeroPredictor())
    rng = np.random.default_rng(3)
    # Half the estimates inside the fit region, half outside, so both outcomes occur.
    noises = [PlanarPose(x=rng.uniform(-4e-4, 4e-4), y=rng.uniform(-4e-4, 4e-4), theta=rng.uniform(-0.15, 0.15)) for _ in range(3)]
    noises += [PlanarPose(x=rng.uniform(0.002, 0.012), y=rng.uniform(-0.012, 0.012), theta=rng.uniform(-0.5, 0.5)) for _ in range(3)]
    for i, noise in enumerate(noises):
        result = simulator.run(FasteningTrial(i, NOMINAL, NOMINAL + noise))
        fits = head_fits_socket(fastener.head_across_flats, fastener.socket_across_flats, noise.x, noise.y, noise.theta)
        assert result.success == fits, (noise, result.to_dict())
        if not fits:
            assert result.attempts == 2 and result.failure_cause == "model_inaccuracy"
            # Nothing corrects the estimate, so every attempt aims at the same place.
            assert result.attempt_log[0].estimate == result.attempt_log[1].estimate


def test_a_force_limit_abort_is_recorded_and_the_trial_completes():
    simulator = FasteningSimulator(ScenarioConfig(), FasteningConfig(max_attempts=2, force_limit=3.0), ZeroPredictor())
    result = simulator.run(FasteningTrial(0, NOMINAL, NOMINAL + PlanarPose(x=0.006)))
    assert result.status == "ok"
    assert not result.success and result.attempts == 2
    assert all(a.aborted for a in result.attempt_log)
    assert result.failure_cause == "force_limit"


def test_a_bit_taken_for_seated_over_a_surface_lower_than_believed_is_a_false_engagement():
    from forcealign.scenario import apply_overrides
    from forcealign.sim.world import draw_world

    # A cell whose surface lies about 3 mm below the configured one: a bit resting on the head
    # top (4 mm off, no correction) then sits where a seated bit would over the configured surface.
    cell = apply_overrides(ScenarioConfig(), ["perturbation.world.surface_height_error=0.004"])
    configured = cell.scene.surface_height
    low = [i for i in range(200) if -0.0035 < draw_world(cell, i).scenario.scene.surface_height - configured < -0.0025]
    assert low, "no cell of the first 200 has its surface 2.5-3.5 mm low"
    trial_id = low[0]
    trial = FasteningTrial(trial_id, NOMINAL, NOMINAL + PlanarPose(x=0.004))
    config = FasteningConfig(max_attempts=1)
    result = FasteningSimulator(cell, config, ZeroPredictor()).run(trial)
    assert result.attempt_log[0].engaged  # the controller took it for seated
    assert not result.success and result.failure_cause == "false_engagement", result.to_dict()
    # In the nominal cell the same descent rests on the head top, and the controller says so.
    nominal = FasteningSimulator(ScenarioConfig(), config, ZeroPredictor()).run(trial)
    assert not nominal.attempt_log[0].engaged and nominal.failure_cause == "model_inaccuracy"


def test_a_simulation_failure_is_recorded_with_its_cause():
    simulator = FasteningSimulator(ScenarioConfig(), FasteningConfig(), ZeroPredictor())
    result = simulator.run(FasteningTrial(7, NOMINAL, PlanarPose(x=2.0)))  # far outside the arm's reach
    assert result.status == "failed" and result.failure_cause == "simulation_failure"
    assert "outside the arm's workspace" in result.error
    # The same simulator carries on with the next trial.
    assert simulator.run(FasteningTrial(8, NOMINAL, NOMINAL)).success


def test_moves_respect_the_speed_and_acceleration_limits():
    duration = move_duration(0.02, max_speed=0.05, max_acceleration=0.25)
    assert 1.875 * 0.02 / duration <= 0.05 + 1e-12
    assert 5.774 * 0.02 / duration**2 <= 0.25 + 1e-12
    assert move_duration(0.0, 0.05, 0.25) == 0.0
