"""The closed fastening loop in simulation: probe, predict, raise, re-align, retry.

Each attempt starts at rest at the standoff over the current estimate and runs the
probe's own contact phase and settle, so the model is asked about exactly the
contact it was trained on. After a miss the bit rises straight up, moves and turns
to the corrected estimate, and comes down to the standoff, all with minimum-jerk
moves inside the configured speed and acceleration limits. A descent whose force
passes the limit is aborted (the accommodation controller stops advancing) and
counts as an attempt.

The controller's knowledge: the estimate, the wrist wrench, joint angles and tip
pose, and its own commands. The true pose only places the screw in the plant and,
once a trial is over, names the cause of a failure (:func:`diagnose`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.control.ik import IkFailure
from forcealign.control.search import ForceRegulated
from forcealign.control.trajectory import PoseTrajectory, rotation_error
from forcealign.fasten.config import FasteningConfig, ScanTurnConfig, move_duration
from forcealign.fasten.records import AttemptRecord, FasteningTrial, TrialResult
from forcealign.geometry.hexagon import head_fits_socket
from forcealign.scenario import FastenerConfig, PlanarPose, ScenarioConfig
from forcealign.sim.episode import ProbeResult, ProbeSimulator, describe_failure, in_frame_of



def _fill_lost_tilts(scan: np.ndarray) -> np.ndarray:
    """A tilt that lifted off the head's edge located nothing (NaN); the contact is
    then best placed where the other tilts found it."""
    tilts = scan[1:].reshape(-1, 3).copy()
    lost = ~np.isfinite(tilts[:, :2]).all(axis=1)
    if lost.any() and not lost.all():
        tilts[lost, :2] = tilts[~lost, :2].mean(axis=0)
    return np.concatenate([scan[:1], tilts.ravel()])


class FasteningSimulator:
    """Built once (diagram and predictor); :meth:`run` resets it per trial."""

    def __init__(self, scenario: ScenarioConfig, config: FasteningConfig, predictor, meshcat: Meshcat | None = None):
        if config.scan_turn is not None and scenario.probe.scan is None:
            raise ValueError(
                "fastening.scan_turn needs a scan: the scenario's probe.scan is null (use the scenario "
                "the scan models were trained in, whose probe.scan is set)"
            )
        self.scenario = scenario
        self.config = config
        self.predictor = predictor
        self.probe = ProbeSimulator(scenario, meshcat=meshcat)

    def run(self, trial: FasteningTrial) -> TrialResult:
        start = time.perf_counter()
        result = TrialResult(
            trial_id=trial.trial_id,
            status="ok",
            error="",
            success=False,
            attempts=0,
            peak_force=0.0,
            failure_cause="",
            ood_attempts=0,
            true_pose=trial.true_pose.as_tuple(),
            initial_estimate=trial.estimate.as_tuple(),
            final_estimate=trial.estimate.as_tuple(),
        )
        try:
            with self.probe.recording():
                estimate = self._fasten(trial.true_pose, trial.estimate, result)
            if not result.success:
                aborted_only = all(a.aborted for a in result.attempt_log)
                if self.config.scan_turn is not None:
                    # Scan and turn never estimates the yaw (the turn finds it): judge its last
                    # estimate on x-y alone, after the trial, as diagnose always is.
                    estimate = PlanarPose(x=estimate.x, y=estimate.y, theta=trial.true_pose.theta)
                result.failure_cause = "force_limit" if aborted_only else diagnose(trial, estimate, self.scenario.fastener)
        except (RuntimeError, IkFailure) as exc:
            result.status, result.error, result.failure_cause = "failed", describe_failure(exc), "simulation_failure"
        result.peak_force = self.probe.peak_force()
        result.sim_time = self.probe.time
        result.compute_time = time.perf_counter() - start
        return result

    def _fasten(self, true_pose: PlanarPose, estimate: PlanarPose, result: TrialResult) -> PlanarPose:
        """Attempts until engaged, out of attempts or, for scan and turn, out of places to
        look; returns the last estimate."""
        probe, config = self.probe, self.config
        correct = self._correct if config.scan_turn is None else self._scan_and_turn(estimate, config.scan_turn)
        probe.reset(true_pose, probe.plan(estimate), config.force_limit)
        descent_end = self.scenario.probe.descent_duration  # the first attempt is exactly a probe
        for attempt in range(1, config.max_attempts + 1):
            result.attempts = attempt
            record, reading = self._attempt(estimate, descent_end)
            result.attempt_log.append(record)
            if not (record.engaged or record.aborted):
                corrected = correct(estimate, record, reading)
                if corrected is None:
                    break
                estimate = corrected
                if not record.engaged:  # scan and turn can engage while correcting
                    result.ood_attempts += int(record.ood)
            if record.engaged:
                result.success = True
                break
            result.final_estimate = estimate.as_tuple()
            if attempt < config.max_attempts:
                self._reposition(estimate)
                descent_end = probe.time + probe.contact_duration
        return estimate

    def _scan_and_turn(self, first: PlanarPose, strategy: ScanTurnConfig):
        """One trial's scan-and-turn correction: a function like :meth:`_correct`, which
        may also engage the bit by turning it (setting ``record.engaged``) and returns
        None once a miss has tried every corner. It remembers the corners tried and how
        far off the estimate can be before each scan: the noise on the first descent and
        after a miss, the fine range once a prediction has re-aligned it."""
        misses = iter(strategy.miss_offsets)
        prior = math.inf

        def correct(estimate: PlanarPose, record: AttemptRecord, reading: ProbeResult) -> PlanarPose | None:
            nonlocal prior
            if record.landed == "surface":
                corner = next(misses, None)
                if corner is None:
                    return None
                prior = math.inf
                return PlanarPose(x=first.x + corner[0], y=first.y + corner[1], theta=first.theta)
            head, offset = self._locate(estimate.theta, record, prior)
            # After a re-alignment the head is near whatever the scan says: a wedged
            # corner (13-17 deg) reads like nothing the models saw, and a turn that
            # fails costs seconds, a wrong re-alignment a descent.
            if strategy.turn and (offset <= strategy.turn_within or prior <= strategy.fine_range):
                record.turned = True
                direction = -math.copysign(1.0, record.correction[2])
                # A turn that ends without the head dropping in turns back, which passes
                # every rotation again (a wedged corner can give way the other way) and
                # leaves the bit level at its old yaw for the next scan.
                if self._turn(strategy, direction) or (not self._aborted() and self._turn(strategy, -direction)):
                    record.engaged = True
                    return estimate
                record.aborted = self._aborted()
                if not record.aborted:
                    head, _ = self._locate(estimate.theta, record, strategy.fine_range)
            prior = strategy.fine_range
            return PlanarPose(x=head.x, y=head.y, theta=estimate.theta)

        return correct

    def _locate(self, yaw: float, record: AttemptRecord, prior_radius: float) -> tuple[PlanarPose, float]:
        """Scan from rest at ``yaw`` and ask the model where the head is. Returns the
        head's estimated x-y (and ``yaw``) and its distance from the bit axis. The scan
        reads the head from where the bit really is, so the offset is taken from the
        measured tip (joint angles and kinematics), not from the command, which friction
        can leave a millimetre away after a turn. ``prior_radius`` is how far off the
        bit can be as far as the controller knows."""
        p_WT = self.probe.tip_pose().translation()
        bit = PlanarPose(x=float(p_WT[0]), y=float(p_WT[1]), theta=yaw)
        features = _fill_lost_tilts(self.probe.scan(yaw, self.scenario.probe.scan))
        said = self.predictor.estimate(
            {"scan": features, "estimated_pose": np.array(bit.as_tuple()), "prior_radius": np.float64(prior_radius)}
        )
        offset_E = np.array(said.mean[:2], dtype=float)
        if not np.all(np.isfinite(offset_E)):  # no tilt touched anything: nothing to go on
            offset_E[:] = 0.0
        limit = self.config.max_correction[0]
        if math.hypot(*offset_E) > limit:
            offset_E *= limit / math.hypot(*offset_E)
        offset_W = in_frame_of(PlanarPose(theta=-yaw), offset_E)
        record.correction = (float(offset_W[0]), float(offset_W[1]), float(said.mean[2]))
        record.spread, record.ood = float(said.spread), record.ood or bool(said.ood)
        head = PlanarPose(x=bit.x - float(offset_W[0]), y=bit.y - float(offset_W[1]), theta=yaw)
        return head, float(math.hypot(*offset_W))

    def _aborted(self) -> bool:
        return self.probe.scene.accommodation.aborted(self.probe.accommodation_context)

    def _turn(self, strategy: ScanTurnConfig, direction: float) -> bool:
        """Turn the bit in place about its axis under a regulated axial force until the
        head drops into the socket (True) or the turn ends (False); then settle."""
        probe = self.probe
        accommodation, context = probe.scene.accommodation, probe.accommodation_context
        X_start = accommodation.commanded_pose(context)
        R_end = RotationMatrix.MakeZRotation(direction * strategy.turn_angle).multiply(X_start.rotation())
        turn = (
            PoseTrajectory(X_start, start_time=probe.time)
            .then_move_to(RigidTransform(R_end, X_start.translation()), strategy.turn_duration)
            .then_hold(strategy.drop_duration)
        )
        accommodation.set_trajectory(context, ForceRegulated(turn, strategy.axial))
        engaged = False
        while not engaged and probe.time < turn.end_time - 1e-9:
            if not probe.advance_to(min(probe.time + self.config.poll_period, turn.end_time), self.config.poll_period):
                return False
            engaged = probe.is_engaged(probe.tip_pose().translation()[2])
        if engaged:
            hold = PoseTrajectory(accommodation.commanded_pose(context), start_time=probe.time).then_hold(
                self.scenario.probe.settle_duration
            )
            accommodation.set_trajectory(context, ForceRegulated(hold, strategy.axial))
            probe.settle(probe.time + self.scenario.probe.settle_duration)
            engaged = probe.is_engaged(probe.tip_pose().translation()[2]) and not accommodation.aborted(context)
        return engaged

    def _attempt(self, estimate: PlanarPose, descent_end: float) -> tuple[AttemptRecord, ProbeResult]:
        """A descent already planned to end at ``descent_end``, then the settle; measured like a probe."""
        probe = self.probe
        started = probe.time
        completed = probe.advance_to(descent_end, poll_period=self.config.poll_period)
        if completed:
            probe.settle(probe.time + self.scenario.probe.settle_duration)
            # The limit latches on any step, the settle's included.
            completed = not probe.scene.accommodation.aborted(probe.accommodation_context)
        reading = ProbeResult(
            status="ok", error="", screw_pose=(math.nan,) * 3, estimated_pose=estimate.as_tuple(), misalignment=(math.nan,) * 3
        )
        probe.measure(reading, since=started)
        tip_z = reading.tip_position[2]
        record = AttemptRecord(
            estimate=estimate.as_tuple(),
            wrench=reading.wrench,
            engaged=completed and reading.engaged,
            peak_force=reading.peak_force,
            aborted=not completed,
            landed="seated" if probe.is_engaged(tip_z) else ("surface" if probe.landed_beside(tip_z) else "head"),
        )
        return record, reading

    def _correct(self, estimate: PlanarPose, record: AttemptRecord, reading: ProbeResult) -> PlanarPose:
        """The model says the estimate is off by m, so the screw is at estimate - m."""
        said = self.predictor.estimate(
            {
                "wrench": np.asarray(reading.wrench),
                "q": np.asarray(reading.q),
                "tip_position": np.asarray(reading.tip_position),
                "tip_quaternion": np.asarray(reading.tip_quaternion),
                "estimated_pose": np.asarray(estimate.as_tuple()),
            }
        )
        mean = np.array(said.mean, dtype=float)
        limit_xy, limit_theta = self.config.max_correction
        lateral = float(np.hypot(mean[0], mean[1]))
        if lateral > limit_xy:
            mean[:2] *= limit_xy / lateral
        mean[2] = float(np.clip(mean[2], -limit_theta, limit_theta))
        record.correction = (float(mean[0]), float(mean[1]), float(mean[2]))
        record.spread = float(said.spread)
        record.ood = bool(said.ood)
        return PlanarPose(x=estimate.x - mean[0], y=estimate.y - mean[1], theta=estimate.theta - mean[2])

    def _reposition(self, estimate: PlanarPose) -> None:
        """Up, across and down to the standoff over ``estimate``, then the contact phase
        is queued. Planned in two parts: the command only follows the reference's
        displacements, so the second part starts from wherever the rise really ended."""
        probe, config = self.probe, self.config
        accommodation, context = probe.scene.accommodation, probe.accommodation_context
        X_now = accommodation.commanded_pose(context)
        X_raised = RigidTransform(X_now.rotation(), [*X_now.translation()[:2], probe.head_top + config.raise_height])
        rise = self._move_time(X_now, X_raised)
        accommodation.set_trajectory(context, PoseTrajectory(X_now, start_time=probe.time).then_move_to(X_raised, rise))
        probe.advance_to(probe.time + rise)

        X_now = accommodation.commanded_pose(context)
        X_standoff, X_end = probe.contact_phase(estimate)
        X_over = RigidTransform(X_standoff.rotation(), [*X_standoff.translation()[:2], X_now.translation()[2]])
        across, down = self._move_time(X_now, X_over), self._move_time(X_over, X_standoff)
        trajectory = PoseTrajectory(X_now, start_time=probe.time)
        for X_target, duration in ((X_over, across), (X_standoff, down)):
            if duration > 0.0:
                trajectory.then_move_to(X_target, duration)
        if config.dwell > 0.0:
            trajectory.then_hold(config.dwell)
        trajectory.then_move_to(X_end, probe.contact_duration)
        accommodation.set_trajectory(context, trajectory)
        probe.advance_to(trajectory.end_time - probe.contact_duration)

    def _move_time(self, X_from: RigidTransform, X_to: RigidTransform) -> float:
        config = self.config
        distance = float(np.linalg.norm(X_to.translation() - X_from.translation()))
        angle = float(np.linalg.norm(rotation_error(X_to.rotation(), X_from.rotation())))
        return max(
            move_duration(distance, config.max_speed, config.max_acceleration),
            move_duration(angle, config.max_angular_speed, config.max_angular_acceleration),
        )


def diagnose(trial: FasteningTrial, final_estimate: PlanarPose, fastener: FastenerConfig) -> str:
    """Why a trial that ran out of attempts failed, judged with the true pose (which
    only the evaluation has): the model's last estimate would not fit the head
    ('model_inaccuracy'), or it would and the bit still did not engage ('out_of_attempts')."""
    true = trial.true_pose
    c, s = math.cos(true.theta), math.sin(true.theta)
    ex, ey = final_estimate.x - true.x, final_estimate.y - true.y
    fits = head_fits_socket(
        fastener.head_across_flats,
        fastener.socket_across_flats,
        c * ex + s * ey,
        -s * ex + c * ey,
        final_estimate.theta - true.theta,
    )
    return "out_of_attempts" if fits else "model_inaccuracy"
