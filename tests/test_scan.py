"""The tilt scan: where the contact sits under each tilt points at the head, the axial force
is held, and the reading depends on the misalignment relative to the estimate only."""

import math

import numpy as np
import pytest

from forcealign.data import preset
from forcealign.scenario import SCAN_COLUMNS, SCAN_DIRECTIONS, PlanarPose, ScenarioConfig
from forcealign.sim.episode import ProbeRequest, ProbeSimulator, in_frame_of

SCENARIO = preset("scan-coarse").scenario_config()  # the protocol the scan models learned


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
    assert tip_z == pytest.approx(simulator.head_top, abs=5e-4)  # resting on the head
    towards_head = -np.array(offset) / np.linalg.norm(offset)
    assert np.all(tilts[:, :2] @ towards_head > 0.002)
    np.testing.assert_allclose(tilts[:, 2], SCENARIO.probe.scan.axial.force, atol=1.5)


def test_a_centred_but_turned_bit_rests_all_round(simulator):
    _, tilts = _tilts(simulator.run(ProbeRequest(PlanarPose(theta=math.radians(25.0)))))
    assert np.linalg.norm(tilts[:, :2].mean(axis=0)) < 0.001  # the six corners carry it in turn
    assert np.all(np.linalg.norm(tilts[:, :2], axis=1) > 0.003)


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
