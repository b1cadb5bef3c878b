"""The scenario a fastening method's probes run in: the protocol its models learned.

``forcealign.fasten.registry.method`` decides a method through :func:`method_scenario`;
it lives apart so that the CLI can check a scenario override against it before Drake
loads (it needs pydantic, numpy and a model's card, nothing else).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from forcealign.fasten.config import StrategyName
from forcealign.learn.io import training_scenario
from forcealign.scenario import ScenarioConfig, apply_overrides, load_scenario

# The scenario preset a method runs in without a trained model (with a reference predictor).
DEFAULT_SCENARIOS: dict[StrategyName, str] = {"paper": "default", "scan-turn": "scan"}


def method_scenario(
    name: StrategyName | str,
    model: str | Path | None = None,
    *,
    scenario: ScenarioConfig | None = None,
    scenario_overrides: Sequence[str] = (),
) -> ScenarioConfig:
    """The scenario of strategy ``name``'s probes: the one ``model`` was trained in (a model
    is valid only for the protocol it learned), or without a model the strategy's default
    scenario preset (:data:`DEFAULT_SCENARIOS`); ``scenario`` replaces either, and
    ``scenario_overrides`` apply last."""
    if scenario is None:
        if model is not None:
            scenario = training_scenario(model)
        elif name in DEFAULT_SCENARIOS:
            scenario = load_scenario(DEFAULT_SCENARIOS[name])
        else:
            raise ValueError(f"unknown strategy {name!r}; the strategies are: {', '.join(DEFAULT_SCENARIOS)}")
    return apply_overrides(scenario, list(scenario_overrides))
