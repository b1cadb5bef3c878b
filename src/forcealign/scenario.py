"""Typed scenario configuration: every physical and protocol constant lives here.

A scenario is immutable once validated (pydantic ``frozen``), so a default can be
shared by every caller and overridden only by building a new one
(:func:`apply_overrides`). Units are SI throughout; angles are radians unless a
field name says ``_deg``.

Defaults follow the paper (Table IV and section III-A). Where the paper is
ambiguous the choice is documented on the field.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from forcealign.overrides import apply_dotted, read_mapping


class _Config(BaseModel):
    # extra="forbid" turns a misspelled field into an error instead of a silent default.
    model_config = ConfigDict(extra="forbid", frozen=True)


class FastenerConfig(_Config):
    """Hex screw head and hex socket bit.

    The paper's sizes are imperial hardware: 14.3 mm = 9/16 in, 15.8 mm ~ 5/8 in,
    19.05 mm = 3/4 in. A 9/16 in head is specified *across flats* (the wrench
    size), so both hexagons are read as across-flats sizes: the clearance of
    1.5 mm is then the flat-to-flat play, and the head's across-corners size
    (16.5 mm) exceeds the socket's across-flats size, which is what makes the
    rotation matter.
    """

    head_across_flats: float = Field(0.0143, gt=0.0, lt=0.2, description="m")
    head_height: float = Field(
        0.006, gt=0.0, lt=0.1, description="m; 15/64 in, the ASME height of a 9/16 in head"
    )
    shank_length: float = Field(0.01905, gt=0.0, lt=0.5, description="m; visual only")
    shank_diameter: float = Field(0.009525, gt=0.0, lt=0.1, description="m; 3/8 in, visual only")
    socket_across_flats: float = Field(0.0158, gt=0.0, lt=0.2, description="m")
    socket_depth: float = Field(
        0.004,
        gt=0.0,
        lt=0.1,
        description="m; cavity depth. Shallower than the head so a seated bit rests on the head top.",
    )
    socket_wall_thickness: float = Field(0.003, gt=0.0, lt=0.05, description="m")
    socket_chamfer: float = Field(
        0.0,
        ge=0.0,
        lt=0.05,
        description=(
            "m; the socket's entry chamfer: the inner edge at the tip bevelled at 45 degrees, this much "
            "radially and axially (0: a sharp edge)"
        ),
    )
    bit_length: float = Field(0.10, gt=0.01, lt=0.5, description="m; sensor face to socket tip")
    bit_mass: float = Field(0.25, gt=0.0, lt=10.0, description="kg; tool below the F/T sensor")

    @property
    def clearance(self) -> float:
        """Flat-to-flat play between socket and head (m)."""
        return self.socket_across_flats - self.head_across_flats

    @model_validator(mode="after")
    def _socket_fits_head(self) -> FastenerConfig:
        if self.clearance <= 0.0:
            raise ValueError(
                f"fastener.socket_across_flats = {self.socket_across_flats} m must exceed "
                f"fastener.head_across_flats = {self.head_across_flats} m: the clearance "
                f"{self.clearance:+.4g} m must be > 0 (the paper's is 0.0015 m)"
            )
        if self.socket_chamfer >= min(self.socket_wall_thickness, self.socket_depth):
            raise ValueError(
                f"fastener.socket_chamfer = {self.socket_chamfer} m must be less than the socket's wall "
                f"({self.socket_wall_thickness} m) and depth ({self.socket_depth} m)"
            )
        if self.socket_depth >= self.head_height:
            raise ValueError(
                f"fastener.socket_depth = {self.socket_depth} m must be less than "
                f"fastener.head_height = {self.head_height} m, so a seated socket rests on the head top"
            )
        return self


TABLE_IV_MODULUS = 5e9  # Pa: the paper's hydroelastic modulus for the screw and the bit


class ContactConfig(_Config):
    """Contact parameters; defaults are the paper's Table IV."""

    hydroelastic_modulus: float = Field(TABLE_IV_MODULUS, gt=0.0, description="Pa, screw and bit")
    hunt_crossley_dissipation: float = Field(
        10.0, ge=0.0, description="s/m; used by TAMSI and the lagged/similar approximations, not SAP"
    )
    static_friction: float = Field(0.7, ge=0.0, le=2.0, description="steel on steel")
    dynamic_friction: float = Field(0.7, ge=0.0, le=2.0, description="steel on steel")
    resolution_hint: float = Field(
        1e-9, gt=0.0, description="m; Drake ignores it for the Box and Convex shapes we use"
    )
    margin: float = Field(1e-9, ge=0.0, lt=1e-3, description="m, hydroelastic proximity margin")
    penetration_allowance: float = Field(1e-4, gt=0.0, description="m; point contact only")
    stiction_tolerance: float = Field(0.01, gt=0.0, description="m/s; TAMSI only")

    @model_validator(mode="after")
    def _dynamic_not_above_static(self) -> ContactConfig:
        if self.dynamic_friction > self.static_friction:
            raise ValueError(
                f"contact.dynamic_friction = {self.dynamic_friction} must not exceed "
                f"contact.static_friction = {self.static_friction}"
            )
        return self


SolverName = Literal["sap", "tamsi", "lagged", "similar"]
EngineName = Literal["drake", "mujoco"]


class SimulationConfig(_Config):
    """Discrete plant settings.

    ``solver`` defaults to SAP rather than the paper's TAMSI: TAMSI is deprecated in
    Drake 1.51, and in our measurements both TAMSI and the lagged approximation let a
    bit resting on the head creep sideways (friction 0.7 should hold it), while SAP
    holds it (see README, "Solver choice").
    """

    engine: EngineName = Field(
        "drake",
        description="the physics engine: Drake (hydroelastic contact under SAP) or MuJoCo (soft constraints, the mujoco section)",
    )
    time_step: float = Field(
        0.02,
        gt=0.0,
        le=0.02,
        description=(
            "s; the paper's 1 ms is the reference preset. A probe at 20 ms stays within the fidelity "
            "tolerance of it; a tilt scan needs 10 ms (the scan preset)"
        ),
    )
    solver: SolverName = "sap"
    # Table IV: hydroelastic. Strict by default: every pair has a compliant side, and
    # a silent fallback to point contact would change the physics unannounced.
    contact_model: Literal["hydroelastic", "hydroelastic_with_fallback", "point"] = "hydroelastic"
    # SAP softens constraints it deems near-rigid (Drake's default threshold 1) for
    # conditioning. Every contact here qualifies, and then the softening, not the time step,
    # decides how far the settled torque lies from the 1 ms reference; off (0), the default
    # step stays within the fidelity tolerance, and it is cheaper (docs/speed-and-fidelity.md).
    sap_near_rigid_threshold: float = Field(
        0.0, ge=0.0, le=10.0, description="SAP's near-rigid regularisation; 0 turns it off, Drake's default is 1"
    )


# What only Drake reads: its discrete solver and hydroelastic settings. MuJoCo has
# its own (the mujoco section), one friction coefficient, and reads the modulus
# relative to the Table IV one (MujocoConfig.solref_timeconst).
DRAKE_ONLY_FIELDS: tuple[tuple[str, str], ...] = (
    ("simulation", "solver"),
    ("simulation", "contact_model"),
    ("simulation", "sap_near_rigid_threshold"),
    ("contact", "hunt_crossley_dissipation"),
    ("contact", "resolution_hint"),
    ("contact", "margin"),
    ("contact", "penetration_allowance"),
    ("contact", "stiction_tolerance"),
)


class MujocoConfig(_Config):
    """The MuJoCo cell's physics (``forcealign.sim.mujoco_cell``), read only when
    ``simulation.engine`` is mujoco (and then :data:`DRAKE_ONLY_FIELDS` are not). The
    controller still runs every ``simulation.time_step``; MuJoCo steps ``time_step`` in
    between, holding its torque. The contact values are chosen by measurement against
    Drake's default probe (docs/engines.md)."""

    time_step: float = Field(0.002, gt=0.0, le=0.005, description="s; MuJoCo's own step, a divisor of simulation.time_step")
    solref_timeconst: float = Field(
        0.006,
        gt=0.0,
        le=0.1,
        description=(
            "s; contact stiffness as a time constant (at least 2 time steps), at contact.hydroelastic_modulus's "
            "default (Table IV); a modulus s times that, given or drawn, has timeconst / sqrt(s)"
        ),
    )
    solref_dampratio: float = Field(1.0, gt=0.0, le=5.0, description="contact damping ratio")
    solimp_dmin: float = Field(0.95, gt=0.0, lt=1.0, description="impedance at zero penetration")
    solimp_dmax: float = Field(0.99, gt=0.0, lt=1.0, description="impedance at the width's penetration")
    solimp_width: float = Field(0.0005, gt=0.0, le=0.01, description="m; penetration over which the impedance rises")
    impratio: float = Field(10.0, ge=1.0, le=100.0, description="friction to normal impedance ratio (elliptic cones): less slip")

    @model_validator(mode="after")
    def _consistent(self) -> MujocoConfig:
        if self.solimp_dmin > self.solimp_dmax:
            raise ValueError(f"mujoco.solimp_dmin = {self.solimp_dmin} must not exceed mujoco.solimp_dmax = {self.solimp_dmax}")
        if self.solref_timeconst < 2.0 * self.time_step - 1e-12:
            raise ValueError(
                f"mujoco.solref_timeconst = {self.solref_timeconst} s must be at least twice mujoco.time_step = {self.time_step} s"
            )
        return self


class ControllerConfig(_Config):
    """Cartesian impedance (paper Eq. 2) and accommodation (Eq. 1) gains.

    Eq. 2 multiplies the task-space command by the operational-space inertia
    Lambda, so the stiffness and damping here are *per unit task-space mass*
    (1/s^2 and 1/s): the closed loop behaves like x'' = K e + B e'. The
    physical stiffness a contact sees is Lambda K.
    """

    translational_stiffness: tuple[float, float, float] = Field(
        (900.0, 900.0, 900.0), description="1/s^2 in the task (tool tip) frame"
    )
    rotational_stiffness: tuple[float, float, float] = Field(
        (900.0, 900.0, 900.0), description="1/s^2 in the task frame"
    )
    damping_ratio: float = Field(1.0, gt=0.0, le=5.0, description="B = 2 zeta sqrt(K)")
    nullspace_stiffness: float = Field(20.0, ge=0.0, description="N m/rad, holds the elbow")
    nullspace_damping: float = Field(
        8.0, ge=0.0, description="N m s/rad; about critical for the elbow's ~1 kg m^2 null-space inertia"
    )
    accommodation_gain: float = Field(0.15, ge=0.0, le=10.0, description="K_a, 1/N")
    compensate_joint_damping: bool = Field(
        False,
        description=(
            "add the arm model's joint damping (D v) to the commanded torque. About the bit axis the task-space "
            "inertia is about 6e-4 kg m^2, so the model's 0.5 N m s/rad, uncompensated, slows the tool's yaw to a "
            "time constant near 0.9 s. On a real arm only where its own damping is that of the model. Off: the "
            "controller every dataset so far was collected with"
        ),
    )

    @field_validator("translational_stiffness", "rotational_stiffness")
    @classmethod
    def _positive(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(not math.isfinite(k) or k <= 0.0 for k in value):
            raise ValueError(f"every stiffness must be finite and > 0, got {value}")
        return value


class AxialForceConfig(_Config):
    """A regulated axial force for motions made while pressing on the head."""

    force: float = Field(5.0, gt=0.0, le=30.0, description="N pressed along the bit")
    gain: float = Field(0.002, gt=0.0, le=0.1, description="m/s of command per N of force error")
    max_speed: float = Field(0.004, gt=0.0, le=0.05, description="m/s the command moves along the bit at most")


class ScanConfig(_Config):
    """A tilt scan after the settle: the bit tilts about six horizontal axes in turn
    (at 0, 60, ... 300 degrees from the estimate's x axis) under a regulated axial
    force. Tilted, it rests on the edge of its contact with the head, so where the
    contact sits in each tilt outlines the part of the head under the rim, which one
    settled wrench, statically indeterminate on three patches, does not."""

    tilt: float = Field(math.radians(1.5), gt=0.0, le=math.radians(10.0), description="rad")
    move_duration: float = Field(0.15, gt=0.0, le=5.0, description="s to tilt, and again to level")
    hold_duration: float = Field(0.15, gt=0.0, le=5.0, description="s held tilted before the reading")
    axial: AxialForceConfig = AxialForceConfig()
    min_contact_force: float = Field(0.5, gt=0.0, description="N of F_z below which a contact is not located")
    read_samples: int = Field(
        1, ge=1, le=1000, description="readings averaged at the end of each hold (1: the last alone; more beat sensor noise down)"
    )


SCAN_DIRECTIONS = 6  # the hexagon's symmetry; fixed, because it sets the recorded width
SCAN_COLUMNS = ("tip_z", *(f"{name}{k}" for k in range(SCAN_DIRECTIONS) for name in ("cop_x", "cop_y", "fz")))
SCAN_WIDTH = len(SCAN_COLUMNS)


class ProbeConfig(_Config):
    """The probe protocol: approach, descend under accommodation, settle (paper II-B)."""

    approach_height: float = Field(
        0.03, gt=0.0, le=0.3, description="m, socket tip above the head top where an approach starts"
    )
    standoff: float = Field(
        0.003,
        gt=0.0,
        le=0.05,
        description="m above the head top where the fast approach hands over to the slow contact phase",
    )
    approach_fraction: float = Field(
        0.0,
        ge=0.0,
        lt=1.0,
        description=(
            "share of descent_duration spent on the fast approach from approach_height to the standoff; "
            "0 starts the bit at rest at the standoff, so the whole descent is the contact phase"
        ),
    )
    pickup_clearance: float | None = Field(
        0.002,
        ge=0.0,
        description=(
            "m above the head top where the simulation picks the descent up, the arm already moving "
            "with the reference: nothing can touch higher, so the free fall to there is skipped. "
            "null simulates the descent from its start at rest"
        ),
    )
    overtravel: float = Field(
        0.003,
        ge=0.0,
        le=0.02,
        description="m the trajectory ends below the seated pose, so a seated bit presses",
    )
    descent_duration: float = Field(
        2.8, gt=0.0, le=60.0, description="s; the paper's 4 s is a 1.2 s approach plus this contact phase"
    )
    settle_duration: float = Field(2.0, ge=0.0, le=60.0, description="s (paper: 2 s)")
    stop_when_settled: bool = Field(
        True, description="end the settle phase early once the wrench has converged (cap: settle_duration)"
    )
    settled_window: float = Field(0.2, gt=0.0, le=5.0, description="s of wrench history the convergence test looks at")
    read_samples: int = Field(
        1, ge=1, le=200, description="readings averaged into the recorded wrench at the end of the settle (1: the last alone)"
    )
    settled_band: float = Field(
        0.02, gt=0.0, description="N; converged once each force component varied less than this over the window"
    )
    contact_threshold: float = Field(0.5, gt=0.0, description="N; |F| above this is contact")
    settle_tolerance: float = Field(
        0.5, gt=0.0, description="N; settled once |F - F_final| stays below this"
    )
    engaged_depth_fraction: float = Field(
        0.5,
        gt=0.0,
        lt=1.0,
        description="engaged once the tip is this fraction of socket_depth below the head top",
    )
    series_rate: float = Field(100.0, gt=0.0, le=10000.0, description="Hz of the recorded wrench series")
    scan: ScanConfig | None = Field(None, description="a tilt scan after the settle; null records none")

    @model_validator(mode="after")
    def _pickup_below_the_standoff(self) -> ProbeConfig:
        if self.pickup_clearance is not None and self.pickup_clearance >= self.standoff:
            raise ValueError(
                f"probe.pickup_clearance = {self.pickup_clearance} m must be below probe.standoff = "
                f"{self.standoff} m (or null to simulate the whole descent)"
            )
        return self

    @model_validator(mode="after")
    def _approach_starts_above_the_standoff(self) -> ProbeConfig:
        if self.approach_fraction > 0.0 and self.approach_height <= self.standoff:
            raise ValueError(
                f"probe.approach_height = {self.approach_height} m must exceed probe.standoff = "
                f"{self.standoff} m when probe.approach_fraction > 0"
            )
        return self


PlanarAxis = Literal["x", "y", "theta"]  # the fields of a PlanarPose, as a sweep or an option names them


class PlanarPose(_Config):
    """A pose in the work surface plane: position (m) and rotation about world z (rad)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    @field_validator("x", "y", "theta")
    @classmethod
    def _finite(cls, value: float) -> float:
        if not math.isfinite(value):
            raise ValueError(f"must be a finite number, got {value}")
        return value

    def __add__(self, other: PlanarPose) -> PlanarPose:
        return PlanarPose(x=self.x + other.x, y=self.y + other.y, theta=self.theta + other.theta)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


class SceneConfig(_Config):
    """Where things are. The arm base is at the world origin and the screw lies in +x,
    as in the paper ("base extending in the positive x direction")."""

    screw_pose: PlanarPose = PlanarPose(x=0.55, y=0.0, theta=0.0)
    surface_height: float = Field(0.0, ge=-0.5, le=0.8, description="m, work surface top in world")
    arm_home: tuple[float, float, float, float, float, float, float] = Field(
        (0.0, 0.6, 0.0, -1.6, 0.0, 0.95, 0.0),
        description="rad; IK seed and null-space posture (elbow up, tool down)",
    )


Span = tuple[float, float]


def _span(value: Span | None, name: str, low: float, high: float) -> Span | None:
    if value is not None and not (low <= value[0] <= value[1] <= high):
        raise ValueError(f"perturbation.{name} = {value}: need {low} <= low <= high <= {high}")
    return value


class SensorPerturbation(_Config):
    """What a real wrist F/T sensor adds to the contact wrench it reads, per reading
    (one per simulation step). Levels: the README "Robustness" table and its sources."""

    force_noise: float = Field(0.0, ge=0.0, le=5.0, description="N, white noise std per force axis and reading")
    torque_noise: float = Field(0.0, ge=0.0, le=0.5, description="N m, white noise std per torque axis and reading")
    force_bias: float = Field(
        0.0, ge=0.0, le=10.0,
        description="N: per trial, each force axis of the sensor frame is off by U(-b, b), what is left since the cell's last tare",
    )
    torque_bias: float = Field(0.0, ge=0.0, le=1.0, description="N m: the same for each torque axis")
    force_drift: float = Field(
        0.0, ge=0.0, le=1.0,
        description="N/sqrt(s): the bias random-walks on through the trial, each force axis by this much in one second (1 sigma)",
    )
    torque_drift: float = Field(0.0, ge=0.0, le=0.1, description="N m/sqrt(s): the same for each torque axis")
    delay_steps: int = Field(0, ge=0, le=50, description="readings the sensor's filter lags the contact by (steps of simulation.time_step)")

    @property
    def nominal(self) -> bool:
        return self == SensorPerturbation()


class WorldPerturbation(_Config):
    """How the real cell differs, per trial, from what the controller believes (the rest
    of the scenario): each drawn uniformly from its range for each trial."""

    friction: Span | None = Field(None, description="static = dynamic friction coefficient range; None: contact.static_friction")
    modulus_scale: Span | None = Field(None, description="factor on contact.hydroelastic_modulus, drawn log-uniformly")
    head_across_flats_error: Span | None = Field(
        None, description="m added to fastener.head_across_flats (a real head is up to a few tenths of a mm under size)"
    )
    socket_oversize: Span | None = Field(None, description="m added to fastener.socket_across_flats (a worn socket)")
    screw_tilt: float = Field(0.0, ge=0.0, le=0.2, description="rad: the screw axis tilts by U(0, this) about a random horizontal axis")
    surface_height_error: float = Field(0.0, ge=0.0, le=0.01, description="m: the real surface is U(-e, e) off scene.surface_height")
    link_mass_error: float = Field(0.0, ge=0.0, le=0.5, description="each arm link's real mass is its model's times 1 + U(-e, e)")

    @model_validator(mode="after")
    def _spans(self) -> WorldPerturbation:
        _span(self.friction, "world.friction", 0.0, 2.0)
        _span(self.modulus_scale, "world.modulus_scale", 1e-3, 1e3)
        _span(self.head_across_flats_error, "world.head_across_flats_error", -0.002, 0.002)
        _span(self.socket_oversize, "world.socket_oversize", -0.002, 0.002)
        return self

    @property
    def nominal(self) -> bool:
        return self == WorldPerturbation()


class PerturbationConfig(_Config):
    """Off-nominal conditions (none by default). Draws for trial i depend only on
    (``seed``, i), so both methods meet the same cell on the same trial."""

    seed: int = Field(0, ge=0, lt=2**32)
    sensor: SensorPerturbation = SensorPerturbation()
    world: WorldPerturbation = WorldPerturbation()

    @property
    def nominal(self) -> bool:
        return self.sensor.nominal and self.world.nominal


# The longest time step a tilt scan is simulated at. The scan fidelity guard
# (tests/test_fidelity.py) holds 10 ms scans to the 1 ms reference scan; at 20 ms the
# tilts' 0.15 s moves are 7.5 steps and the contact offsets miss it by ten times as much
# (benchmarks/README.md, "Scan cost and fidelity").
SCAN_MAX_TIME_STEP = 0.01
# A bit that slides down a chamfered entry can jam part-way between chamfer and head, held
# by friction; how far down it jams depends on the step: 0.36 mm off the 1 ms reference at
# 20 ms, 0.10 mm at 10 ms (tests/test_fidelity.py), so chamfered sockets run at 10 ms or less.
CHAMFER_MAX_TIME_STEP = 0.01


class ScenarioConfig(_Config):
    """Everything one probe episode depends on. The seed is part of the scenario."""

    seed: int = Field(0, ge=0, lt=2**32)
    fastener: FastenerConfig = FastenerConfig()
    contact: ContactConfig = ContactConfig()
    simulation: SimulationConfig = SimulationConfig()
    mujoco: MujocoConfig = MujocoConfig()
    controller: ControllerConfig = ControllerConfig()
    probe: ProbeConfig = ProbeConfig()
    scene: SceneConfig = SceneConfig()
    perturbation: PerturbationConfig = PerturbationConfig()

    @model_validator(mode="after")
    def _scan_time_step(self) -> ScenarioConfig:
        if self.probe.scan is not None and self.simulation.time_step > SCAN_MAX_TIME_STEP + 1e-12:
            raise ValueError(
                f"simulation.time_step = {self.simulation.time_step} s is too long for a tilt scan (probe.scan is set): "
                f"scans are simulated at {SCAN_MAX_TIME_STEP} s or less, where they match the 1 ms reference scan "
                "(the scan scenario preset)"
            )
        if self.fastener.socket_chamfer > 0.0 and self.simulation.time_step > CHAMFER_MAX_TIME_STEP + 1e-12:
            raise ValueError(
                f"simulation.time_step = {self.simulation.time_step} s is too long for a chamfered socket "
                f"(fastener.socket_chamfer = {self.fastener.socket_chamfer} m): it is simulated at "
                f"{CHAMFER_MAX_TIME_STEP} s or less, where a bit jammed on the chamfer matches the 1 ms reference"
            )
        if self.simulation.engine == "mujoco":
            mujoco = self.mujoco
            steps = self.simulation.time_step / mujoco.time_step
            if abs(steps - round(steps)) > 1e-6:
                raise ValueError(
                    f"mujoco.time_step = {mujoco.time_step} s must divide simulation.time_step = {self.simulation.time_step} s "
                    "(MuJoCo steps between two control updates)"
                )
            drawn = self.perturbation.world.modulus_scale
            stiffest = self.contact.hydroelastic_modulus * (drawn[1] if drawn is not None else 1.0)
            timeconst = mujoco_timeconst(mujoco, stiffest)
            if timeconst < 2.0 * mujoco.time_step - 1e-12:
                raise ValueError(
                    f"a modulus of {stiffest:.3g} Pa (contact.hydroelastic_modulus, times perturbation.world.modulus_scale's "
                    f"largest draw) makes MuJoCo's contact time constant {timeconst:.4f} s, under two of its steps "
                    f"(mujoco.time_step = {mujoco.time_step} s): take a shorter step or a longer mujoco.solref_timeconst"
                )
            if self.contact.dynamic_friction != self.contact.static_friction:
                raise ValueError(
                    f"contact.dynamic_friction = {self.contact.dynamic_friction} differs from contact.static_friction = "
                    f"{self.contact.static_friction}: MuJoCo has one friction coefficient; give both the same"
                )
        return self


def mujoco_timeconst(config: MujocoConfig, modulus: float) -> float:
    """MuJoCo's contact time constant (s) for a hydroelastic modulus (Pa): its stiffness goes
    as 1 / timeconst^2, and ``solref_timeconst`` is the one at Table IV's modulus."""
    return config.solref_timeconst / math.sqrt(modulus / TABLE_IV_MODULUS)


SCENARIO_PRESET_DIR = Path(__file__).parent / "presets" / "scenarios"


def scenario_presets() -> list[str]:
    return sorted(p.stem for p in SCENARIO_PRESET_DIR.glob("*.yaml"))


def resolve_scenario(name_or_path: str | Path) -> Path:
    """A YAML path, or the name of a shipped preset (``paper``, ``default``)."""
    path = Path(name_or_path)
    if path.is_file():
        return path
    preset = SCENARIO_PRESET_DIR / f"{name_or_path}.yaml"
    if preset.is_file():
        return preset
    raise ValueError(
        f"--config {name_or_path}: no such file or preset; presets: {', '.join(scenario_presets())}"
    )


def load_scenario(path: str | Path | None = None, overrides: list[str] | None = None) -> ScenarioConfig:
    """Load a scenario from YAML or a preset name (or the defaults), then apply
    ``key.path=value`` overrides (values parsed as YAML)."""
    data = read_mapping(resolve_scenario(path), "scenario") if path is not None else {}
    return apply_overrides(data, overrides or [])


def apply_overrides(base: dict[str, Any] | ScenarioConfig, overrides: list[str]) -> ScenarioConfig:
    """A new scenario: ``base`` with each ``a.b.c=value`` applied; ``base`` is not changed."""
    data = base.model_dump() if isinstance(base, ScenarioConfig) else base
    return ScenarioConfig.model_validate(apply_dotted(data, overrides, "simulation.time_step=0.005"))
