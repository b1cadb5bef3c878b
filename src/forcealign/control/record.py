"""What a probe records, whatever ran it: the Drake simulation, a second engine or a robot.

Wrenches are F_So_W: the contact on the bit, about the sensor origin So, in the world
frame W (arm base at the origin, z up), ordered (fx, fy, fz, tx, ty, tz) in N and N m.
The socket tip frame T has z along the bit, pointing down, and yaw equal to the
estimate's.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from forcealign.scenario import SCAN_WIDTH, PlanarPose

NAN6 = (math.nan,) * 6
WRENCH_NAMES = ("fx", "fy", "fz", "tx", "ty", "tz")  # the order of a wrench F_So_W


@dataclass
class ProbeResult:
    """What one probe records (wrenches F_So_W, see the module docstring)."""

    status: str  # "ok" or "failed"
    error: str
    screw_pose: tuple[float, float, float]
    estimated_pose: tuple[float, float, float]
    misalignment: tuple[float, float, float]
    # The misalignment in the estimate's frame E (x along the estimate's flats): the
    # frame the bit, and so a scan, sees the head in.
    misalignment_E: tuple[float, float, float] = (math.nan,) * 3
    wrench: tuple[float, ...] = NAN6
    q: tuple[float, ...] = (math.nan,) * 7
    tip_position: tuple[float, float, float] = (math.nan,) * 3
    tip_quaternion: tuple[float, float, float, float] = (math.nan,) * 4  # wxyz, w >= 0
    engaged: bool = False
    peak_force: float = math.nan
    first_contact_time: float = math.nan
    settle_time: float = math.nan  # s from first contact until |F - F_final| stays in tolerance
    sim_time: float = 0.0
    compute_time: float = 0.0
    series_time: list[float] = field(default_factory=list)
    series_wrench: list[list[float]] = field(default_factory=list)
    # tip z, then per tilt (cop_x, cop_y, fz) in E; NaN where not scanned (probe.scan null)
    scan: tuple[float, ...] = (math.nan,) * SCAN_WIDTH

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def to_dict(self) -> dict:
        return asdict(self)


def describe_failure(exc: BaseException) -> str:
    """The first line of a failure, short enough for a record."""
    return f"{type(exc).__name__}: {exc}".splitlines()[0][:500]


def in_frame_of(pose: PlanarPose, vector_W: np.ndarray) -> np.ndarray:
    """A planar vector of W re-expressed in the frame of ``pose`` (rotated by -theta)."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return np.array([c * vector_W[0] + s * vector_W[1], -s * vector_W[0] + c * vector_W[1]])
