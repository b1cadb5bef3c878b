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
from forcealign.scenario import PerturbationConfig, ScenarioConfig, apply_overrides, load_scenario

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
    is valid only for the protocol it learned), nominal, or without a model the strategy's default
    scenario preset (:data:`DEFAULT_SCENARIOS`); ``scenario`` replaces either, and
    ``scenario_overrides`` apply last."""
    fitted = training_scenario(model) if model is not None else None
    if scenario is None:
        if fitted is not None:
            # The protocol, not the cell: a domain-randomised set's perturbation describes its
            # data, and the cell a method fastens in is the caller's (scenario_overrides).
            scenario = fitted.model_copy(update={"perturbation": PerturbationConfig()})
        elif name in DEFAULT_SCENARIOS:
            scenario = load_scenario(DEFAULT_SCENARIOS[name])
        else:
            raise ValueError(f"unknown strategy {name!r}; the strategies are: {', '.join(DEFAULT_SCENARIOS)}")
    chosen = apply_overrides(scenario, list(scenario_overrides))
    if fitted is not None and model is not None:
        check_fastener(model, fitted, chosen)
    return chosen


def check_fastener(model: str | Path, fitted: ScenarioConfig, scenario: ScenarioConfig) -> None:
    """Refuse (ValueError) a ``scenario`` whose fastener is not the one ``model`` was fitted
    for (``fitted``: its training scenario): a scan of another head or socket is a scan
    the model never saw, and it would answer all the same."""
    if scenario.fastener == fitted.fastener:
        return
    theirs, ours = fitted.fastener.model_dump(), scenario.fastener.model_dump()
    field = next(name for name in ours if ours[name] != theirs[name])
    raise ValueError(
        f"the model {model} was fitted for fastener.{field} = {theirs[field]}, not {ours[field]}: "
        "collect scans of this fastener and train models for it"
    )
