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
from pydrake.math import RigidTransform

from forcealign.control.ik import IkFailure
from forcealign.control.trajectory import PoseTrajectory, rotation_error
from forcealign.fasten import registry
from forcealign.fasten.config import FasteningConfig, move_duration
from forcealign.fasten.records import AttemptRecord, FasteningTrial, TrialResult
from forcealign.fasten.strategies import Trial
from forcealign.geometry.hexagon import head_fits_socket
from forcealign.scenario import FastenerConfig, PlanarPose, ScenarioConfig
from forcealign.sim.episode import ProbeResult, ProbeSimulator, describe_failure


class FasteningSimulator:
    """Built once (diagram and predictor); :meth:`run` resets it per trial."""

    def __init__(self, scenario: ScenarioConfig, config: FasteningConfig, predictor, meshcat: Meshcat | None = None):
        self.strategy = registry.of(config.strategy)
        self.strategy.check(scenario)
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
            strategy = self.strategy.start(self, trial.estimate)
            with self.probe.recording():
                estimate = self._fasten(trial.true_pose, trial.estimate, result, strategy)
            if not result.success:
                aborted_only = all(a.aborted for a in result.attempt_log)
                estimate = strategy.judged(estimate, trial.true_pose)
                result.failure_cause = "force_limit" if aborted_only else diagnose(trial, estimate, self.scenario.fastener)
        except (RuntimeError, IkFailure) as exc:
            result.status, result.error, result.failure_cause = "failed", describe_failure(exc), "simulation_failure"
        result.peak_force = self.probe.peak_force()
        result.sim_time = self.probe.time
        result.compute_time = time.perf_counter() - start
        return result

    def _fasten(self, true_pose: PlanarPose, estimate: PlanarPose, result: TrialResult, strategy: Trial) -> PlanarPose:
        """Attempts until engaged, out of attempts or out of places to look; returns the last estimate."""
        probe, config = self.probe, self.config
        probe.reset(true_pose, probe.plan(estimate), config.force_limit)
        descent_end = self.scenario.probe.descent_duration  # the first attempt is exactly a probe
        for attempt in range(1, config.max_attempts + 1):
            result.attempts = attempt
            record, reading = self._attempt(estimate, descent_end)
            result.attempt_log.append(record)
            if not (record.engaged or record.aborted):
                corrected = strategy.correct(estimate, record, reading)
                if corrected is None:
                    break
                estimate = corrected
                if not record.engaged:  # a strategy can engage while correcting (scan and turn's turn)
                    result.ood_attempts += int(record.ood)
            if record.engaged:
                result.success = True
                break
            result.final_estimate = estimate.as_tuple()
            if attempt < config.max_attempts:
                self._reposition(estimate)
                descent_end = probe.time + probe.contact_duration
        return estimate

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
