"""One trial's cell under ``scenario.perturbation``: the world the plant is built from,
beside the nominal scenario the controller believes in, and what the sensor adds.

The controller (probe geometry, control plant, models) keeps the nominal scenario;
the plant is built from :attr:`WorldDraw.scenario`, with the screw tilted and the arm's
link masses scaled as drawn. Trial i's draw depends only on (perturbation.seed, i).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from forcealign.models.arm import rotate_wrench
from forcealign.scenario import ScenarioConfig, SensorPerturbation, apply_overrides

ARM_LINKS = tuple(f"iiwa_link_{i}" for i in range(1, 8))
Purpose = Literal["trial", "sample"]
# Separate streams: a dataset's sample i and an evaluation's trial i meet different cells.
_PURPOSES: tuple[Purpose, ...] = ("trial", "sample")


@dataclass(frozen=True)
class WorldDraw:
    scenario: ScenarioConfig  # what the plant is built from: the drawn cell, its own world perturbation cleared
    screw_tilt: tuple[float, float] = (0.0, 0.0)  # rad, rotation vector (about x, about y in W) of the screw axis
    link_mass_scale: tuple[float, ...] = (1.0,) * len(ARM_LINKS)
    sensor_bias: tuple[float, ...] = (0.0,) * 6  # N, N m, in the sensor frame S: left after the cell's last tare
    noise_seed: int = 0

    @property
    def build_key(self) -> tuple:
        """What a plant has to be rebuilt for (the rest is set in a context)."""
        physical = self.scenario.model_dump(mode="json", include={"fastener", "contact", "scene"})
        return (repr(physical), self.screw_tilt)


def nominal_world(scenario: ScenarioConfig) -> WorldDraw:
    return WorldDraw(scenario)


def draw_world(scenario: ScenarioConfig, index: int, purpose: Purpose = "trial") -> WorldDraw:
    """The cell of an evaluation's trial ``index`` (or a dataset's sample ``index``): every
    quantity drawn from its own slot of one stream, so one perturbation's level does not
    move another's draws."""
    perturbation = scenario.perturbation
    if perturbation.nominal:
        return nominal_world(scenario)
    world, sensor = perturbation.world, perturbation.sensor
    rng = np.random.default_rng([perturbation.seed, _PURPOSES.index(purpose), index])
    u = rng.random(16)  # one slot per quantity, drawn whether used or not
    overrides = []
    if world.friction is not None:
        mu = world.friction[0] + u[0] * (world.friction[1] - world.friction[0])
        overrides += [f"contact.static_friction={mu}", f"contact.dynamic_friction={mu}"]
    if world.modulus_scale is not None:
        low, high = (math.log(v) for v in world.modulus_scale)
        overrides.append(f"contact.hydroelastic_modulus={scenario.contact.hydroelastic_modulus * math.exp(low + u[1] * (high - low))}")
    if world.head_across_flats_error is not None:
        low, high = world.head_across_flats_error
        overrides.append(f"fastener.head_across_flats={scenario.fastener.head_across_flats + low + u[2] * (high - low)}")
    if world.socket_oversize is not None:
        low, high = world.socket_oversize
        overrides.append(f"fastener.socket_across_flats={scenario.fastener.socket_across_flats + low + u[3] * (high - low)}")
    if world.surface_height_error > 0.0:
        overrides.append(f"scene.surface_height={scenario.scene.surface_height + (2.0 * u[4] - 1.0) * world.surface_height_error}")
    tilt = (0.0, 0.0)
    if world.screw_tilt > 0.0:
        angle, direction = u[5] * world.screw_tilt, 2.0 * math.pi * u[6]
        tilt = (float(angle * math.cos(direction)), float(angle * math.sin(direction)))
    masses = tuple(1.0 + (2.0 * u[7 + k] - 1.0) * world.link_mass_error for k in range(len(ARM_LINKS)))
    bias_u = rng.random(6)
    bias = tuple(
        float((2.0 * b - 1.0) * (sensor.force_bias if k < 3 else sensor.torque_bias)) for k, b in enumerate(bias_u)
    )
    # The cell as drawn: its world is no longer a distribution to draw from (a drawn modulus,
    # say, is checked as it is, not times the largest draw again).
    cell = scenario.model_dump(mode="json")
    cell["perturbation"]["world"] = {}
    physical = apply_overrides(cell, overrides)
    return WorldDraw(physical, tilt, masses, bias, int(rng.integers(2**31)))


@dataclass(frozen=True)
class SensorLaw:
    """What the wrist sensor adds to the contact wrench, as numbers: the bias in the sensor
    frame S (the cell's draw, plus the drift, less the tare) turned into W, and one white
    noise draw per reading from a stream of the trial's seed, the episode's number and
    the reading's step; the drift a random walk on its own stream. :class:`SensorModel`
    (Drake) and the MuJoCo arms (``forcealign.sim.mujoco_robot``) both read through it."""

    std: np.ndarray  # (6,) N, N m: the readings' noise
    walk: np.ndarray  # (6,) N, N m per reading: the drift's step
    delay_steps: int
    period: float  # s between readings

    @classmethod
    def of(cls, sensor: SensorPerturbation, period: float) -> SensorLaw:
        return cls(
            std=np.array([sensor.force_noise] * 3 + [sensor.torque_noise] * 3),
            walk=np.array([sensor.force_drift] * 3 + [sensor.torque_drift] * 3) * math.sqrt(period),
            delay_steps=sensor.delay_steps,
            period=period,
        )

    @property
    def drifts(self) -> bool:
        return bool(self.walk.any())

    def step(self, t: float) -> int:
        return int(round(t / self.period))

    def offset(self, R_WS: np.ndarray, offset_S: np.ndarray, seed: int, episode: int, t: float) -> np.ndarray:
        """The reading at ``t`` less the contact wrench, in W: ``offset_S`` (bias + drift -
        tare, in S) turned with the wrist, plus this reading's noise."""
        offset = rotate_wrench(R_WS, offset_S)
        if self.std.any():
            offset = offset + self.std * np.random.default_rng([seed, episode, self.step(t)]).standard_normal(6)
        return offset

    def drift_increment(self, seed: int, episode: int, t: float) -> np.ndarray:
        # Its own stream (the trailing 1), apart from the readings' noise.
        return self.walk * np.random.default_rng([seed, episode, self.step(t), 1]).standard_normal(6)


class SensorModel(LeafSystem):
    """The wrist sensor's reading of the contact wrench, as a real strain-gauge sensor
    gives it: delayed by ``delay_steps`` readings, plus its bias and white noise.

    The bias lives in the sensor frame S and turns with the wrist: what was left after
    the cell's last tare (the trial's draw), plus a random walk that drifts on through
    the trial (``force_drift``, ``torque_drift``), less what the controller zeroed since
    (:meth:`tare`). The noise is one draw per reading (period ``period``) from a stream
    of the trial's seed and the episode's number, so each descent of a trial hears new
    noise and a rerun hears the same. :meth:`state` and :meth:`restore` carry the drift
    and the tare from one episode of a trial to the next, as the sensor keeps them.
    ``tool_pose`` is the plant's body-pose index of the body S is fixed in."""

    def __init__(self, period: float, sensor: SensorPerturbation, tool_pose: int):
        super().__init__()
        self._law = SensorLaw.of(sensor, period)
        self._delay = self._law.delay_steps
        self._tool_pose = tool_pose
        self._input = self.DeclareVectorInputPort("wrench", 6)
        self._poses = self.DeclareAbstractInputPort("body_poses", AbstractValue.Make([RigidTransform()]))
        self._draw = self.DeclareAbstractParameter(AbstractValue.Make((np.zeros(6), 0, 0)))  # (bias_S, seed, episode)
        self._tare = self.DeclareNumericParameter(BasicVector(np.zeros(6)))  # S: what the controller zeroed
        if self._delay:
            self._buffer = self.DeclareDiscreteState(6 * self._delay)
        self._drift = self.DeclareDiscreteState(6) if self._law.drifts else None
        if self._delay or self._drift is not None:
            self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        inputs = {self._poses.ticket(), self.all_parameters_ticket(), self.time_ticket()}
        if self._delay:
            calc, prerequisites = self._delayed, {self.xd_ticket(), *inputs}
        else:
            calc, prerequisites = self._direct, {self._input.ticket(), self.xd_ticket(), *inputs}
        self.DeclareVectorOutputPort("wrench", 6, calc, prerequisites_of_calc=prerequisites)

    def body_poses_input(self):
        return self._poses

    def set_episode(self, context: Context, bias_S: tuple[float, ...], seed: int, episode: int) -> None:
        context.get_mutable_abstract_parameter(self._draw).set_value((np.asarray(bias_S, dtype=float), int(seed), int(episode)))

    def tare(self, context: Context, reading_W: np.ndarray) -> None:
        """Zero the sensor on ``reading_W`` (F_So_W, what it read at rest in free space)."""
        tare = context.get_mutable_numeric_parameter(self._tare)
        tare.SetFromVector(tare.get_value() + rotate_wrench(self._R_WS(context).T, reading_W))

    def state(self, context: Context) -> tuple[np.ndarray, np.ndarray]:
        """(drift_S, tare_S) now."""
        drift = context.get_discrete_state(self._drift).get_value().copy() if self._drift is not None else np.zeros(6)
        return drift, context.get_numeric_parameter(self._tare).get_value().copy()

    def restore(self, context: Context, state: tuple[np.ndarray, np.ndarray]) -> None:
        drift, tare = state
        if self._drift is not None:
            context.get_mutable_discrete_state(self._drift).SetFromVector(drift)
        context.get_mutable_numeric_parameter(self._tare).SetFromVector(tare)

    def _R_WS(self, context: Context) -> np.ndarray:
        return self._poses.Eval(context)[self._tool_pose].rotation().matrix()

    def _offset(self, context: Context) -> np.ndarray:
        """The bias now (in W), less the tare, plus this reading's noise."""
        bias_S, seed, episode = context.get_abstract_parameter(self._draw).get_value()
        offset_S = bias_S - context.get_numeric_parameter(self._tare).get_value()
        if self._drift is not None:
            offset_S = offset_S + context.get_discrete_state(self._drift).get_value()
        return self._law.offset(self._R_WS(context), offset_S, seed, episode, context.get_time())

    def _direct(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._input.Eval(context) + self._offset(context))

    def _delayed(self, context: Context, output: BasicVector) -> None:
        oldest = context.get_discrete_state(self._buffer).get_value()[:6]
        output.SetFromVector(oldest + self._offset(context))

    def _update(self, context: Context, state) -> None:
        if self._delay:
            buffer = context.get_discrete_state(self._buffer).get_value()
            state.set_value(self._buffer, np.concatenate([buffer[6:], self._input.Eval(context)]))
        if self._drift is not None:
            _, seed, episode = context.get_abstract_parameter(self._draw).get_value()
            increment = self._law.drift_increment(seed, episode, context.get_time())
            state.set_value(self._drift, context.get_discrete_state(self._drift).get_value() + increment)
