"""The tilt scan: where the contact sits under each tilt points at the head, the axial force
is held, and the reading depends on the misalignment relative to the estimate only."""

import math

import numpy as np
import pytest

from forcealign.analysis.inspect import scan_by_tilt
from forcealign.control.record import in_frame_of
from forcealign.scenario import SCAN_COLUMNS, SCAN_DIRECTIONS, PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeRequest, ProbeSimulator

SCENARIO = load_scenario("scan")  # the protocol of the scan presets' models


@pytest.fixture(scope="module")
def simulator():
    return ProbeSimulator(SCENARIO)


def _tilts(result):
    scan = np.array(result.scan)
    assert scan.shape == (len(SCAN_COLUMNS),)
    return scan[0], scan[1:].reshape(SCAN_DIRECTIONS, 3)


@pytest.mark.parametrize("offset", [(0.003, 0.0), (0.0, 0.003), (-0.003, 0.0), (0.0, -0.003)])
def test_the_contact_sits_on_the_head_side_of_the_bit(simulator, offset):
    """Bit off by d: the head is at -d from the bit axis, and so is every tilt's contact."""
    result = simulator.run(ProbeRequest(PlanarPose(x=offset[0], y=offset[1])))
    tip_z, tilts = _tilts(result)
    assert tip_z == pytest.approx(simulator.probe.belief.head_top, abs=5e-4)  # resting on the head
    towards_head = -np.array(offset) / np.linalg.norm(offset)
    assert np.all(tilts[:, :2] @ towards_head > 0.002)
    np.testing.assert_allclose(tilts[:, 2], SCENARIO.probe.scan.axial.force, atol=1.5)


def test_a_centred_but_turned_bit_rests_on_the_rim(simulator):
    """Centred but turned off the head, the bit rests on the head's corners: every tilt finds
    the contact on the rim, and the contacts spread over the head instead of pointing one way.
    (Without SAP's near-rigid regularisation a tilt can stay on the corner the previous tilt
    loaded, so the six do not average to the centre: benchmarks/scan_reading.py.)"""
    _, tilts = _tilts(simulator.run(ProbeRequest(PlanarPose(theta=math.radians(25.0)))))
    radii = np.linalg.norm(tilts[:, :2], axis=1)
    assert np.all((radii > 0.003) & (radii < 0.0095))
    assert np.ptp(tilts[:, 0]) > 0.008  # contacts on both sides of the axis, not one half like an offset bit


def test_each_tilt_from_level_loads_its_own_low_side():
    """The scan's physics: tilted about the axis at angle a, the bit rests on the side at a - 90 deg,
    where Drake's contact surfaces put the centre of pressure, and the wrench says so too."""
    bare = ProbeSimulator(apply_overrides(SCENARIO, ["probe.scan=null"]))
    for k in (0, 3, 4):
        (reading,) = scan_by_tilt(bare, PlanarPose(theta=math.radians(25.0)), SCENARIO.probe.scan, (k,))
        low_side = np.array([math.sin(k * math.pi / 3.0), -math.cos(k * math.pi / 3.0)])
        assert reading["cop"] @ low_side > 0.003 and reading["recorded"] @ low_side > 0.002, (k, reading)


def test_the_scan_reads_the_misalignment_relative_to_the_estimate(simulator):
    """The same misalignment in E at two screw rotations gives the same scan."""
    d_E, dtheta = np.array([0.002, -0.003]), math.radians(10.0)
    scans = []
    for screw_theta in (0.0, math.radians(25.0)):
        screw = SCENARIO.scene.screw_pose + PlanarPose(theta=screw_theta)
        estimate_theta = screw_theta + dtheta
        d_W = in_frame_of(PlanarPose(theta=-estimate_theta), d_E)
        result = simulator.run(ProbeRequest(PlanarPose(x=d_W[0], y=d_W[1], theta=dtheta), screw_pose=screw))
        np.testing.assert_allclose(result.misalignment_E[:2], d_E, atol=1e-12)
        scans.append(_tilts(result)[1])
    np.testing.assert_allclose(scans[0][:, :2], scans[1][:, :2], atol=0.0015)


def test_without_a_scan_the_record_holds_nan(simulator):
    result = ProbeSimulator(ScenarioConfig()).run(ProbeRequest(PlanarPose(x=0.003)))
    assert np.all(np.isnan(result.scan))
