import pytest

from forcealign.scenario import ScenarioConfig, apply_overrides


@pytest.fixture(scope="session")
def fast_scenario() -> ScenarioConfig:
    """A cheap scenario for tests of plumbing (CLI, files), not of physics fidelity."""
    return apply_overrides(ScenarioConfig(), ["simulation.time_step=0.005"])
