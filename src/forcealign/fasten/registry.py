"""The fastening strategies and predictors by name: one place to look them up.

    strategy = registry.load("scan-turn", overrides=["turn=false"])
    factory = registry.predictor("scan-models", coarse="models/scan-coarse", fine="models/scan-fine")

Each name maps to a class and its config class, as mujoco_playground's
``registry.load(name, config, overrides)`` does for environments. The CLI, the
evaluation and ``reproduce`` choose a strategy or predictor only through here.
"""

from __future__ import annotations

from typing import Any, get_args

from forcealign.fasten.config import StrategyConfig, StrategyName
from forcealign.fasten.predictors import PREDICTORS, PredictorFactory, PredictorName
from forcealign.fasten.strategies import PaperStrategy, ScanTurnStrategy
from forcealign.overrides import apply_dotted

STRATEGIES: dict[StrategyName, type[PaperStrategy] | type[ScanTurnStrategy]] = {
    "paper": PaperStrategy,
    "scan-turn": ScanTurnStrategy,
}
assert set(STRATEGIES) == set(get_args(StrategyName)), "every StrategyName needs a class"


def strategy_names() -> tuple[str, ...]:
    return tuple(STRATEGIES)


def _lookup(name: str) -> type[PaperStrategy] | type[ScanTurnStrategy]:
    if name not in STRATEGIES:
        raise ValueError(f"unknown strategy {name!r}; the strategies are: {', '.join(STRATEGIES)}")
    return STRATEGIES[name]  # type: ignore[index]


def load(name: str, config: StrategyConfig | None = None, overrides: list[str] | tuple[str, ...] = ()):
    """The strategy ``name`` with ``config`` (default: its own defaults) and dotted
    ``overrides`` applied, e.g. ``["turn=false", "axial.force=6.0"]``."""
    cls = _lookup(name)
    base = config if config is not None else cls.Config()
    if not isinstance(base, cls.Config):
        raise ValueError(f"strategy {name!r} takes a {cls.Config.__name__}, not a {type(base).__name__}")
    if overrides:
        base = cls.Config.model_validate(apply_dotted(base.model_dump(), list(overrides), "field=value"))
    return cls(base)


def of(config: StrategyConfig):
    """The strategy a (recorded) config names."""
    return load(config.name, config)


def predictor(name: PredictorName | str, **settings: Any) -> PredictorFactory:
    """A picklable predictor factory by name (``fasten.predictors.PREDICTORS``)."""
    if name not in PREDICTORS:
        raise ValueError(f"unknown predictor {name!r}; the predictors are: {', '.join(PREDICTORS)}")
    return PREDICTORS[name](**settings)  # type: ignore[index]


def predictor_for(strategy, model: str, fine_model: str | None = None) -> PredictorFactory:
    """The predictor a strategy reads its trained models through: the settled-wrench
    model for the paper's loop, the coarse (and optionally fine) scan models for scan
    and turn, whose fine range it takes from the strategy's config."""
    if strategy.needs_scan:
        return predictor("scan-models", coarse_dir=model, fine_dir=fine_model, fine_range=strategy.config.fine_range)
    if fine_model is not None:
        raise ValueError(f"a fine model is for the scan-turn strategy only, not {strategy.name!r}")
    return predictor("model", model_dir=model)
