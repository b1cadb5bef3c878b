"""What a simulated station in its own process does wrong on purpose (:mod:`forcealign.sim.wall_clock`).

Apart from the station, so that a command line can check it before Drake loads.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class StationFaults:
    """What the station does wrong on purpose, and how strict its driver is."""

    status_delay_periods: int = 0  # every status reaches the bus this many periods after it was measured
    stall_wrench_after: float = math.inf  # s of station time from the first command on, after which the F/T sensor is quiet
    command_timeout_periods: int = 3  # once commanded, the driver brakes when more statuses than this went unanswered

    def __post_init__(self) -> None:
        if not 0 <= self.status_delay_periods <= 100:
            raise ValueError(f"status_delay_periods = {self.status_delay_periods}: give 0 to 100 periods")
        if not self.stall_wrench_after >= 0.0:
            raise ValueError(f"stall_wrench_after = {self.stall_wrench_after}: give a time of 0 s or more")
        if not 1 <= self.command_timeout_periods <= 1000:
            raise ValueError(f"command_timeout_periods = {self.command_timeout_periods}: give 1 to 1000 periods")
