"""How forcealign talks to a KUKA iiwa and a wrist F/T sensor over LCM, and what it refuses to do.

The message format is drake-iiwa-driver's (``lcmt_iiwa_status`` in,
``lcmt_iiwa_command`` out, in torque-only mode: the robot compensates gravity and adds
the commanded torque), and the wrist sensor publishes ``lcmt_force_torque`` on its
own channel. Limits are checked on every status and every target; the defaults are
the iiwa 7 R800 data sheet's (as in our SDF) and drake-iiwa-driver's own safety
margins.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from forcealign.overrides import apply_dotted

Tare = Literal["software", "sensor"]
LCM_PROVIDERS = ("memq", "udpm", "mpudpm", "tcpq", "file")  # the providers LCM ships

# drake-iiwa-driver freezes the robot above these external joint torques (N m).
DRIVER_EXTERNAL_TORQUE_LIMITS = (60.0, 60.0, 60.0, 30.0, 12.0, 12.0, 6.0)


class Workspace(BaseModel):
    """The box, in W (arm base frame, m), that every tip target must lie in."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    x_range: tuple[float, float] = (0.3, 0.8)
    y_range: tuple[float, float] = (-0.3, 0.3)
    z_range: tuple[float, float] = (-0.02, 0.6)  # descents aim a few mm below the seated depth

    @model_validator(mode="after")
    def _ordered(self) -> Workspace:
        for name in ("x_range", "y_range", "z_range"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                raise ValueError(f"robot.workspace.{name} = ({low}, {high}): need finite low < high")
        return self

    def contains(self, p_W) -> bool:
        return all(low <= float(v) <= high for v, (low, high) in zip(p_W, (self.x_range, self.y_range, self.z_range)))


class RobotConfig(BaseModel):
    """An iiwa driven through drake-iiwa-driver's LCM messages, with a wrist F/T sensor."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    url: str = Field("memq://", min_length=1, description="the LCM URL (DrakeLcm): memq:// in-process, udpm://... on a network")
    status_channel: str = Field("IIWA_STATUS", min_length=1, description="lcmt_iiwa_status, from the driver")
    command_channel: str = Field("IIWA_COMMAND", min_length=1, description="lcmt_iiwa_command, to the driver")
    wrench_channel: str = Field(
        "WRIST_FT", min_length=1, description="lcmt_force_torque: the contact wrench on the tool about the sensor origin, in the sensor frame"
    )
    status_period: float = Field(
        0.005,
        gt=0.0,
        le=0.1,
        description=(
            "s between driver status messages: Drake's kIiwaLcmStatusPeriod and the FRI send period of "
            "drake-iiwa-driver's position apps (5 ms); its torque-only app runs at 1 ms"
        ),
    )
    watchdog_periods: int = Field(
        3, ge=1, le=100, description="status periods without a valid status (or wrench) before the robot stops commanding"
    )
    wrench_timeout: float = Field(
        0.03, gt=0.0, le=1.0, description="s without a valid wrench before the robot stops (3 readings of a 100 Hz sensor)"
    )
    connect_timeout: float = Field(2.0, gt=0.0, le=60.0, description="s to wait for the first status and wrench")
    realtime_rate: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description=(
            "the robot's seconds per wall-clock second: 1 for a robot. Below 1 only for a simulated station in its "
            "own process (forcealign station) that cannot step its contact in real time: both it and the "
            "controller then stretch every wall-clock period, timeout and wait by 1/realtime_rate"
        ),
    )
    tare: Tare = Field(
        "software",
        description=(
            "software: average tare_samples readings at rest in free space on connecting, and subtract that "
            "bias less the tool's weight (rotated with the wrist from then on); sensor: the sensor was biased "
            "with the tool mounted, so at rest in free space it must read within tare_tolerance of zero"
        ),
    )
    tare_samples: int = Field(100, ge=1, le=10_000, description="wrench readings averaged for the tare")
    tare_tolerance: tuple[float, float] = Field(
        (1.0, 0.1), description="(N, N m): a tared sensor at rest in free space reads less than this"
    )
    max_force: float = Field(
        60.0, gt=0.0, le=500.0, description="N: a wrench above this stops the robot (the loop's per-attempt limit is lower)"
    )
    max_external_torque: tuple[float, ...] = Field(
        DRIVER_EXTERNAL_TORQUE_LIMITS, description="N m per joint: drake-iiwa-driver's own freeze limits"
    )
    joint_limit_margin: float = Field(
        math.radians(1.0), ge=0.0, le=0.5, description="rad inside the joint limits (drake-iiwa-driver keeps 1 deg)"
    )
    velocity_limit_fraction: float = Field(
        0.5, gt=0.0, le=1.0, description="measured joint speeds above this share of the data sheet's limits stop the robot"
    )
    torque_limit_fraction: float = Field(
        0.9, gt=0.0, le=1.0, description="commanded torques are clipped to this share of the effort limits"
    )
    workspace: Workspace = Workspace()
    max_speed: float = Field(0.05, gt=0.0, le=0.5, description="m/s, tip speed on the move to a trial's start")
    max_acceleration: float = Field(0.25, gt=0.0, le=5.0, description="m/s^2, on that move")
    max_angular_speed: float = Field(0.5, gt=0.0, le=5.0, description="rad/s, on that move")
    max_angular_acceleration: float = Field(2.5, gt=0.0, le=50.0, description="rad/s^2, on that move")
    tool_yaw_offset: float = Field(
        math.pi,
        description=(
            "rad, a multiple of 60 deg: the robot's tip frame turned about the bit from the simulation's. The "
            "hexagonal socket is the same, but joint 7 starts half a turn from where the simulated arm has it, "
            "which leaves room for scan and turn's +-62 deg turn (at 0 the iiwa reaches a level bit over the "
            "screw with joint 7 near 149 deg, and the turn runs it into its 175 deg limit). 0 reproduces the "
            "simulation's joint angles, which the paper's model reads"
        ),
    )
    approach_clearance: float = Field(
        0.03, gt=0.0, le=0.3, description="m above the head top that the move to a trial's start stays at until it is overhead"
    )

    @classmethod
    def from_overrides(cls, url: str, overrides: list[str]) -> RobotConfig:
        """The robot at LCM ``url`` with ``FIELD=VALUE`` overrides (``--set robot.FIELD=VALUE``);
        the URL is ``url`` alone, since the callers check their other options against it."""
        if any(item.startswith("url=") for item in overrides):
            raise ValueError("--set robot.url: give the URL with --robot URL, which the other options are checked against")
        return cls.model_validate(apply_dotted({"url": url}, overrides, "robot.FIELD=VALUE"))

    @model_validator(mode="after")
    def _check(self) -> RobotConfig:
        scheme = self.url.partition("://")[0]
        if scheme not in LCM_PROVIDERS or "://" not in self.url:
            raise ValueError(f"robot.url = {self.url!r}: an LCM URL starts with one of {', '.join(p + '://' for p in LCM_PROVIDERS)}")
        channels = (self.status_channel, self.command_channel, self.wrench_channel)
        if len(set(channels)) != 3:
            raise ValueError(f"robot channels {channels}: status, command and wrench need three different channels")
        if len(self.max_external_torque) != 7 or any(not t > 0.0 for t in self.max_external_torque):
            raise ValueError(f"robot.max_external_torque = {self.max_external_torque}: need 7 values > 0 N m")
        sixths = self.tool_yaw_offset / (math.pi / 3.0)
        if abs(sixths - round(sixths)) > 1e-9:
            raise ValueError(f"robot.tool_yaw_offset = {self.tool_yaw_offset} rad: must be a multiple of 60 deg (pi/3) for a hexagonal socket")
        if any(not t > 0.0 for t in self.tare_tolerance):
            raise ValueError(f"robot.tare_tolerance = {self.tare_tolerance}: need (N, N m) both > 0")
        return self
