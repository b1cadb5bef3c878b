"""The scan-and-turn strategy (README "Unknown rotation") on hand-picked hard cases, with
an oracle in the model's place so the test checks the motions themselves; and proof that
the controller never reads the true pose."""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform

from forcealign.control.probe import SurfaceBelief
from forcealign.fasten import loop as fasten_loop
from forcealign.fasten.config import FasteningConfig, ScanTurnConfig
from forcealign.fasten.predictors import CoarseToFine, OraclePredictor
from forcealign.fasten.records import AttemptRecord, FasteningTrial
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.fasten.strategies import ScanTurnTrial, TrialContext
from forcealign.learn import Estimate
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim import episode as probe_episode
from forcealign.sim.world import WorldDraw

SCENARIO = load_scenario("scan")  # the protocol of the scan presets' models
SCREW = SCENARIO.scene.screw_pose + PlanarPose(x=0.02, y=-0.03, theta=math.radians(20.0))


class _Oracle:
    """The true misalignment in the estimate's frame, from its own copy of the truth."""

    def __init__(self):
        self.true_pose = SCREW

    def estimate(self, features):
        return OraclePredictor(self.true_pose, "misalignment_E").estimate(features)


@pytest.fixture(scope="module")
def fastening():
    oracle = _Oracle()
    return FasteningSimulator(SCENARIO, FasteningConfig(strategy=ScanTurnConfig()), oracle), oracle


def _run(fastening, misalignment_mm_deg, true_pose=SCREW, trial_id=0):
    simulator, oracle = fastening
    dx, dy, dtheta = misalignment_mm_deg
    oracle.true_pose = PlanarPose(**true_pose.model_dump())
    trial = FasteningTrial(trial_id, true_pose, true_pose + PlanarPose(x=dx * 1e-3, y=dy * 1e-3, theta=math.radians(dtheta)))
    return simulator.run(trial)


def _assert_seated_on_the_head(simulator, screw):
    """A success the loop judged by the tip's height is a bit over the head: its axis within
    the socket's radial play of the screw's (half the across-corners difference: 0.87 mm here)."""
    fastener = SCENARIO.fastener
    play = (fastener.socket_across_flats - fastener.head_across_flats) / math.sqrt(3.0)
    p_WT = simulator.robot.tip_pose().translation()
    assert math.hypot(p_WT[0] - screw.x, p_WT[1] - screw.y) < play, (p_WT, screw)


# (misalignment in mm, mm, deg), most descents allowed, whether the bit must have turned
HARD_CASES = {
    "theta +29 deg, centred": ((0.0, 0.0, 29.0), 1, True),
    "theta -29.5 deg, centred": ((0.0, 0.0, -29.5), 1, True),
    "theta in the wedge band (15 deg)": ((0.3, -0.2, 15.0), 1, True),
    "offset at the range's edge, theta 25 deg": ((15.0, 0.0, 25.0), 2, True),
    # Beside the head: the sweep's two contacts put the next descent on it.
    "corner of the range: lands beside the head": ((14.5, -14.5, 10.0), 2, True),
    "an estimate tail 21.5 mm off: lands beside the head": ((-20.0, 8.0, -15.0), 2, True),
}


@pytest.mark.parametrize("case", HARD_CASES, ids=list(HARD_CASES))
def test_hard_cases_fasten_within_the_force_limit(fastening, case):
    misalignment, most_descents, must_turn = HARD_CASES[case]
    result = _run(fastening, misalignment)
    assert result.status == "ok", result.error
    assert result.success, result.to_dict()
    assert result.attempts <= most_descents
    assert result.peak_force < 40.0
    assert any(a.turned for a in result.attempt_log) == must_turn
    _assert_seated_on_the_head(fastening[0], SCREW)
    assert (result.attempt_log[0].landed == "surface") == (math.hypot(*misalignment[:2]) > 18.0)


def test_without_the_sweep_a_bit_beside_the_head_looks_at_the_corners():
    oracle = _Oracle()
    simulator = FasteningSimulator(SCENARIO, FasteningConfig(strategy=ScanTurnConfig(sweep_radius=None)), oracle)
    result = _run((simulator, oracle), (14.5, -14.5, 10.0))
    assert result.success and 2 < result.attempts <= 5, result.to_dict()
    corner = ScanTurnConfig().miss_offsets[0]
    second = result.attempt_log[1].estimate
    assert second[:2] == pytest.approx((SCREW.x + 0.0145 + corner[0], SCREW.y - 0.0145 + corner[1]))


def test_the_controller_never_reads_the_true_pose(fastening, monkeypatch):
    """Once the screw is placed in the plant, touching the trial's true pose raises."""
    armed = [False]

    class GuardedPose(PlanarPose):
        def __getattribute__(self, name):
            if armed[0] and name in ("x", "y", "theta", "as_tuple", "model_dump"):
                raise AssertionError(f"the controller read the true pose ({name})")
            return super().__getattribute__(name)

    place_screw = probe_episode.ProbeSimulator.reset

    def reset_then_arm(self, *args, **kwargs):
        # The simulation stands the screw (the world's business) at each start: a touch-off's, then the descent's.
        armed[0] = False
        place_screw(self, *args, **kwargs)
        armed[0] = True

    fasten = fasten_loop.FasteningLoop._fasten

    def fasten_then_disarm(self, *args, **kwargs):
        try:
            return fasten(self, *args, **kwargs)
        finally:
            armed[0] = False

    monkeypatch.setattr(probe_episode.ProbeSimulator, "reset", reset_then_arm)
    monkeypatch.setattr(fasten_loop.FasteningLoop, "_fasten", fasten_then_disarm)
    guarded = GuardedPose(**SCREW.model_dump())
    result = _run(fastening, (3.0, -2.0, 29.0), true_pose=guarded, trial_id=7)
    assert result.success and result.attempts == 2  # scanned, re-aligned, turned: every step ran armed


def test_the_strategy_needs_a_scenario_that_scans():
    with pytest.raises(ValueError, match="probe.scan is null"):
        FasteningSimulator(ScenarioConfig(), FasteningConfig(strategy=ScanTurnConfig()), _Oracle())


class _Fixed:
    """A stand-in model: a fixed answer and OOD flag, and the card's target name."""

    def __init__(self, mean, ood=False, target="misalignment_E"):
        self.mean, self.ood = np.array(mean), ood
        self.card = type("Card", (), {"target": type("Target", (), {"name": target})()})()

    def estimate(self, features):
        return Estimate(mean=self.mean, std=np.zeros(3), spread=np.float64(0), mahalanobis=np.float64(0), ood=np.bool_(self.ood))


def test_coarse_to_fine_asks_the_fine_model_only_when_the_head_must_be_near():
    coarse, fine = _Fixed([0.010, 0.0, 0.0]), _Fixed([0.001, 0.001, 0.0])
    near, unknown = {"prior_radius": 0.003}, {"prior_radius": 0.021}
    assert CoarseToFine(coarse, fine, 0.003).estimate(near).mean[0] == 0.001
    assert CoarseToFine(coarse, fine, 0.003).estimate(unknown).mean[0] == 0.010  # coarse says far
    assert CoarseToFine(_Fixed([0.004, 0.0, 0.0]), fine, 0.003).estimate(unknown).mean[0] == 0.001
    assert CoarseToFine(coarse, _Fixed([0.004, 0.0, 0.0]), 0.003).estimate(near).mean[0] == 0.004
    assert CoarseToFine(_Fixed([0.004, 0.0, 0.0]), _Fixed([0.005, 0.0, 0.0]), 0.003).estimate(unknown).mean[0] == 0.004
    assert CoarseToFine(coarse, _Fixed([0.001, 0.0, 0.0], ood=True), 0.003).estimate(near).mean[0] == 0.001
    assert CoarseToFine(_Fixed([0.004, 0.0, 0.0]), _Fixed([0.001, 0.0, 0.0], ood=True), 0.003).estimate(unknown).mean[0] == 0.004
    assert CoarseToFine(coarse, None, 0.003).estimate(near).mean[0] == 0.010
    with pytest.raises(ValueError, match="needs 'misalignment_E'"):
        CoarseToFine(_Fixed([0, 0, 0], target="misalignment"), None, 0.003)


class _Recording:
    """A stand-in model that always puts the head 1 mm from the bit, and notes how far off
    the controller said the bit could be before each scan."""

    def __init__(self):
        self.priors: list[float] = []

    def estimate(self, features):
        self.priors.append(float(features["prior_radius"]))
        return Estimate(mean=np.array([0.001, 0.0, 0.0]), std=np.zeros(3), spread=np.float64(0), mahalanobis=np.float64(0),
                        ood=np.bool_(False))


@pytest.mark.parametrize("trusted_turns", [2, None])
def test_turns_that_keep_failing_where_the_fine_model_put_the_bit_hand_the_next_scan_back(trusted_turns):
    """The head 8 mm away and a model that says 1 mm: every turn fails. After ``trusted_turns``
    of them where the bit had been re-aligned, the next scan is asked with no prior again;
    with none (the default), the fine model keeps judging."""
    model = _Recording()
    # Short turns: the test counts them, it does not need them to seat a head.
    strategy = ScanTurnConfig(trusted_turns=trusted_turns, touch_off=False, turn_duration=1.0, drop_duration=0.2)
    simulator = FasteningSimulator(SCENARIO, FasteningConfig(strategy=strategy, max_attempts=3), model)
    result = simulator.run(FasteningTrial(0, SCREW, SCREW + PlanarPose(x=-0.008)))
    assert not result.success and result.attempts == 3 and all(a.turned for a in result.attempt_log)
    priors = model.priors
    assert priors[0] == math.inf and strategy.fine_range in priors  # the first scan knows nothing; re-aligned, the fine range
    assert (math.inf in priors[1:]) == (trusted_turns == 2), priors


@pytest.mark.parametrize("now", [False, True], ids=["the turn as it was", "slid onto the head, then turned stiffly"])
def test_a_bit_resting_a_little_off_the_head_is_slid_onto_it_and_turned_without_walking_off(fastening, now):
    # 2.3 mm off at -20 deg: the clearance alone does not take the offset up, and a pressed
    # turn at the configured stiffness drags the rim across the head's edge; slid lightly
    # onto the head first and turned with the lateral stiffness raised, the bit fastens in
    # the one descent.
    simulator, oracle = fastening
    strategy = ScanTurnConfig() if now else ScanTurnConfig(slide_within=0.0, turn_stiffness_scale=1.0)
    turning = FasteningSimulator(SCENARIO, FasteningConfig(strategy=strategy), oracle)
    result = _run((turning, oracle), (1.6, -1.6, -20.0))
    assert result.success and result.peak_force < 40.0, result.to_dict()
    assert result.attempt_log[0].turned
    assert result.attempts == (1 if now else 2), result.to_dict()
    _assert_seated_on_the_head(turning, SCREW)



class _Scaled:
    """The true misalignment in the estimate's frame with its x-y times ``gain``, in the right
    direction: the fine model reads a bit beyond its range short (4-7 mm as 2-3 mm, the
    demo-sized models in the realistic cell) and one near the head long."""

    def __init__(self, true_pose, gain):
        self.oracle, self.gain = OraclePredictor(true_pose, "misalignment_E"), gain

    def estimate(self, features):
        said = self.oracle.estimate(features)
        return Estimate(mean=np.array([self.gain * said.mean[0], self.gain * said.mean[1], said.mean[2]]), std=said.std,
                        spread=said.spread, mahalanobis=said.mahalanobis, ood=said.ood)


@pytest.mark.parametrize("rescans", [0, 2], ids=["one slide", "slides checked by rescans"])
def test_a_slide_read_short_is_checked_by_another_scan_and_finished(rescans):
    # 4.8 mm off at -20 deg on a head tilted 1.7 deg, friction 0.8 (the realistic cell's
    # upper end), read as 2.4 mm: one slide leaves the bit beyond the socket's play and
    # the turn fails; a scan after each long slide reads what is left, and the bit
    # fastens in the one descent. (Nominally the turn walks it on either way.)
    reads_short = _Scaled(SCREW, 0.5)
    cell = apply_overrides(SCENARIO, ["contact.static_friction=0.8", "contact.dynamic_friction=0.8"])
    simulator = FasteningSimulator(cell, FasteningConfig(strategy=ScanTurnConfig(rescans=rescans)), reads_short)
    simulator.robot.use_world(WorldDraw(cell, screw_tilt=(0.03, 0.0)))
    simulator.robot.place_screw(SCREW)
    misaligned = SCREW + PlanarPose(x=0.0034, y=-0.0034, theta=math.radians(-20.0))
    result = simulator.loop.run(FasteningTrial(0, SCREW, misaligned))
    assert result.success and result.peak_force < 40.0, result.to_dict()
    assert result.attempt_log[0].turned
    assert (result.attempts == 1) == (rescans > 0), result.to_dict()
    _assert_seated_on_the_head(simulator, SCREW)


class _ExactArm:
    """A stand-in robot whose tip is wherever its reference puts it, with a probe whose
    head drops in on a turn begun within the socket's radial play of it: the strategy's
    decisions alone, on no physics."""

    def __init__(self, p_WT, head):
        self.belief = SurfaceBelief.of(SCENARIO)
        self.X_cmd = RigidTransform(np.array([*p_WT, self.belief.head_top]))  # resting on the head
        fastener = SCENARIO.fastener
        self.play = (fastener.socket_across_flats - fastener.head_across_flats) / math.sqrt(3.0)
        self.head, self.time, self.reference, self.turned_at = np.array(head), 0.0, None, []

    # Robot
    def commanded_pose(self):
        return self.X_cmd

    tip_pose = commanded_pose

    def follow(self, reference):
        self.reference = reference

    def advance_to(self, t, poll_period=None):
        self.X_cmd = self.reference.trajectory.pose(min(t, self.reference.end_time))
        self.time = t
        return True

    def aborted(self):
        return False

    # Probe
    scenario = SCENARIO

    def scan(self, yaw, config):
        return np.zeros(19)

    def is_engaged(self):
        return bool(self.turned_at) and float(np.linalg.norm(self.turned_at[-1] - self.head)) < self.play

    def settle(self, deadline):
        self.time = deadline


@pytest.mark.parametrize("rescans", [0, 2], ids=["one slide", "rescans"])
@pytest.mark.parametrize("gain", [0.5, 2.0], ids=["read short", "read long"])
def test_rescans_bring_the_bit_onto_the_head_whether_the_scan_reads_short_or_long(gain, rescans):
    # 2.4 mm off after a re-alignment. Read short, each rescan reads what is left and the
    # slides close in; read long, the rescan from beyond the head points back, and the bit
    # goes halfway between the two estimates, which straddle the head. One slide leaves
    # it 1.2 or 2.4 mm off, beyond the socket's play.
    head, bit = (0.0, 0.0), (0.0024, 0.0)
    arm = _ExactArm(bit, head)
    turn = ScanTurnTrial._turn

    def turn_noting_where(self, direction, turns=1.0):
        arm.turned_at.append(arm.X_cmd.translation()[:2].copy())
        return turn(self, direction, turns)

    config = FasteningConfig(strategy=ScanTurnConfig(touch_off=False, rescans=rescans))
    trial = ScanTurnTrial(TrialContext(arm, arm, _Scaled(PlanarPose(x=head[0], y=head[1]), gain), config), config.strategy, PlanarPose(x=bit[0]))
    trial.prior_radius = config.strategy.fine_range  # as after a re-alignment
    record = AttemptRecord(estimate=(*bit, 0.0), wrench=(0.0,) * 6, engaged=False, peak_force=8.0, aborted=False, landed="head")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ScanTurnTrial, "_turn", turn_noting_where)
        trial.correct(PlanarPose(x=bit[0]), record, None)
    assert record.turned and record.engaged == (rescans > 0), arm.turned_at
    if rescans and gain > 1.0:  # halfway between estimates that straddle the head by as much: on it
        assert np.linalg.norm(arm.turned_at[0] - np.array(head)) < 1e-6
