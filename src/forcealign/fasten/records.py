"""What one fastening trial takes and gives back.

The controller sees a trial's ``estimate`` only; ``true_pose`` places the screw in
the simulation and is used afterwards, by the evaluation, to diagnose failures. On a
robot nobody knows it: it is None, and the result's ``true_pose`` is NaN.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Literal, get_args

from forcealign.scenario import PlanarPose

NAN3 = (math.nan,) * 3

TrialStatus = Literal["ok", "failed"]  # "failed": the simulation itself broke
# "false_engagement": the controller took the bit for seated, and in the simulated cell it was not
# (it judges by the surface it believes in, which a perturbed cell can put millimetres off).
# "surface_not_found": the touch-off found no surface it could trust, and the controller refused to fasten.
FailureCause = Literal[
    "model_inaccuracy", "force_limit", "simulation_failure", "out_of_attempts", "false_engagement", "surface_not_found"
]
FAILURE_CAUSES: tuple[FailureCause, ...] = get_args(FailureCause)
Landing = Literal["", "seated", "head", "surface"]  # "": not measured yet


@dataclass(frozen=True)
class FasteningTrial:
    trial_id: int
    true_pose: PlanarPose | None
    estimate: PlanarPose  # the noisy pose estimate handed to the controller


@dataclass
class AttemptRecord:
    """One descent: where it aimed, what it felt, and what the model said."""

    estimate: tuple[float, float, float]
    wrench: tuple[float, ...]
    engaged: bool
    peak_force: float
    aborted: bool  # the force limit stopped the descent
    correction: tuple[float, float, float] = NAN3  # predicted misalignment (dx, dy, dtheta)
    spread: float = math.nan
    ood: bool = False
    landed: Landing = ""  # where the descent came to rest
    turned: bool = False  # the bit turned in place after this descent (scan-and-turn)
    tare_skipped: bool = False  # the re-tare before this descent was skipped: the tip was held off its command


@dataclass
class TrialResult:
    trial_id: int
    status: TrialStatus
    error: str
    success: bool
    attempts: int
    peak_force: float
    failure_cause: FailureCause | Literal[""]  # "" on success
    ood_attempts: int  # attempts whose features the model flagged out of distribution
    true_pose: tuple[float, float, float]
    initial_estimate: tuple[float, float, float]
    final_estimate: tuple[float, float, float]
    sim_time: float = 0.0
    compute_time: float = 0.0
    attempt_log: list[AttemptRecord] = field(default_factory=list)

    def to_dict(self) -> dict:
        return asdict(self)
