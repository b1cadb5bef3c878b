"""The closed fastening loop: probe, predict, raise, re-align, retry.

Each attempt starts at rest at the standoff over the current estimate and runs the
probe's own contact phase and settle, so the model is asked about exactly the
contact it was trained on. After a miss the bit rises straight up, moves and turns
to the corrected estimate, and comes down to the standoff, all with minimum-jerk
moves inside the configured speed and acceleration limits. A descent whose force
passes the limit is aborted (the accommodation controller stops advancing) and
counts as an attempt.

:class:`FasteningLoop` runs on any :class:`forcealign.control.robot.Robot`: the Drake
simulation (``forcealign.fasten.simulation.FasteningSimulator`` stands the screw where
the trial says first) or a robot over LCM (:class:`forcealign.robot.lcm.LcmRobot`); it
imports neither. The controller's knowledge: the estimate, the wrist wrench, joint
angles and tip pose, and its own commands. The true pose, where there is one, only
names the cause of a failure once a trial is over (:func:`diagnose`).
"""

from __future__ import annotations

import math
import time

from pydrake.math import RigidTransform

from forcealign.control.ik import IkFailure
from forcealign.control.probe import Probe
from forcealign.control.record import ProbeResult, describe_failure
from forcealign.control.robot import Robot
from forcealign.control.touch_off import TouchOffFailed
from forcealign.control.trajectory import PoseTrajectory, move_time
from forcealign.fasten import registry
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.predictors import Predictor
from forcealign.fasten.records import NAN3, AttemptRecord, FailureCause, FasteningTrial, TrialResult
from forcealign.fasten.strategies import Trial, TrialContext
from forcealign.geometry.hexagon import head_fits_socket
from forcealign.scenario import FastenerConfig, PlanarPose, ScenarioConfig


class FasteningLoop:
    """The loop on ``robot`` under ``scenario``'s probe protocol, with the strategy
    ``config`` names and ``predictor``; :meth:`run` runs one trial from wherever the arm is."""

    def __init__(self, robot: Robot, scenario: ScenarioConfig, config: FasteningConfig, predictor: Predictor):
        self.strategy = registry.of(config.strategy)
        self.strategy.check(scenario)
        self.robot = robot
        self.scenario = scenario
        self.config = config
        self.predictor = predictor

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
            true_pose=trial.true_pose.as_tuple() if trial.true_pose is not None else NAN3,
            initial_estimate=trial.estimate.as_tuple(),
            final_estimate=trial.estimate.as_tuple(),
        )
        # Each trial starts from the scenario's belief of the surface; a touch-off corrects it for this trial only.
        context = TrialContext(self.robot, Probe(self.robot, self.scenario), self.predictor, self.config)
        try:
            strategy = self.strategy.start(context, trial.estimate)
            with self.robot.recording():
                estimate = self._fasten(trial.estimate, result, strategy, context)
            if not result.success:
                aborted_only = all(a.aborted for a in result.attempt_log)
                if aborted_only:
                    result.failure_cause = "force_limit"
                elif trial.true_pose is not None:
                    result.failure_cause = diagnose(trial, strategy.judged(estimate, trial.true_pose), self.scenario.fastener)
                else:  # a robot's trial: nobody knows where the screw really was
                    result.failure_cause = "out_of_attempts"
        except TouchOffFailed as exc:  # the controller's refusal, not a broken simulation
            result.error, result.failure_cause = describe_failure(exc), "surface_not_found"
        except (RuntimeError, IkFailure) as exc:
            result.status, result.error, result.failure_cause = "failed", describe_failure(exc), "simulation_failure"
        result.peak_force = context.probe.peak_force()
        started = context.trial_started
        result.sim_time = self.robot.time - started if math.isfinite(started) else 0.0
        result.compute_time = time.perf_counter() - start
        return result

    def _fasten(self, estimate: PlanarPose, result: TrialResult, strategy: Trial, context: TrialContext) -> PlanarPose:
        """Attempts until engaged, out of attempts or out of places to look; returns the last estimate."""
        robot, config, probe = self.robot, self.config, context.probe
        followed = probe.start(probe.plan(estimate), config.force_limit)  # the first attempt is a probe
        context.trial_started, descent_end = followed.start_time, followed.end_time
        if config.tare_window > 0.0:
            # The descent's first readings, in free space over the standoff, zero the sensor.
            # (The simulation reads from where it picks the descent up, 2 mm over the head.)
            descent_start = descent_end - probe.contact_duration
            robot.advance_to(max(robot.time, descent_start) + config.tare_window)
            first = robot.wrench_history(descent_start)[0]
            if not len(first):
                raise RuntimeError("no wrench readings at the start of the first descent to tare the sensor on")
            robot.tare(float(first[0]), float(first[0]) + config.tare_window)
        tare_skipped = False
        for attempt in range(1, config.max_attempts + 1):
            result.attempts = attempt
            record, reading = self._attempt(context, estimate, descent_end)
            record.tare_skipped = tare_skipped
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
                tare_skipped = not self._reposition(context.probe, estimate)
                descent_end = robot.time + context.probe.contact_duration
        return estimate

    def _attempt(self, context: TrialContext, estimate: PlanarPose, descent_end: float) -> tuple[AttemptRecord, ProbeResult]:
        """A descent already planned to end at ``descent_end``, then the settle; measured like a probe."""
        robot, probe = self.robot, context.probe
        started = context.attempt_started = robot.time
        completed = robot.advance_to(descent_end, poll_period=self.config.poll_period)
        if completed:
            probe.settle(robot.time + self.scenario.probe.settle_duration)
            # The limit latches on any step, the settle's included.
            completed = not robot.aborted()
        reading = ProbeResult(
            status="ok", error="", screw_pose=NAN3, estimated_pose=estimate.as_tuple(), misalignment=NAN3
        )
        probe.measure(reading, since=started)
        tip_z = reading.tip_position[2]
        belief = probe.belief
        record = AttemptRecord(
            estimate=estimate.as_tuple(),
            wrench=reading.wrench,
            engaged=completed and reading.engaged,
            peak_force=reading.peak_force,
            aborted=not completed,
            landed="seated" if belief.is_engaged(tip_z) else ("surface" if belief.landed_beside(tip_z) else "head"),
        )
        return record, reading

    def _reposition(self, probe: Probe, estimate: PlanarPose) -> bool:
        """Up, across and down to the standoff over ``estimate``, then the contact phase
        is queued. Planned in two parts: the command only follows the reference's
        displacements, so the second part starts from wherever the rise really ended.
        Returns False where a re-tare was due and skipped (the bit held off its command)."""
        robot, config = self.robot, self.config
        X_now = robot.commanded_pose()
        X_raised = RigidTransform(X_now.rotation(), [*X_now.translation()[:2], probe.belief.head_top + config.raise_height])
        rise = move_time(X_now, X_raised, config)
        robot.follow(PoseTrajectory(X_now, start_time=robot.time).then_move_to(X_raised, rise))
        robot.advance_to(robot.time + rise)

        X_now = robot.commanded_pose()
        X_standoff, X_end = probe.contact_phase(estimate)
        X_over = RigidTransform(X_standoff.rotation(), [*X_standoff.translation()[:2], X_now.translation()[2]])
        across, down = move_time(X_now, X_over, config), move_time(X_over, X_standoff, config)
        trajectory = PoseTrajectory(X_now, start_time=robot.time)
        for X_target, duration in ((X_over, across), (X_standoff, down)):
            if duration > 0.0:
                trajectory.then_move_to(X_target, duration)
        if config.dwell > 0.0:
            trajectory.then_hold(config.dwell)
        trajectory.then_move_to(X_end, probe.contact_duration)
        robot.follow(trajectory)
        robot.advance_to(trajectory.end_time - probe.contact_duration)
        # At rest at the end of the dwell, in free space over the head: the tare. A bit
        # that wedged on the head (a tilted head can hold a socket part-way down at a wrong
        # yaw) is dragged along below its command instead, held against the arm's pull; a
        # tare there would zero that pull (13 N measured), and the next force-regulated
        # motion would climb away from the head. So the tare is taken only where the tip
        # follows its command within free_space_lag, and the last one stands otherwise.
        if config.tare_window == 0.0:
            return True
        if _lag(robot) > config.free_space_lag:
            return False
        robot.tare(robot.time - config.tare_window, robot.time)
        return True


def _lag(robot: Robot) -> float:
    """How far (m) the tip is from its command: a few tenths of a millimetre at rest in free space."""
    return math.dist(robot.tip_pose().translation(), robot.commanded_pose().translation())


def diagnose(trial: FasteningTrial, final_estimate: PlanarPose, fastener: FastenerConfig) -> FailureCause:
    """Why a trial that ran out of attempts failed, judged with the true pose (which
    only the evaluation has): the model's last estimate would not fit the head
    ('model_inaccuracy'), or it would and the bit still did not engage ('out_of_attempts')."""
    true = trial.true_pose
    assert true is not None, "only a trial with a known true pose can be diagnosed"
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
