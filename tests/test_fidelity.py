"""The fidelity guards: the cheap default protocols must record the reference's physics
(the paper's protocol, SAP 1 ms, 4 s + 2 s), so speed work cannot silently change it.
One guards the plain probe (the default scenario), one the tilt scan (the scan preset)."""

import math

import numpy as np
import pytest

from forcealign.analysis.fidelity import FidelityTolerance, ScanFidelityTolerance, compare, compare_scans, reference_scan_scenario
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeRequest, ProbeSimulator

MISALIGNMENTS = [
    PlanarPose(),
    PlanarPose(x=0.006, y=-0.004, theta=0.2),
    PlanarPose(x=-0.011, y=0.009, theta=-0.35),
    PlanarPose(y=0.013, theta=0.1),
]
# Scans: the aligned case, two within the fine model's 3 mm, one for the coarse model.
SCAN_MISALIGNMENTS = [
    PlanarPose(),
    PlanarPose(x=0.0018, y=0.0018, theta=math.radians(1.0)),
    PlanarPose(x=-0.0004, y=0.0028, theta=math.radians(24.0)),
    PlanarPose(x=0.0103, y=-0.0032, theta=math.radians(-0.4)),
]


def _run(scenario, misalignments):
    simulator = ProbeSimulator(scenario)
    return [simulator.run(ProbeRequest(m)) for m in misalignments]


@pytest.fixture(scope="module")
def reference():
    return _run(load_scenario("reference"), MISALIGNMENTS)


@pytest.fixture(scope="module")
def reference_scans():
    return _run(reference_scan_scenario(), SCAN_MISALIGNMENTS)


# The probe guard simulates its misalignments at 1 ms (about 20 core-s): make test-slow runs it,
# and so should anyone who changes the protocol, the solver or the controller.
@pytest.mark.slow
def test_default_protocol_matches_the_reference_within_tolerance(reference):
    default = _run(ScenarioConfig(), MISALIGNMENTS)
    tolerance = FidelityTolerance()
    report = compare(default, reference, tolerance)
    assert report.passes(tolerance), "\n".join(report.lines(tolerance))
    # ...and it is the cheap protocol the guard is for, not the reference itself.
    assert max(r.sim_time for r in default) < 0.6 * min(r.sim_time for r in reference)
    assert ScenarioConfig().simulation.time_step >= 10 * load_scenario("reference").simulation.time_step


@pytest.mark.slow
def test_a_protocol_that_changes_the_contact_phase_fails_the_guard(reference):
    # Halving the contact phase changes the settled force by about 0.7 N.
    fast = _run(apply_overrides(ScenarioConfig(), ["probe.descent_duration=1.4"]), MISALIGNMENTS)
    assert not compare(fast, reference, FidelityTolerance()).passes(FidelityTolerance())


@pytest.fixture(scope="module")
def preset_scans():
    return _run(load_scenario("scan"), SCAN_MISALIGNMENTS)


# The scan guard simulates four scans at 1 ms (about 30 core-s): make test-slow runs it.
@pytest.mark.slow
def test_the_scan_presets_contact_offsets_match_the_reference_scan_within_tolerance(preset_scans, reference_scans):
    tolerance = ScanFidelityTolerance()
    report = compare_scans(preset_scans, reference_scans, tolerance)
    lines = "\n".join(report.lines(tolerance))
    assert report.offset_median <= tolerance.offset_median and report.offset_p90 <= tolerance.offset_p90, lines
    assert report.tip_z <= tolerance.tip_z and report.located_mismatches == 0 and report.failures == 0, lines
    assert load_scenario("scan").simulation.time_step >= 10 * load_scenario("reference").simulation.time_step


@pytest.mark.slow
def test_the_scan_presets_axial_force_matches_the_reference_scan_within_tolerance(preset_scans, reference_scans):
    tolerance = ScanFidelityTolerance()
    report = compare_scans(preset_scans, reference_scans, tolerance)
    assert report.worst_force_margin <= 1.0, "\n".join(report.lines(tolerance))


@pytest.mark.slow
def test_a_scan_whose_tilts_move_faster_fails_the_scan_guard(reference_scans):
    # Tilting in 0.1 s instead of 0.15 s moves the median contact offset 0.14 mm and the axial force 0.4 N.
    hurried = _run(load_scenario("scan", ["probe.scan.move_duration=0.1"]), SCAN_MISALIGNMENTS)
    assert not compare_scans(hurried, reference_scans, ScanFidelityTolerance()).passes(ScanFidelityTolerance())


def test_a_scan_refuses_a_step_longer_than_the_guard_holds():
    with pytest.raises(ValueError, match=r"simulation.time_step = 0.02 s is too long for a tilt scan"):
        apply_overrides(ScenarioConfig(), ["probe.scan={}"])


def _scan_result(scan, status="ok"):
    from forcealign.control.record import ProbeResult

    return ProbeResult(status=status, error="", screw_pose=(0, 0, 0), estimated_pose=(0, 0, 0), misalignment=(0, 0, 0), scan=tuple(scan))


def test_compare_scans_reads_offsets_forces_heights_and_lost_contacts():
    base = np.array([0.006] + [0.001, -0.002, 5.0] * 6)
    tolerance = ScanFidelityTolerance()
    same = compare_scans([_scan_result(base)], [_scan_result(base)], tolerance)
    assert same.passes(tolerance) and same.offset_max == 0.0

    one_jump = base.copy()
    one_jump[1] += 0.002  # one offset of twelve 2 mm off: the median and the 90th percentile hold
    report = compare_scans([_scan_result(one_jump), _scan_result(base)], [_scan_result(base)] * 2, tolerance)
    assert report.offset_max == pytest.approx(0.002) and report.offset_median == 0.0 and report.passes(tolerance)

    shifted = base.copy()
    shifted[1::3] += 0.0002  # every offset 0.2 mm off
    assert not compare_scans([_scan_result(shifted)], [_scan_result(base)], tolerance).passes(tolerance)

    pressed = base.copy()
    pressed[3::3] += 0.3  # 0.3 N more axial force in every tilt
    report = compare_scans([_scan_result(pressed)], [_scan_result(base)], tolerance)
    assert report.worst_force_margin == pytest.approx(1.5) and not report.passes(tolerance)

    lost = base.copy()
    lost[4:7] = np.nan  # the second tilt located no contact
    report = compare_scans([_scan_result(lost)], [_scan_result(base)], tolerance)
    assert report.located_mismatches == 1 and not report.passes(tolerance)

    failed = compare_scans([_scan_result(base, status="failed")], [_scan_result(base)], tolerance)
    assert failed.failures == 1 and not failed.passes(tolerance)


# A chamfered entry lets a bit up to about the chamfer beyond the play slide onto the head:
# the cases that need it (1.2 and 1.5 mm off, matched and turned), beside the aligned one.
CHAMFER = ["fastener.socket_chamfer=0.001"]
CHAMFER_MISALIGNMENTS = [
    PlanarPose(),
    PlanarPose(x=0.0012),
    PlanarPose(x=-0.001, y=0.001, theta=math.radians(3.0)),
    PlanarPose(y=0.0015, theta=math.radians(-2.0)),
    PlanarPose(x=0.006, y=-0.004, theta=0.2),
]


@pytest.mark.slow
def test_a_chamfered_socket_at_10_ms_matches_its_reference_within_tolerance():
    # The default protocol at the step scan and turn runs in (the scan preset, without its scan).
    at_10_ms = _run(apply_overrides(ScenarioConfig(), [*CHAMFER, "simulation.time_step=0.01"]), CHAMFER_MISALIGNMENTS)
    reference = _run(load_scenario("reference", CHAMFER), CHAMFER_MISALIGNMENTS)
    tolerance = FidelityTolerance()
    report = compare(at_10_ms, reference, tolerance)
    assert report.passes(tolerance), "\n".join(report.lines(tolerance))
    # The chamfer is what seats the bits beyond the play (0.75 mm either side of the head);
    # 1.5 mm off across a corner (y) is past it.
    assert [r.engaged for r in reference] == [True, True, True, False, False]


def test_a_chamfered_socket_refuses_a_step_longer_than_its_guard_holds():
    with pytest.raises(ValueError, match=r"simulation.time_step = 0.02 s is too long for a chamfered socket"):
        apply_overrides(ScenarioConfig(), CHAMFER)
