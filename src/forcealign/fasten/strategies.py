"""Fastening strategies: what the loop does after a descent that did not engage.

A strategy is built once from its config (``forcealign.fasten.registry.load``) and
starts one :class:`Trial` per fastening trial; the trial keeps that trial's state
in named fields and answers :meth:`Trial.correct` after each failed descent with
the next estimate (or ``None``: nowhere left to look). The loop itself (descend,
settle, raise, re-align) is :class:`forcealign.fasten.loop.FasteningLoop` and knows
nothing of the strategy beyond this interface. A strategy sees the loop only through
its :class:`TrialContext` (the robot, the probe's motions with the trial's surface
belief, the predictor, the limits and when the current attempt began), and moves the
arm only through that :class:`forcealign.control.robot.Robot`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import ClassVar, Protocol

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from forcealign.control.probe import Probe, SurfaceBelief
from forcealign.control.record import ProbeResult, in_frame_of
from forcealign.control.robot import Robot
from forcealign.control.search import ForceRegulated
from forcealign.control.touch_off import HeadInTheWay, touch_surface
from forcealign.control.trajectory import PoseTrajectory, move_duration, move_time
from forcealign.fasten.config import FasteningConfig, PaperConfig, ScanTurnConfig, StrategyConfig, StrategyName
from forcealign.fasten.predictors import Predictor
from forcealign.fasten.records import AttemptRecord
from forcealign.geometry.hexagon import circumradius
from forcealign.learn.features import Target
from forcealign.scenario import PlanarPose, ScenarioConfig


@dataclass
class TrialContext:
    """What a strategy may use during one trial: the robot, the probe's motions with this
    trial's surface belief (a touch-off replaces ``probe``), the predictor, the loop's
    limits (``config``: force limit, poll period, largest correction), and the robot
    times the trial's first descent and the current attempt's descent began at."""

    robot: Robot
    probe: Probe
    predictor: Predictor
    config: FasteningConfig
    trial_started: float = math.nan
    attempt_started: float = math.nan


class Trial(Protocol):
    def correct(self, estimate: PlanarPose, record: AttemptRecord, reading: ProbeResult) -> PlanarPose | None:
        """The next estimate after ``record`` missed; may set ``record.engaged`` (the bit
        engaged while correcting) or ``record.aborted``; None ends the trial."""

    def judged(self, estimate: PlanarPose, true_pose: PlanarPose) -> PlanarPose:
        """The estimate a failure is diagnosed with, once the trial is over."""


class Strategy(ABC):
    """What follows a descent that did not engage, built once from its config; named in
    ``forcealign.fasten.registry``. ``target`` is what its models predict, ``needs_scan``
    whether its scenario must record a tilt scan."""

    name: ClassVar[StrategyName]
    Config: ClassVar[type[PaperConfig | ScanTurnConfig]]
    target: ClassVar[Target]
    needs_scan: ClassVar[bool]
    config: StrategyConfig

    def __init__(self, config: StrategyConfig):
        self.config = config

    def check(self, scenario: ScenarioConfig) -> None:
        """Refuse (ValueError) a scenario the strategy cannot run in (its config knows which)."""
        self.config.check(scenario)

    @abstractmethod
    def start(self, context: TrialContext, first: PlanarPose) -> Trial:
        """One trial's state, from the controller's first estimate."""


def fill_lost_tilts(scan: np.ndarray) -> np.ndarray:
    """A tilt that lifted off the head's edge located nothing (NaN); the contact is
    then best placed where the other tilts found it."""
    tilts = scan[1:].reshape(-1, 3).copy()
    lost = ~np.isfinite(tilts[:, :2]).all(axis=1)
    if lost.any() and not lost.all():
        tilts[lost, :2] = tilts[~lost, :2].mean(axis=0)
    return np.concatenate([scan[:1], tilts.ravel()])


class PaperStrategy(Strategy):
    """The paper's loop: the model reads the settled wrench (and the pose inputs) and
    says how far the estimate is off; the bit re-aligns there and descends again."""

    name: ClassVar[StrategyName] = "paper"
    Config: ClassVar[type[PaperConfig | ScanTurnConfig]] = PaperConfig
    target: ClassVar[Target] = "misalignment"
    needs_scan: ClassVar[bool] = False
    config: PaperConfig

    def __init__(self, config: PaperConfig = PaperConfig()):
        self.config = config

    def start(self, context: TrialContext, first: PlanarPose) -> PaperTrial:
        return PaperTrial(context)


@dataclass
class PaperTrial:
    context: TrialContext

    def correct(self, estimate: PlanarPose, record: AttemptRecord, reading: ProbeResult) -> PlanarPose:
        """The model says the estimate is off by m, so the screw is at estimate - m."""
        context = self.context
        said = context.predictor.estimate(
            {
                "wrench": np.asarray(reading.wrench),
                "q": np.asarray(reading.q),
                "tip_position": np.asarray(reading.tip_position),
                "tip_quaternion": np.asarray(reading.tip_quaternion),
                "estimated_pose": np.asarray(estimate.as_tuple()),
            }
        )
        mean = np.array(said.mean, dtype=float)
        limit_xy, limit_theta = context.config.max_correction
        lateral = float(np.hypot(mean[0], mean[1]))
        if lateral > limit_xy:
            mean[:2] *= limit_xy / lateral
        mean[2] = float(np.clip(mean[2], -limit_theta, limit_theta))
        record.correction = (float(mean[0]), float(mean[1]), float(mean[2]))
        record.spread = float(said.spread)
        record.ood = bool(said.ood)
        return PlanarPose(x=estimate.x - mean[0], y=estimate.y - mean[1], theta=estimate.theta - mean[2])

    def judged(self, estimate: PlanarPose, true_pose: PlanarPose) -> PlanarPose:
        return estimate


class ScanTurnStrategy(Strategy):
    """Scan and turn (README "Unknown rotation"), for a screw whose rotation is unknown.

    After a descent that rests on the head, a tilt scan (the scenario's ``probe.scan``)
    tells the scan models where the head is. If they say the bit is nearly centred, or
    the descent followed a re-alignment, the bit slides onto the head (rescanned after a
    long slide) and turns in place under an axial force through a full period of the
    hexagon, and back past its start if the head did not drop in; otherwise it re-aligns
    in x-y only and descends again. After a descent that lands beside the head, the bit
    feels round for it at half its height; where that finds nothing, the configured
    offsets from the first estimate are tried in turn."""

    name: ClassVar[StrategyName] = "scan-turn"
    Config: ClassVar[type[PaperConfig | ScanTurnConfig]] = ScanTurnConfig
    target: ClassVar[Target] = "misalignment_E"
    needs_scan: ClassVar[bool] = True

    config: ScanTurnConfig

    def __init__(self, config: ScanTurnConfig = ScanTurnConfig()):
        self.config = config

    def start(self, context: TrialContext, first: PlanarPose) -> ScanTurnTrial:
        config = self.config
        if config.touch_off:
            context.probe = context.probe.believing(self._touch_off(context, first))
        return ScanTurnTrial(context, config, first)

    def _touch_off(self, context: TrialContext, first: PlanarPose) -> SurfaceBelief:
        """The surface as touched beside the head: each offset in turn until one is clear of
        it. A touch that felt something too high to be the believed surface is kept; when a
        second one agrees with it, the surface is that high, for one point (or one head)
        would not stand under both."""
        config = self.config
        high: list[float] = []
        for offset in config.touch_off_offsets:
            at = PlanarPose(x=first.x + offset[0], y=first.y + offset[1], theta=first.theta)
            try:
                return touch_surface(context.probe, at, config.touch_off_reach, config.axial.max_speed, context.config.force_limit)
            except HeadInTheWay as felt:
                agreeing = next((height for height in high if abs(height - felt.height) <= config.touch_off_agreement), None)
                if agreeing is not None:
                    return replace(context.probe.belief, surface_height=0.5 * (agreeing + felt.height))
                high.append(felt.height)
        believed = context.probe.belief.surface_height
        felt_mm = ", ".join(f"{1e3 * (height - believed):.1f}" for height in high)
        unconfirmed = (
            "no two agreed" if len(high) > 1 else "no second touch-off could confirm it"
        ) + f" within {1e3 * config.touch_off_agreement:.1f} mm"
        raise HeadInTheWay(
            f"every touch-off felt something too high to be the believed surface ({felt_mm} mm above it) and {unconfirmed} "
            "(strategy.touch_off_offsets, touch_off_agreement)",
            high[-1],
        )


# s: before a slide, for the force regulation to lift the command off the press (the arm
# gives about 2 mm at 8 N, the regulation moves it at most 8 mm/s); after it, for the
# lateral impedance to settle the tip on its command.
_SLIDE_LIGHTEN, _SLIDE_SETTLE = 0.3, 0.2
# m: how far outside the socket's reach of the head the sweep's second approach starts.
_SWEEP_CLEAR = 0.004


@dataclass
class ScanTurnTrial:
    """One trial of scan and turn: the first estimate (where the corners are looked for
    after a miss), how many of those corners were tried, and how far off the bit can be
    before the next scan as far as the controller knows (the noise range on a first
    descent and after a miss, the fine range once a prediction has re-aligned it)."""

    context: TrialContext
    config: ScanTurnConfig
    first: PlanarPose
    corners_tried: int = 0
    prior_radius: float = field(default=math.inf)
    failed_turns: int = 0  # turns in a row that failed where the fine model had put the bit
    swept: bool = False  # the sweep beside the head has run (once a trial)

    def correct(self, estimate: PlanarPose, record: AttemptRecord, reading: ProbeResult) -> PlanarPose | None:
        strategy = self.config
        if record.landed == "surface":
            self.prior_radius, self.failed_turns = math.inf, 0
            if strategy.sweep_radius is not None and not self.swept:
                self.swept = True
                found = self._sweep(strategy.sweep_radius)
                if found is not None:
                    head, crossed = found
                    # Two contacts put the head within the fine model's range: the next scan asks it.
                    self.prior_radius = strategy.fine_range if crossed else math.inf
                    return head
            if self.corners_tried == len(strategy.miss_offsets):
                return None
            corner = strategy.miss_offsets[self.corners_tried]
            self.corners_tried += 1
            return PlanarPose(x=self.first.x + corner[0], y=self.first.y + corner[1], theta=self.first.theta)
        prior = self._prior()
        head, offset = self._locate(estimate.theta, record, prior)
        # After a re-alignment the head is near whatever the scan says: a wedged corner
        # (13-17 deg) reads like nothing the models saw, and a turn that fails costs
        # seconds, a wrong re-alignment a descent.
        if strategy.turn and (offset <= strategy.turn_within or prior <= strategy.fine_range):
            record.turned = True
            direction = -math.copysign(1.0, record.correction[2])
            # Where the scan says the bit is off but close, it slides onto the head first: a
            # turn takes up only what the clearance allows.
            onto = self._slide_onto(estimate.theta, record, head)
            if onto is None:
                record.aborted = True  # the force limit stopped a slide: re-align to where the scan put the head
                self.prior_radius = strategy.fine_range
                return PlanarPose(x=head.x, y=head.y, theta=estimate.theta)
            head, slid = onto
            # A turn that ends without the head dropping in turns back through its start and
            # as far beyond: friction and the arm's damping leave the tool's yaw 20-50 deg
            # behind its command, so one turn can end short of the rotation the head needs,
            # on either side of the start (a wedged corner can also give way the other way).
            # The socket ends a period of the hexagon from where it began, for the next scan.
            if self._turn(direction) or (not self._aborted() and self._turn(-direction, 2.0)):
                record.engaged = True
                return PlanarPose(x=head.x, y=head.y, theta=estimate.theta) if slid else estimate
            record.aborted = self._aborted()
            self.failed_turns += int(prior <= strategy.fine_range)  # a turn where the fine model had put the bit
            if not record.aborted:
                head, _ = self._locate(estimate.theta, record, self._prior(strategy.fine_range))
        self.prior_radius = strategy.fine_range
        return PlanarPose(x=head.x, y=head.y, theta=estimate.theta)

    def _slide_onto(self, yaw: float, record: AttemptRecord, head: PlanarPose) -> tuple[PlanarPose, bool] | None:
        """Slide the bit onto ``head`` where it is at most ``slide_within`` away. A slide
        longer than ``rescan_beyond`` is checked by another scan from where it ended (the
        fine model reads a bit beyond its range as nearer than it is, in the right
        direction), and slid on to what that scan says, ``rescans`` times at most. A scan
        that sends the bit back the way it came says it passed the head: the head is then
        taken halfway between the two scans' estimates of it, and slid to without another
        scan. A bit held part-way down over the head (a wedged corner) is not slid: it
        would not follow. Returns where the head is believed to be and whether the bit
        slid; None where the force limit stopped a slide."""
        strategy = self.config
        slid = halfway = False
        for rescans_left in range(strategy.rescans, -1, -1):
            step = self._to(head)
            if not 0.0 < math.hypot(*step) <= strategy.slide_within or self._held():
                break
            if not self._slide_to(head):
                return None
            slid = True
            if halfway or math.hypot(*step) <= strategy.rescan_beyond or not rescans_left:
                break
            self._press()
            passed = head
            head, _ = self._locate(yaw, record, self._prior(strategy.fine_range))
            if float(self._to(head) @ step) < 0.0:  # passed it: the last slide, halfway between the two
                head = PlanarPose(x=0.5 * (passed.x + head.x), y=0.5 * (passed.y + head.y), theta=yaw)
                halfway = True
        return head, slid

    def _sweep(self, radius: float) -> tuple[PlanarPose, bool] | None:
        """The bit rests on the surface beside the head. Raised to half the head's height
        over the surface, it moves out to the circle of ``radius`` about the first estimate
        and around it until its side meets the head (the lateral force rises by
        ``sweep_force`` over what it read at rest there). The socket's outer hexagon
        touches the head at about the same distance each time (``reach``: the mean of flat
        on flat and corner on corner), so the head is first put that far past the tip,
        against the force; friction tilts that force towards the motion, by up to 45 deg.
        The bit then backs off, goes 50 deg around that estimate and comes in towards it
        until it meets the head again: the head is where circles of ``reach`` about the
        two contacts meet, on the side the forces point away from. Returns the estimate and
        whether it crossed two contacts at least 8 mm apart (then good to a millimetre or
        two), or None where the circle met nothing."""
        context = self.context
        robot, probe, limits = context.robot, context.probe, context.config
        fastener = probe.belief.fastener
        X_rest = robot.commanded_pose()
        p_WT = robot.tip_pose().translation()
        z = probe.belief.surface_height + 0.5 * fastener.head_height
        X_up = RigidTransform(X_rest.rotation(), np.array([p_WT[0], p_WT[1], z]))
        rise = PoseTrajectory(X_rest, start_time=robot.time).then_move_to(X_up, move_time(X_rest, X_up, limits)).then_hold(_SLIDE_LIGHTEN)
        robot.follow(rise)
        robot.advance_to(rise.end_time)
        baseline = robot.readings_between(robot.time - 0.5 * _SLIDE_LIGHTEN, robot.time)[:, :2].mean(axis=0)

        centre = np.array([self.first.x, self.first.y])
        out = p_WT[:2] - centre
        start = math.atan2(out[1], out[0]) if math.hypot(*out) > 1e-3 else math.pi / 4.0
        circle = [centre + radius * np.array([math.cos(a), math.sin(a)]) for a in start + np.radians(np.arange(0.0, 361.0, 30.0))]
        first = self._feel_along(circle, z, baseline)
        if first is None:
            return None
        p_W1, F_W1 = first
        outer, head_flats = fastener.socket_across_flats + 2.0 * fastener.socket_wall_thickness, fastener.head_across_flats
        reach = 0.5 * (0.5 * (outer + head_flats) + circumradius(outer) + circumradius(head_flats))
        n_1 = F_W1 / np.linalg.norm(F_W1)  # the force on the bit points away from the head
        head = p_W1 - reach * n_1
        around = [in_frame_of(PlanarPose(theta=-math.radians(angle)), n_1) for angle in (0.0, 25.0, 50.0)]
        # Out, around at a clearance, and in all the way to where the head was put.
        second = self._feel_along([head + (reach + _SWEEP_CLEAR) * n for n in around] + [head], z, baseline)
        crossed = False
        if second is not None:
            p_W2, F_W2 = second
            n_2 = F_W2 / np.linalg.norm(F_W2)
            chord = p_W2 - p_W1
            half = 0.5 * float(np.linalg.norm(chord))
            crossed = _SWEEP_CLEAR < half < reach
            if crossed:
                across = np.array([-chord[1], chord[0]]) / (2.0 * half)
                side = 1.0 if float(across @ (n_1 + n_2)) <= 0.0 else -1.0
                head = 0.5 * (p_W1 + p_W2) + side * math.sqrt(reach**2 - half**2) * across
            else:  # too close together to cross well: each contact's own estimate
                head = 0.5 * (p_W1 + p_W2) - 0.5 * reach * (n_1 + n_2)
        return PlanarPose(x=float(head[0]), y=float(head[1]), theta=self.first.theta), crossed

    def _feel_along(self, points: list[np.ndarray], z: float, baseline: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """Move through ``points`` (x-y, m, W) at height ``z`` until the lateral force rises
        by ``sweep_force`` over ``baseline``; then back off onto the tip where it stands.
        Returns the tip's x-y and the force there, or None at the end of the path."""
        context, strategy = self.context, self.config
        robot, probe, limits = context.robot, context.probe, context.config
        X_from = robot.commanded_pose()
        path = PoseTrajectory(X_from, start_time=robot.time)
        for p in points:
            X_to = RigidTransform(X_from.rotation(), np.array([p[0], p[1], z]))
            distance = float(np.linalg.norm(X_to.translation() - X_from.translation()))
            path.then_move_to(X_to, move_duration(distance, strategy.sweep_speed, limits.max_acceleration))
            X_from = X_to
        robot.follow(path)
        samples = probe.scenario.probe.read_samples
        while robot.time < path.end_time - 1e-9:
            robot.advance_to(min(robot.time + limits.poll_period, path.end_time))
            F_W = probe.reading(samples)[:2] - baseline
            if math.hypot(*F_W) > strategy.sweep_force:
                p_WT = robot.tip_pose().translation()
                X_here = RigidTransform(X_from.rotation(), np.array([p_WT[0], p_WT[1], z]))
                back = PoseTrajectory(robot.commanded_pose(), start_time=robot.time).then_move_to(X_here, _SLIDE_LIGHTEN)
                robot.follow(back)
                robot.advance_to(back.end_time)
                return p_WT[:2].copy(), F_W
        return None

    def _to(self, head: PlanarPose) -> np.ndarray:
        """From the measured tip to ``head`` (m, W, x-y)."""
        p_WT = self.context.robot.tip_pose().translation()
        return np.array([head.x - p_WT[0], head.y - p_WT[1]])

    def _held(self) -> bool:
        """The tip is a quarter of the socket's depth or more below the head's top: the
        socket is part-way over the head, held by it."""
        belief = self.context.probe.belief
        return bool(self.context.robot.tip_pose().translation()[2] < belief.head_top - 0.25 * belief.fastener.socket_depth)

    def _prior(self, near: float | None = None) -> float:
        """How far off the next scan may take the bit to be: ``near`` (default: what the last
        re-alignment left), unless ``trusted_turns`` turns in a row failed where the fine
        model put the bit; a bit resting on the head's edge far off reads to it like a
        centred one, so then the coarse model judges again, and the count starts over."""
        trusted = self.config.trusted_turns
        if trusted is not None and self.failed_turns >= trusted:
            self.failed_turns = 0
            return math.inf
        return self.prior_radius if near is None else near

    def judged(self, estimate: PlanarPose, true_pose: PlanarPose) -> PlanarPose:
        # Scan and turn never estimates the yaw (the turn finds it): its last estimate is
        # judged on x-y alone.
        return PlanarPose(x=estimate.x, y=estimate.y, theta=true_pose.theta)

    def _locate(self, yaw: float, record: AttemptRecord, prior_radius: float) -> tuple[PlanarPose, float]:
        """Scan from rest at ``yaw`` and ask the models where the head is. Returns the
        head's estimated x-y (and ``yaw``) and its distance from the bit axis. The scan
        reads the head from where the bit really is, so the offset is taken from the
        measured tip (joint angles and kinematics), not from the command, which friction
        can leave a millimetre away after a turn."""
        context = self.context
        probe = context.probe
        p_WT = context.robot.tip_pose().translation()
        bit = PlanarPose(x=float(p_WT[0]), y=float(p_WT[1]), theta=yaw)
        scan = probe.scenario.probe.scan
        assert scan is not None, "ScanTurnStrategy.check refuses a scenario without a scan"
        features = fill_lost_tilts(probe.scan(yaw, scan))
        said = context.predictor.estimate(
            {"scan": features, "estimated_pose": np.array(bit.as_tuple()), "prior_radius": np.asarray(prior_radius)}
        )
        offset_E = np.array(said.mean[:2], dtype=float)
        if not np.all(np.isfinite(offset_E)):  # no tilt touched anything: nothing to go on
            offset_E[:] = 0.0
        limit = context.config.max_correction[0]
        if math.hypot(*offset_E) > limit:
            offset_E *= limit / math.hypot(*offset_E)
        offset_W = in_frame_of(PlanarPose(theta=-yaw), offset_E)
        record.correction = (float(offset_W[0]), float(offset_W[1]), float(said.mean[2]))
        record.spread, record.ood = float(said.spread), record.ood or bool(said.ood)
        head = PlanarPose(x=bit.x - float(offset_W[0]), y=bit.y - float(offset_W[1]), theta=yaw)
        return head, float(math.hypot(*offset_W))

    def _aborted(self) -> bool:
        return self.context.robot.aborted()

    def _slide_to(self, head: PlanarPose) -> bool:
        """Lighten the press to ``slide_force``, then move the command to ``head``'s x-y under
        the turn's lateral stiffness, so the tip follows it across the head's friction, and
        hold 0.2 s; False where the force limit aborted it."""
        context, strategy = self.context, self.config
        robot = context.robot
        X_start = robot.commanded_pose()
        X_end = RigidTransform(X_start.rotation(), np.array([head.x, head.y, X_start.translation()[2]]))
        path = (
            PoseTrajectory(X_start, start_time=robot.time)
            .then_hold(_SLIDE_LIGHTEN)
            .then_move_to(X_end, strategy.slide_duration)
            .then_hold(_SLIDE_SETTLE)
        )
        axial = strategy.axial.model_copy(update={"force": strategy.slide_force})
        robot.follow(ForceRegulated(path, axial, strategy.turn_stiffness_scale))
        return robot.advance_to(path.end_time, context.config.poll_period)

    def _press(self) -> None:
        """Press at the turn's force where the bit stands, for as long as the lightened slide
        took to lift off (the regulation's speed over the arm's give): a scan then starts
        from the press it starts from after a turn."""
        context, strategy = self.context, self.config
        robot = context.robot
        hold = PoseTrajectory(robot.commanded_pose(), start_time=robot.time).then_hold(_SLIDE_LIGHTEN)
        robot.follow(ForceRegulated(hold, strategy.axial))
        robot.advance_to(hold.end_time, context.config.poll_period)

    def _turn(self, direction: float, turns: float = 1.0) -> bool:
        """Turn the bit in place about its axis, ``turns`` times ``turn_angle`` at the
        configured rate, under a regulated axial force until the head drops into the
        socket (True) or the turn ends (False); then settle."""
        context, strategy = self.context, self.config
        robot, probe = context.robot, context.probe
        X_start = robot.commanded_pose()
        R_end = RotationMatrix.MakeZRotation(direction * turns * strategy.turn_angle).multiply(X_start.rotation())
        turn = (
            PoseTrajectory(X_start, start_time=robot.time)
            .then_move_to(RigidTransform(R_end, X_start.translation()), turns * strategy.turn_duration)
            .then_hold(strategy.drop_duration)
        )
        robot.follow(ForceRegulated(turn, strategy.axial, strategy.turn_stiffness_scale))
        poll = context.config.poll_period
        engaged = False
        while not engaged and robot.time < turn.end_time - 1e-9:
            if not robot.advance_to(min(robot.time + poll, turn.end_time), poll):
                return False
            engaged = probe.is_engaged()
        if engaged:
            settle = probe.scenario.probe.settle_duration
            hold = PoseTrajectory(robot.commanded_pose(), start_time=robot.time).then_hold(settle)
            robot.follow(ForceRegulated(hold, strategy.axial))
            probe.settle(robot.time + settle)
            engaged = probe.is_engaged() and not robot.aborted()
        return engaged
