"""The fidelity guard: the cheap default protocol must record the reference's physics
(the paper's protocol, SAP 1 ms, 4 s + 2 s), so speed work cannot silently change it."""

import pytest

from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeRequest, ProbeSimulator
from forcealign.sim.fidelity import FidelityTolerance, compare

MISALIGNMENTS = [
    PlanarPose(),
    PlanarPose(x=0.006, y=-0.004, theta=0.2),
    PlanarPose(x=-0.011, y=0.009, theta=-0.35),
    PlanarPose(y=0.013, theta=0.1),
]


@pytest.fixture(scope="module")
def reference():
    simulator = ProbeSimulator(load_scenario("reference"))
    return [simulator.run(ProbeRequest(m)) for m in MISALIGNMENTS]


def test_default_protocol_matches_the_reference_within_tolerance(reference):
    simulator = ProbeSimulator(ScenarioConfig())
    default = [simulator.run(ProbeRequest(m)) for m in MISALIGNMENTS]
    tolerance = FidelityTolerance()
    report = compare(default, reference, tolerance)
    assert report.passes(tolerance), "\n".join(report.lines(tolerance))
    # ...and it is the cheap protocol the guard is for, not the reference itself.
    assert max(r.sim_time for r in default) < 0.6 * min(r.sim_time for r in reference)


def test_a_protocol_that_changes_the_contact_phase_fails_the_guard(reference):
    # Halving the contact phase changes the settled force by about 0.7 N.
    simulator = ProbeSimulator(apply_overrides(ScenarioConfig(), ["probe.descent_duration=1.4"]))
    fast = [simulator.run(ProbeRequest(m)) for m in MISALIGNMENTS]
    assert not compare(fast, reference, FidelityTolerance()).passes(FidelityTolerance())
