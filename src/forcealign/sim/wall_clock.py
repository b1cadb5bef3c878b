"""The simulated station as its own process, on the wall clock: a driver and an F/T sensor
on a real LCM bus.

:class:`WallClockStation` steps a :class:`forcealign.sim.station.SimulatedStation` once
every driver period of wall time and forwards its messages between a private
``memq://`` bus and the real one, as drake-iiwa-driver and a wrist sensor would publish
them: status every period, the wrench beside it, and the latest command applied until
the next one arrives. Between the two buses sit the faults a lab sees
(:class:`StationFaults`): statuses that arrive late, a sensor that goes quiet, and the
driver's own supervision, which brakes the arm when statuses go unanswered (a real
driver faults within a few missed periods, or jerks the arm). The supervision counts
statuses, not wall time, so a step of the station's own that runs late (a contact step
can take several periods of computing) is not blamed on the controller.

``forcealign station --robot URL`` runs it; a controller in another process
(``forcealign fasten --robot URL``) drives it exactly as it would drive the iiwa.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.lcm import DrakeLcm

from forcealign.robot.config import RobotConfig
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.sim.faults import StationFaults
from forcealign.sim.station import SimulatedStation, drain


@dataclass
class StationReport:
    """What the station saw, for its summary line and ``--report``."""

    periods: int = 0  # driver periods stepped
    late_periods: int = 0  # periods that began more than one period after their wall-clock deadline
    step_max_s: float = 0.0  # wall s of the longest step (the plant's and the forwarding)
    commands: int = 0  # commands received
    ignored_commands: int = 0  # received while braked
    command_gaps_s: list[float] = field(default_factory=list)  # wall s between two commands received
    most_unanswered: int = 0  # the most statuses that went out before a command answered (once commanded)
    max_joint_speed: float = 0.0  # rad/s, the fastest joint in any period once commanded
    first_command_at: float = math.nan  # station s
    braked_at: float = math.nan  # station s
    braked_why: str = ""

    def gap_summary(self) -> dict[str, float]:
        gaps = np.array(self.command_gaps_s) if self.command_gaps_s else np.full(1, math.nan)
        return {"median_s": float(np.median(gaps)), "p99_s": float(np.percentile(gaps, 99)), "max_s": float(gaps.max())}

    def to_dict(self) -> dict:
        record = asdict(self)
        del record["command_gaps_s"]
        record["command_gaps"] = self.gap_summary()
        return record

    def line(self, period: float, realtime_rate: float = 1.0) -> str:
        """The summary, in wall-clock ms; ``period`` is the driver's, in station s."""
        gaps = self.gap_summary()
        wall = f" ({period / realtime_rate * 1e3:g} ms of wall time)" if realtime_rate != 1.0 else ""
        braked = f"braked at {self.braked_at:.3f} s ({self.braked_why})" if self.braked_why else "never braked"
        return (
            f"station: {self.periods} periods of {period * 1e3:g} ms{wall} ({self.late_periods} late, longest step "
            f"{self.step_max_s * 1e3:.2f} ms); {self.commands} commands, {self.ignored_commands} ignored; between "
            f"commands {gaps['median_s'] * 1e3:.2f} ms median, {gaps['p99_s'] * 1e3:.2f} ms p99, "
            f"{gaps['max_s'] * 1e3:.2f} ms at most, at most {self.most_unanswered} statuses out before one was answered; "
            f"fastest joint {self.max_joint_speed:.2f} rad/s; {braked}"
        )


class WallClockStation:
    """The station on ``lcm`` (a real bus), with the screw at ``screw``, stepped on the wall clock by :meth:`run`."""

    def __init__(
        self,
        scenario: ScenarioConfig,
        config: RobotConfig,
        lcm: DrakeLcm,
        screw: PlanarPose,
        faults: StationFaults = StationFaults(),
        log: Callable[[str], None] = print,
    ):
        self.config = config
        self.faults = faults
        self.report = StationReport()
        self._log = log
        self._bus = lcm
        self._inner = DrakeLcm("memq://")
        self.station = SimulatedStation(scenario, config, self._inner)
        self.station.place_screw(screw)
        self._statuses: deque[bytes] = deque()
        self._wrench: bytes | None = None
        self._last_command = math.nan  # wall s (monotonic)
        self._unanswered = 0  # statuses published since the last command arrived
        lcm.Subscribe(config.command_channel, self._on_command)
        self._inner.Subscribe(config.status_channel, self._statuses.append)
        self._inner.Subscribe(config.wrench_channel, self._on_wrench)

    def _on_wrench(self, data: bytes) -> None:
        self._wrench = data

    def _on_command(self, data: bytes) -> None:
        now = time.monotonic()
        report = self.report
        if self.station.braked:
            report.ignored_commands += 1
            return
        if report.commands:
            report.command_gaps_s.append(now - self._last_command)
            report.most_unanswered = max(report.most_unanswered, self._unanswered)
        else:
            report.first_command_at = self.station.time
            self._log(f"station: first command at {self.station.time:.3f} s")
        report.commands += 1
        self._last_command, self._unanswered = now, 0
        self._inner.Publish(self.config.command_channel, data)

    def _brake(self, why: str) -> None:
        self.station.brake()
        self.report.braked_at, self.report.braked_why = self.station.time, why
        self._log(f"station: braked at {self.station.time:.3f} s: {why}; commands are ignored until the station restarts")

    def step(self) -> None:
        """One driver period: commands in, the driver's check, the plant, status and wrench out."""
        config, faults = self.config, self.faults
        self._bus.HandleSubscriptions(0)
        if self.report.commands and not self.station.braked and self._unanswered > faults.command_timeout_periods:
            silent = time.monotonic() - self._last_command
            self._brake(
                f"{self._unanswered} statuses went unanswered (more than {faults.command_timeout_periods}), no command "
                f"for {silent * 1e3:.1f} ms"
            )
        commanded_for = self.station.time - self.report.first_command_at if self.report.commands else -math.inf
        self.station.wrench_stalled = commanded_for >= faults.stall_wrench_after
        drain(self._inner)
        self.station.step()
        drain(self._inner)
        while len(self._statuses) > faults.status_delay_periods:
            self._bus.Publish(config.status_channel, self._statuses.popleft())
            self._unanswered += 1
        report = self.report
        if report.commands and not self.station.braked:
            report.max_joint_speed = max(report.max_joint_speed, float(np.abs(self.station.joint_velocities()).max()))
        if self._wrench is not None:
            self._bus.Publish(config.wrench_channel, self._wrench)
            self._wrench = None

    def run(self, stop: threading.Event, duration: float = math.inf) -> StationReport:
        """Step once a driver period of wall time (stretched by ``robot.realtime_rate``) until
        ``stop`` is set or ``duration`` s of station time have passed. A period that starts late is counted, and the schedule starts again
        from it rather than stepping a burst to catch up (which the controller would see as a jump)."""
        period = self.config.status_period / self.config.realtime_rate  # wall s
        report = self.report
        start = time.monotonic()
        k = 0
        while not stop.is_set() and self.station.time < duration - 1e-9:
            deadline = start + k * period
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
            elif now - deadline > period:
                report.late_periods += 1
                start, k = now, 0
            began = time.monotonic()
            self.step()
            report.step_max_s = max(report.step_max_s, time.monotonic() - began)
            report.periods += 1
            k += 1
        return report
