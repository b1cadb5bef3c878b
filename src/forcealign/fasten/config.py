"""How the fastening loop moves between attempts and when it gives up."""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field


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
    force_limit: float = Field(40.0, gt=0.0, description="N; above it an attempt is aborted, not pushed through")
    poll_period: float = Field(0.05, gt=0.0, le=1.0, description="s between checks for a force-limit abort")
    max_correction: tuple[float, float] = Field(
        (0.03, math.radians(60.0)), description="(m, rad): a larger predicted correction is clipped to this"
    )


def move_duration(distance: float, max_speed: float, max_acceleration: float) -> float:
    """Shortest minimum-jerk duration within the limits (peak speed 1.875 d/T,
    peak acceleration 5.774 d/T^2)."""
    if distance <= 0.0:
        return 0.0
    return max(1.875 * distance / max_speed, math.sqrt(5.774 * distance / max_acceleration))
