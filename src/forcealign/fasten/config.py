"""How the fastening loop moves between attempts and when it gives up."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, model_validator

from forcealign.geometry.hexagon import circumradius
from forcealign.overrides import apply_dotted
from forcealign.scenario import AxialForceConfig, ScenarioConfig

StrategyName = Literal["paper", "scan-turn"]
# Predictors that check the loop without learning: told the true pose, or always zero.
ReferenceName = Literal["oracle", "zero"]


class PaperConfig(BaseModel):
    """The paper's loop: probe, predict the misalignment from the settled wrench, re-align, retry."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Literal["paper"] = "paper"

    def check(self, scenario: ScenarioConfig) -> None:
        """Any scenario serves: the paper's model reads the settled wrench every probe records."""


class ScanTurnConfig(BaseModel):
    """The scan-and-turn strategy for an unknown rotation (README "Unknown rotation").

    After a descent that rests on the head, a tilt scan (the scenario's
    ``probe.scan``) tells the model where the head is. If it says the bit is
    nearly centred, or the descent followed a re-alignment (the head is then near
    whatever the scan says), the bit slides onto the head where the scan puts it
    (checked by further scans after a long slide) and turns in place under an axial
    force through a full 60 degree period of the hexagon, so the head drops in whatever
    its rotation, and turns back through its start and as far beyond if it did not;
    otherwise the bit re-aligns in x-y (never in yaw: the turn takes care of that) and
    descends again. A descent that lands on the surface beside the head felt nothing of
    it: the bit sweeps round beside the head until its side meets it, and where that
    finds nothing, the next descents try ``miss_offsets`` from the first estimate.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Literal["scan-turn"] = "scan-turn"
    turn: bool = Field(True, description="turn in place; false re-aligns only (the ablation without the turn)")
    turn_within: float = Field(
        0.0025,
        gt=0.0,
        le=0.005,
        description="m: turn when the predicted x-y offset is this small (a turn that fails costs time, not a descent)",
    )
    turn_angle: float = Field(
        math.radians(62.0),
        gt=0.0,
        le=math.radians(180.0),
        description="rad; 60 deg passes every rotation (the tool's yaw lags behind: the turn back goes twice as far)",
    )
    turn_duration: float = Field(3.0, gt=0.0, le=30.0, description="s for the turn (minimum jerk)")
    drop_duration: float = Field(
        1.0, ge=0.0, le=10.0, description="s held after the turn, for a head that came into line at its end to drop in"
    )
    slide_within: float = Field(
        0.005,
        ge=0.0,
        le=0.01,
        description=(
            "m: before a turn, slide the bit across the head to where the scan puts the head where that is at most "
            "this far, pressed lightly (slide_force) and under the turn's lateral stiffness; 0 turns where the bit rests"
        ),
    )
    slide_force: float = Field(
        1.0, gt=0.0, le=10.0, description="N pressed while sliding: at the turn's 8 N, friction holds a bit resting on the head's corners"
    )
    slide_duration: float = Field(0.5, gt=0.0, le=5.0, description="s for the slide (minimum jerk), after the press is lightened")
    rescans: int = Field(
        2,
        ge=0,
        le=5,
        description=(
            "scans (fine model) after a slide longer than rescan_beyond, each followed by a slide to where it puts "
            "the head, before the turn: beyond its range the fine model reads a bit 4-7 mm off as 2-3 mm, right in "
            "direction, so each slide leaves less and the next scan reads it within range; a scan that points back "
            "the way the bit came puts the head halfway between its estimate and the one before"
        ),
    )
    rescan_beyond: float = Field(
        0.001, ge=0.0, le=0.005, description="m: a slide at most this long is not checked by another scan"
    )
    turn_stiffness_scale: float = Field(
        4.0,
        ge=1.0,
        le=5.0,
        description=(
            "the impedance's x-y stiffness times this while the bit turns: turning on a tilted head, the rim's friction "
            "drags the bit sideways by its force over the stiffness, a few millimetres at the configured one"
        ),
    )
    # Firmer than the scan's 5 N: corners that wedge in the 13-17 degree band are pushed past.
    axial: AxialForceConfig = AxialForceConfig(force=8.0, max_speed=0.008)
    fine_range: float = Field(
        0.003, gt=0.0, le=0.015, description="m; the fine model is trusted for predicted offsets within this"
    )
    trusted_turns: int | None = Field(
        None,
        ge=1,
        le=10,
        description=(
            "turns that fail in a row where the fine model put the bit before the next scan is judged by the "
            "coarse model again (a bit resting far off on the head's edge can read like a centred one to the fine "
            "model); null: never, since the coarse model reads a bit within 4 mm of the head as 4-8 mm off"
        ),
    )
    touch_off: bool = Field(
        True,
        description=(
            "before the first descent, touch the work surface beside the head (touch_off_offsets from the "
            "estimate) and judge engagement against the height found there, not the configured one"
        ),
    )
    touch_off_offsets: tuple[tuple[float, float], ...] = Field(
        ((0.0, 0.04), (0.0, -0.04), (0.04, 0.0), (-0.04, 0.0)),
        min_length=1,
        description=(
            "m, W: where the surface is touched, from the first estimate, in turn until one is clear of the "
            "head (40 mm clears it within the +-15 mm noise range; an estimate in the tails can put it there)"
        ),
    )
    touch_off_reach: float = Field(
        0.006,
        gt=0.0,
        le=0.02,
        description=(
            "m below the configured surface to look for it; a touch more than half of it above the configured "
            "surface is taken for the head, unless another touch agrees with it (touch_off_agreement)"
        ),
    )
    touch_off_agreement: float = Field(
        0.001,
        gt=0.0,
        le=0.005,
        description=(
            "m: two touches that felt something too high to be the configured surface, and agree this closely, are "
            "the surface, further off than believed (the head is too small to stand under two touch points, and its "
            "top is a head height above the surface)"
        ),
    )
    sweep_radius: float | None = Field(
        0.0215,
        gt=0.0,
        le=0.05,
        description=(
            "m: after the first descent that lands beside the head, the bit, raised to half the head's height over "
            "the surface, circles the first estimate at this radius until its side meets the head, and the next "
            "descent goes where the head must be. A miss is an estimate more than the socket's reach (~18 mm) off; "
            "the x-y-theta noise square's corners and the estimate tails reach 21 and 25 mm, so a circle at 21.5 mm "
            "passes within 3.5 mm of any such head. null: the miss_offsets alone"
        ),
    )
    sweep_speed: float = Field(0.03, gt=0.0, le=0.1, description="m/s, tip speed on the sweep")
    sweep_force: float = Field(
        1.0, gt=0.0, le=10.0, description="N of lateral force over free space that says the bit's side met the head on the sweep"
    )
    miss_offsets: tuple[tuple[float, float], ...] = Field(
        ((0.0125, 0.0125), (-0.0125, 0.0125), (-0.0125, -0.0125), (0.0125, -0.0125)),
        description=(
            "m, W: where to look after landing beside the head where the sweep met nothing (or the swept estimate "
            "landed beside it too), as offsets of the head from the first estimate: within the +-15 mm noise "
            "square, a miss leaves its corners"
        ),
    )

    def check(self, scenario: ScenarioConfig) -> None:
        """Refuse (ValueError) a scenario this config cannot run in: one without a scan, or
        touch-off points close enough that two could both land on its head and agree."""
        if scenario.probe.scan is None:
            raise ValueError(
                "the scan-turn strategy needs a scan: the scenario's probe.scan is null (use the scenario "
                "the scan models were trained in, whose probe.scan is set)"
            )
        if not self.touch_off:
            return
        # Two touches that agree are taken for the surface. Both can land on the head only if
        # they lie within twice the farthest the bit's rim reaches the head from.
        fastener = scenario.fastener
        outer = fastener.socket_across_flats + 2.0 * fastener.socket_wall_thickness
        apart = 2.0 * (circumradius(outer) + circumradius(fastener.head_across_flats))
        for a, b in itertools.combinations(self.touch_off_offsets, 2):
            if math.dist(a, b) < apart:
                raise ValueError(
                    f"strategy.touch_off_offsets {a} and {b} m are {1e3 * math.dist(a, b):.1f} mm apart: both could land "
                    f"on the head and agree; give offsets at least {1e3 * apart:.1f} mm apart for this fastener"
                )


StrategyConfig = Annotated[Union[PaperConfig, ScanTurnConfig], Field(discriminator="name")]
STRATEGY_CONFIGS: dict[StrategyName, type[PaperConfig] | type[ScanTurnConfig]] = {"paper": PaperConfig, "scan-turn": ScanTurnConfig}


def strategy_config(name: str, overrides: Sequence[str] = (), base: PaperConfig | ScanTurnConfig | None = None) -> PaperConfig | ScanTurnConfig:
    """Strategy ``name``'s config: ``base`` (default: its defaults) with dotted ``overrides``
    applied, e.g. ``["turn=false", "axial.force=6.0"]``, validated."""
    if name not in STRATEGY_CONFIGS:
        raise ValueError(f"unknown strategy {name!r}; the strategies are: {', '.join(STRATEGY_CONFIGS)}")
    cls = STRATEGY_CONFIGS[name]
    config = base if base is not None else cls()
    if not isinstance(config, cls):
        raise ValueError(f"strategy {name!r} takes a {cls.__name__}, not a {type(config).__name__}")
    return cls.model_validate(apply_dotted(config.model_dump(), list(overrides), "field=value")) if overrides else config


class FasteningConfig(BaseModel):
    """Moves between attempts are minimum-jerk with bounded speed and acceleration:
    the paper's fixed-pose failures were solver crashes after abrupt trajectory
    changes. Each attempt's descent is the probe's own contact phase, so the model
    sees the contact it was trained on."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_attempts: int = Field(10, ge=1, le=100, description="the paper's limit is 10")
    raise_height: float = Field(0.01, gt=0.0, le=0.2, description="m above the head top for moves between attempts")
    max_speed: float = Field(0.05, gt=0.0, le=1.0, description="m/s, tip speed on moves")
    max_acceleration: float = Field(0.25, gt=0.0, le=10.0, description="m/s^2")
    max_angular_speed: float = Field(1.0, gt=0.0, le=10.0, description="rad/s about the bit")
    max_angular_acceleration: float = Field(5.0, gt=0.0, le=100.0, description="rad/s^2")
    dwell: float = Field(0.2, ge=0.0, le=5.0, description="s at rest at the standoff before each descent")
    tare_window: float = Field(
        0.1,
        ge=0.0,
        le=5.0,
        description=(
            "s of readings in free space the wrist sensor is zeroed on before every descent (a bias that drifted "
            "since the cell's tare): the first descent's first readings, moving slowly over the head, then the end "
            "of the dwell at rest at the standoff; 0 never re-tares"
        ),
    )
    free_space_lag: float = Field(
        0.001,
        gt=0.0,
        le=0.01,
        description=(
            "m: the re-tare at the standoff is taken only where the tip is within this of its command (free space; "
            "a few tenths of a millimetre at rest); a bit further off is held by the head, and the last tare stands"
        ),
    )
    force_limit: float = Field(40.0, gt=0.0, description="N; above it an attempt is aborted, not pushed through")
    poll_period: float = Field(0.05, gt=0.0, le=1.0, description="s between checks for a force-limit abort")
    max_correction: tuple[float, float] = Field(
        (0.03, math.radians(60.0)), description="(m, rad): a larger predicted correction is clipped to this"
    )
    strategy: StrategyConfig = Field(
        PaperConfig(), description="what follows a descent that did not engage (fasten.registry names them)"
    )

    @model_validator(mode="after")
    def _tare_within_the_dwell(self) -> FasteningConfig:
        if self.tare_window > self.dwell:
            raise ValueError(f"tare_window = {self.tare_window} s must lie within dwell = {self.dwell} s (the rest before each descent)")
        return self
