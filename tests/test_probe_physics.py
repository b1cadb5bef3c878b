"""Physics of the probe episode at the default (paper) settings: trends of the paper's
Figure 3, engagement, force limits, settling, determinism, sensor consistency."""

import math

import numpy as np
import pytest

from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides
from forcealign.sim.episode import ProbeRequest, ProbeSimulator

OFFSETS = (-0.010, -0.005, 0.005, 0.010)


@pytest.fixture(scope="module")
def simulator() -> ProbeSimulator:
    return ProbeSimulator(ScenarioConfig())


@pytest.fixture(scope="module")
def results(simulator):
    runs = {("aligned", 0.0): simulator.run(ProbeRequest(PlanarPose()))}
    for axis in ("x", "y"):
        for offset in OFFSETS:
            runs[(axis, offset)] = simulator.run(ProbeRequest(PlanarPose(**{axis: offset})))
    return runs


def test_every_episode_succeeds(results):
    failed = {key: r.error for key, r in results.items() if not r.ok}
    assert not failed


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("offset", OFFSETS)
def test_lateral_force_sign_follows_offset_and_fz_dominates(results, axis, offset):
    fx, fy, fz = results[(axis, offset)].wrench[:3]
    lateral = fx if axis == "x" else fy
    assert math.copysign(1.0, lateral) == math.copysign(1.0, offset), (axis, offset, fx, fy)
    assert fz > 5.0 * max(abs(fx), abs(fy)), (fx, fy, fz)


def test_aligned_bit_slides_over_head_to_seated_depth(simulator, results):
    aligned = results[("aligned", 0.0)]
    assert aligned.engaged
    seated = simulator.probe.belief.seated_tip_z
    assert abs(aligned.tip_position[2] - seated) < 0.5e-3, (aligned.tip_position, seated)
    assert np.allclose(aligned.tip_position[:2], (0.55, 0.0), atol=1e-3)


@pytest.mark.parametrize("axis", ["x", "y"])
@pytest.mark.parametrize("offset", OFFSETS)
def test_misaligned_bit_rests_on_the_head(simulator, results, axis, offset):
    result = results[(axis, offset)]
    assert not result.engaged
    assert result.tip_position[2] == pytest.approx(simulator.probe.belief.head_top, abs=0.5e-3)


def test_contact_force_stays_below_40_newtons(results):
    peaks = {key: r.peak_force for key, r in results.items()}
    assert max(peaks.values()) < 40.0, peaks


def test_wrench_settles_within_two_seconds_of_first_contact(results):
    for key, r in results.items():
        assert 0.0 < r.first_contact_time < r.sim_time, key
        assert r.settle_time <= 2.0, (key, r.settle_time)


def test_same_config_gives_identical_result_on_a_fresh_and_a_reused_simulator(simulator, results):
    reused = simulator.run(ProbeRequest(PlanarPose(x=0.005)))
    fresh = ProbeSimulator(ScenarioConfig()).run(ProbeRequest(PlanarPose(x=0.005)))
    reference = results[("x", 0.005)].to_dict()
    for record in (reused.to_dict(), fresh.to_dict()):
        record.pop("compute_time")
        reference.pop("compute_time", None)
        assert record == reference


def test_sensor_reads_the_sum_of_contact_forces_on_the_bit(simulator):
    result = simulator.run(ProbeRequest(PlanarPose(y=0.004)))
    scene = simulator.scene
    context = scene.plant.GetMyContextFromRoot(simulator.context)
    contacts = scene.plant.get_contact_results_output_port().Eval(context)
    inspector = scene.scene_graph.model_inspector()
    bit_frame = scene.plant.GetBodyFrameIdOrThrow(scene.arm.tool.index())
    total = np.zeros(3)
    for i in range(contacts.num_hydroelastic_contacts()):
        info = contacts.hydroelastic_contact_info(i)
        on_M = info.F_Ac_W().translational()
        total += on_M if inspector.GetFrameId(info.contact_surface().id_M()) == bit_frame else -on_M
    assert contacts.num_hydroelastic_contacts() > 0
    # Settled, so the tool's acceleration is negligible and the weld carries exactly the contact.
    assert np.allclose(result.wrench[:3], total, atol=0.05), (result.wrench[:3], total)


@pytest.mark.parametrize("misalignment", [PlanarPose(x=-0.0118, y=-0.01468, theta=-0.0663), PlanarPose(x=0.015, y=0.015)])
def test_a_socket_that_misses_the_head_lands_on_the_surface_below_40_newtons(simulator, misalignment):
    result = simulator.run(ProbeRequest(misalignment))
    assert result.ok and not result.engaged
    assert result.tip_position[2] == pytest.approx(ScenarioConfig().scene.surface_height, abs=0.3e-3)
    assert result.peak_force < 40.0


def test_picking_the_descent_up_near_contact_changes_no_feature(results):
    """The pickup skips only free motion the arm tracks exactly: the features match a
    run that simulates the whole descent from rest far inside the fidelity tolerance."""
    whole = ProbeSimulator(ScenarioConfig(probe={"pickup_clearance": None}))
    for key in (("x", 0.005), ("y", -0.010)):
        picked, full = results[key], whole.run(ProbeRequest(PlanarPose(**{key[0]: key[1]})))
        assert picked.series_time[0] > 0.5 and full.series_time[0] == 0.0
        assert picked.first_contact_time == full.first_contact_time
        assert np.allclose(picked.wrench[:3], full.wrench[:3], atol=0.02)
        assert np.allclose(picked.q, full.q, atol=1e-3)
        assert np.allclose(picked.tip_position, full.tip_position, atol=2e-5)


def test_a_pickup_above_the_standoff_is_refused_with_both_values():
    with pytest.raises(ValueError, match=r"probe.pickup_clearance = 0.005 m must be below probe.standoff = 0.003 m"):
        ScenarioConfig(probe={"pickup_clearance": 0.005})


def test_a_chamfered_entry_seats_a_bit_a_sharp_socket_leaves_on_the_head():
    # 1.2 mm off along a flat: past the 0.75 mm either side the play leaves, within the chamfer.
    off = PlanarPose(x=0.0012)
    step = ["simulation.time_step=0.01"]
    sharp_simulator = ProbeSimulator(apply_overrides(ScenarioConfig(), step))
    sharp = sharp_simulator.run(ProbeRequest(off))
    chamfered = ProbeSimulator(apply_overrides(ScenarioConfig(), [*step, "fastener.socket_chamfer=0.001"])).run(ProbeRequest(off))
    head_top = sharp_simulator.probe.belief.head_top
    assert not sharp.engaged and sharp.tip_position[2] > head_top - 0.0005  # resting on the head top
    assert chamfered.engaged and chamfered.tip_position[2] < head_top - 0.002  # over the head, past half its depth
