"""Does a cheaper probe protocol record the same physics as the reference one?

The reference is the paper's protocol with our solver family (SAP, 1 ms, 4 s
descent + 2 s settle: the ``reference`` scenario preset). Features are compared
sample by sample on the same misalignments; a protocol passes when every deviation
is within :class:`FidelityTolerance`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from forcealign.control.record import ProbeResult
from forcealign.scenario import ScanConfig, ScenarioConfig, load_scenario


@dataclass(frozen=True)
class FidelityTolerance:
    force: float = 0.2  # N, or force_relative of |F|, whichever is larger
    force_relative: float = 0.02
    torque: float = 0.02  # N m
    joint: float = 0.005  # rad
    tip_position: float = 0.2e-3  # m


@dataclass(frozen=True)
class FidelityReport:
    force: float
    torque: float
    joint: float
    tip_position: float
    engaged_mismatches: int
    failures: int
    worst_force_margin: float  # max over samples of deviation / allowed; <= 1 passes

    def passes(self, tolerance: FidelityTolerance) -> bool:
        return (
            self.failures == 0
            and self.engaged_mismatches == 0
            and self.worst_force_margin <= 1.0
            and self.torque <= tolerance.torque
            and self.joint <= tolerance.joint
            and self.tip_position <= tolerance.tip_position
        )

    def lines(self, tolerance: FidelityTolerance) -> list[str]:
        return [
            f"settled force   max |dF| {self.force:.3f} N   (allowed max({tolerance.force} N, "
            f"{tolerance.force_relative:.0%} |F|); worst use {self.worst_force_margin:.0%})",
            f"settled torque  max |dM| {self.torque * 1e3:.2f} N mm (allowed {tolerance.torque * 1e3:.0f})",
            f"joint angles    max |dq| {self.joint:.2e} rad (allowed {tolerance.joint:.0e})",
            f"tip position    max |dp| {self.tip_position * 1e3:.3f} mm (allowed {tolerance.tip_position * 1e3:.1f})",
            f"engaged flag    {self.engaged_mismatches} mismatches; failed episodes {self.failures}",
        ]


def _ok_pairs(candidate: list[ProbeResult], reference: list[ProbeResult]) -> tuple[list[tuple[ProbeResult, ProbeResult]], int]:
    """The (candidate, reference) pairs where both ran, and how many did not."""
    if len(candidate) != len(reference):
        raise ValueError(f"{len(candidate)} candidate results against {len(reference)} reference results")
    pairs = [(c, r) for c, r in zip(candidate, reference) if c.ok and r.ok]
    return pairs, len(candidate) - len(pairs)


def compare(candidate: list[ProbeResult], reference: list[ProbeResult], tolerance: FidelityTolerance) -> FidelityReport:
    pairs, failures = _ok_pairs(candidate, reference)
    if not pairs:
        return FidelityReport(np.inf, np.inf, np.inf, np.inf, 0, failures, np.inf)
    c_w = np.array([c.wrench for c, _ in pairs])
    r_w = np.array([r.wrench for _, r in pairs])
    d_force = np.linalg.norm(c_w[:, :3] - r_w[:, :3], axis=1)
    allowed = np.maximum(tolerance.force, tolerance.force_relative * np.linalg.norm(r_w[:, :3], axis=1))
    return FidelityReport(
        force=float(d_force.max()),
        torque=float(np.abs(c_w[:, 3:] - r_w[:, 3:]).max()),
        joint=float(np.abs(np.array([c.q for c, _ in pairs]) - [r.q for _, r in pairs]).max()),
        tip_position=float(np.abs(np.array([c.tip_position for c, _ in pairs]) - [r.tip_position for _, r in pairs]).max()),
        engaged_mismatches=sum(c.engaged != r.engaged for c, r in pairs),
        failures=failures,
        worst_force_margin=float((d_force / allowed).max()),
    )


@dataclass(frozen=True)
class ScanFidelityTolerance:
    """How close a scan must come to the reference scan (the same scan, SAP 1 ms).

    A tilted bit rests on one edge of its contact with the head, and where a contact
    that is nearly a line or spans two patches sits moves with small differences in the
    tilt's path, so a few of a scan's offsets jump by a millimetre or more between step
    sizes while most agree to a few hundredths. The tolerance is therefore on the
    spread of the offset deviations (their median and 90th percentile) besides the
    axial force and the tip height, which must agree everywhere.
    """

    offset_median: float = 0.1e-3  # m
    offset_p90: float = 0.6e-3  # m
    force: float = 0.2  # N, or force_relative of |F_z|, whichever is larger
    force_relative: float = 0.02
    tip_z: float = 0.05e-3  # m


@dataclass(frozen=True)
class ScanFidelityReport:
    offset_median: float
    offset_p90: float
    offset_max: float
    force: float
    tip_z: float
    located_mismatches: int  # tilts where one scan located a contact and the other did not
    failures: int
    worst_force_margin: float

    def passes(self, tolerance: ScanFidelityTolerance) -> bool:
        return (
            self.failures == 0
            and self.located_mismatches == 0
            and self.offset_median <= tolerance.offset_median
            and self.offset_p90 <= tolerance.offset_p90
            and self.worst_force_margin <= 1.0
            and self.tip_z <= tolerance.tip_z
        )

    def lines(self, tolerance: ScanFidelityTolerance) -> list[str]:
        return [
            f"contact offset  median |d| {self.offset_median * 1e3:.3f} mm (allowed {tolerance.offset_median * 1e3:.2f}), "
            f"p90 {self.offset_p90 * 1e3:.3f} mm (allowed {tolerance.offset_p90 * 1e3:.2f}), max {self.offset_max * 1e3:.2f} mm",
            f"axial force     max |dFz| {self.force:.3f} N (allowed max({tolerance.force} N, {tolerance.force_relative:.0%} |Fz|); "
            f"worst use {self.worst_force_margin:.0%})",
            f"tip height      max |dz| {self.tip_z * 1e3:.3f} mm (allowed {tolerance.tip_z * 1e3:.2f})",
            f"located flag    {self.located_mismatches} mismatches; failed episodes {self.failures}",
        ]


def compare_scans(candidate: list[ProbeResult], reference: list[ProbeResult], tolerance: ScanFidelityTolerance) -> ScanFidelityReport:
    """Scan by scan, tilt by tilt (:data:`forcealign.scenario.SCAN_COLUMNS`)."""
    pairs, failures = _ok_pairs(candidate, reference)
    if not pairs:
        return ScanFidelityReport(np.inf, np.inf, np.inf, np.inf, np.inf, 0, failures, np.inf)
    c_scan = np.array([c.scan for c, _ in pairs])
    r_scan = np.array([r.scan for _, r in pairs])
    c_tilts, r_tilts = c_scan[:, 1:].reshape(len(pairs), -1, 3), r_scan[:, 1:].reshape(len(pairs), -1, 3)
    c_located, r_located = np.isfinite(c_tilts[..., 0]), np.isfinite(r_tilts[..., 0])
    both = c_located & r_located
    offsets = np.linalg.norm(c_tilts[..., :2] - r_tilts[..., :2], axis=-1)[both]
    d_force = np.abs(c_tilts[..., 2] - r_tilts[..., 2])
    allowed = np.maximum(tolerance.force, tolerance.force_relative * np.abs(r_tilts[..., 2]))
    return ScanFidelityReport(
        offset_median=float(np.median(offsets)) if offsets.size else 0.0,
        offset_p90=float(np.percentile(offsets, 90)) if offsets.size else 0.0,
        offset_max=float(offsets.max()) if offsets.size else 0.0,
        force=float(d_force.max()),
        tip_z=float(np.abs(c_scan[:, 0] - r_scan[:, 0]).max()),
        located_mismatches=int((c_located != r_located).sum()),
        failures=failures,
        worst_force_margin=float((d_force / allowed).max()),
    )


def reference_scan_scenario() -> ScenarioConfig:
    """The reference protocol (1 ms) with the ``scan`` preset's tilt scan: what a scan at the
    preset's step is held to, the same scan (tilts, holds) at the fine step, its readings
    averaged over the same time. ``read_samples`` counts readings, so at a tenth of the step
    the reference averages ten times as many."""
    preset, reference = load_scenario("scan"), load_scenario("reference")
    scan = preset.probe.scan
    assert scan is not None, "the scan preset sets probe.scan"
    window = scan.read_samples * preset.simulation.time_step
    samples = max(1, round(window / reference.simulation.time_step))
    probe = reference.probe.model_copy(update={"scan": ScanConfig.model_validate({**scan.model_dump(), "read_samples": samples})})
    return reference.model_copy(update={"probe": probe})
