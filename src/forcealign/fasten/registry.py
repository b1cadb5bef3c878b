"""The fastening strategies, predictors and methods by name: one place to look them up.

    strategy = registry.load("scan-turn", overrides=["turn=false"])
    factory = registry.predictor("scan-models", coarse_dir="models/scan-coarse", fine_dir="models/scan-fine")
    chosen = registry.method("scan-turn", "models/scan-coarse", "models/scan-fine")
    chosen.scenario, chosen.predictor, chosen.fastening

Each name maps to a class and its config class, as mujoco_playground's
``registry.load(name, config, overrides)`` does for environments. A *method* is a
strategy with its predictor, the scenario it runs in and the loop's config:
:func:`method` decides all four, and the CLI, ``reproduce``, ``robustness`` and the x-y
study choose a method only through it (its scenario through
:func:`forcealign.fasten.scenarios.method_scenario`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args

from forcealign.fasten.config import (
    STRATEGY_CONFIGS,
    FasteningConfig,
    ReferenceName,
    ScanTurnConfig,
    StrategyConfig,
    StrategyName,
    strategy_config,
)
from forcealign.fasten.predictors import PREDICTORS, PredictorFactory, PredictorName
from forcealign.fasten.scenarios import check_fastener, method_scenario
from forcealign.fasten.strategies import PaperStrategy, ScanTurnStrategy, Strategy
from forcealign.learn.io import training_scenario
from forcealign.scenario import PlanarPose, ScenarioConfig

STRATEGIES: dict[StrategyName, type[Strategy]] = {
    "paper": PaperStrategy,
    "scan-turn": ScanTurnStrategy,
}
assert set(STRATEGIES) == set(get_args(StrategyName)), "every StrategyName needs a class"
assert all(STRATEGY_CONFIGS[name] is cls.Config for name, cls in STRATEGIES.items()), "a strategy's config class is its config's"


def _lookup(name: str) -> type[Strategy]:
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}; the strategies are: {', '.join(STRATEGIES)}")
    return STRATEGIES[name]


def load(name: str, config: StrategyConfig | None = None, overrides: Sequence[str] = ()) -> Strategy:
    """The strategy ``name`` with ``config`` (default: its own defaults) and dotted
    ``overrides`` applied, e.g. ``["turn=false", "axial.force=6.0"]``."""
    return _lookup(name)(strategy_config(name, overrides, config))


def of(config: StrategyConfig) -> Strategy:
    """The strategy a (recorded) config names."""
    return load(config.name, config)


def predictor(name: PredictorName | str, **settings: Any) -> PredictorFactory:
    """A picklable predictor factory by name (``fasten.predictors.PREDICTORS``)."""
    if name not in PREDICTORS:
        raise ValueError(f"unknown predictor {name!r}; the predictors are: {', '.join(PREDICTORS)}")
    factory: PredictorFactory = PREDICTORS[name](**settings)
    return factory


def predictor_for(strategy: Strategy, model: str, fine_model: str | None = None) -> PredictorFactory:
    """The predictor a strategy reads its trained models through: the settled-wrench
    model for the paper's loop, the coarse (and optionally fine) scan models for scan
    and turn, whose fine range it takes from the strategy's config."""
    if isinstance(strategy.config, ScanTurnConfig):
        return predictor("scan-models", coarse_dir=model, fine_dir=fine_model, fine_range=strategy.config.fine_range)
    if fine_model is not None:
        raise ValueError(f"a fine model is for the scan-turn strategy only, not {strategy.name!r}")
    return predictor("model", model_dir=model)


@dataclass(frozen=True)
class Method:
    """A fastening method as it runs: its strategy, the scenario its probes run in, the
    predictor it asks (a picklable factory, built in each worker) and the loop's config."""

    strategy: Strategy
    scenario: ScenarioConfig
    predictor: PredictorFactory
    fastening: FasteningConfig


def method(
    name: StrategyName | str,
    model: str | Path | None = None,
    fine_model: str | Path | None = None,
    *,
    reference: ReferenceName | None = None,
    true_pose: PlanarPose | None = None,
    oracle_error: tuple[float, float] = (0.0, 0.0),
    strategy_overrides: Sequence[str] = (),
    scenario: ScenarioConfig | None = None,
    scenario_overrides: Sequence[str] = (),
    fastening: FasteningConfig | None = None,
) -> Method:
    """The one place a method is decided: strategy ``name`` (with ``strategy_overrides``)
    reading its trained ``model`` (and, for scan and turn, ``fine_model``), or instead a
    ``reference`` predictor that checks the loop without learning ('oracle', told
    ``true_pose`` or, in simulation, each trial's, and answering with ``oracle_error``'s
    per-axis spread, far and near, as :class:`~forcealign.fasten.predictors.OraclePredictor`;
    or 'zero'), in the scenario :func:`method_scenario` gives. ``fastening``
    sets the loop (default :class:`FasteningConfig`'s), its strategy replaced by this one.
    Model paths are resolved, so the factory works from any worker's directory."""
    strategy = load(name, overrides=strategy_overrides)
    if (model is None) == (reference is None):
        raise ValueError("a method needs exactly one of a trained model or a reference predictor (oracle or zero)")
    if fine_model is not None and model is None:
        raise ValueError("a fine model goes with a trained (coarse) model: a reference needs no scan models")
    if oracle_error != (0.0, 0.0) and reference != "oracle":
        raise ValueError("an oracle error goes with the oracle reference")
    factory: PredictorFactory
    if model is not None:
        factory = predictor_for(strategy, str(Path(model).resolve()), None if fine_model is None else str(Path(fine_model).resolve()))
    elif reference == "oracle":
        factory = predictor("oracle", true_pose=None if true_pose is None else true_pose.as_tuple(), target=strategy.target,
                            error=tuple(oracle_error))
    else:
        factory = predictor("zero")
    chosen = method_scenario(name, model, scenario=scenario, scenario_overrides=scenario_overrides)
    strategy.check(chosen)  # here, before any worker starts, as the loop will again
    if fine_model is not None:
        check_fastener(fine_model, training_scenario(fine_model), chosen)
    loop = (fastening or FasteningConfig()).model_copy(update={"strategy": strategy.config})
    return Method(strategy, chosen, factory, loop)
