"""Strategies and predictors by name: one registry, configs and overrides, clear errors."""

from __future__ import annotations

import typing

import pytest

from forcealign.fasten import registry
from forcealign.fasten.config import FasteningConfig, ScanTurnConfig, StrategyName
from forcealign.fasten.predictors import ModelPredictor, Oracle, ScanModels, Zero
from forcealign.fasten.strategies import PaperStrategy, ScanTurnStrategy


def test_every_strategy_name_loads_its_class_with_its_default_config():
    assert set(registry.STRATEGIES) == set(typing.get_args(StrategyName))
    paper, scan = registry.load("paper"), registry.load("scan-turn")
    assert isinstance(paper, PaperStrategy) and not paper.needs_scan and paper.target == "misalignment"
    assert isinstance(scan, ScanTurnStrategy) and scan.needs_scan and scan.config == ScanTurnConfig()


def test_overrides_apply_dotted_and_are_validated():
    strategy = registry.load("scan-turn", overrides=["turn=false", "axial.force=6.0"])
    assert strategy.config.turn is False and strategy.config.axial.force == 6.0
    assert ScanTurnConfig().turn is True  # the default is not mutated
    with pytest.raises(ValueError, match="turn_within"):
        registry.load("scan-turn", overrides=["turn_within=0.5"])
    with pytest.raises(ValueError, match="unknown strategy 'guess'; the strategies are: paper, scan-turn"):
        registry.load("guess")


def test_a_recorded_config_names_its_strategy():
    config = FasteningConfig.model_validate({"strategy": {"name": "scan-turn", "turn": False}})
    assert isinstance(registry.of(config.strategy), ScanTurnStrategy) and config.strategy.turn is False
    assert isinstance(registry.of(FasteningConfig().strategy), PaperStrategy)


def test_the_strategy_picks_the_predictor_its_models_need(tmp_path):
    scan = registry.load("scan-turn", overrides=["fine_range=0.002"])
    factory = registry.predictor_for(scan, "c", "f")
    assert factory == ScanModels("c", "f", 0.002)
    assert registry.predictor_for(registry.load("paper"), "m") == ModelPredictor("m")
    with pytest.raises(ValueError, match="a fine model is for the scan-turn strategy only"):
        registry.predictor_for(registry.load("paper"), "m", "f")
    assert registry.predictor("zero") == Zero()
    oracle = registry.predictor("oracle", true_pose=(0.5, 0.0, 0.1), target="misalignment_E")
    assert isinstance(oracle, Oracle) and oracle.fingerprint()["target"] == "misalignment_E"
    # In simulation the oracle is told each trial's pose; its error is part of what a resume compares.
    per_trial = registry.method("scan-turn", reference="oracle", oracle_error=(0.003, 0.0006)).predictor
    assert per_trial.fingerprint() == {"kind": "oracle", "true_pose": None, "target": "misalignment_E", "error": [0.003, 0.0006]}
    with pytest.raises(ValueError, match="an oracle error goes with the oracle reference"):
        registry.method("scan-turn", reference="zero", oracle_error=(0.003, 0.0))
    with pytest.raises(ValueError, match="unknown predictor 'psychic'"):
        registry.predictor("psychic")


def test_touch_off_points_that_could_both_land_on_the_head_are_refused_for_that_head():
    from forcealign.scenario import load_scenario

    scan = load_scenario("scan")
    close = ["touch_off_offsets=[[0.0, 0.04], [0.03, 0.04]]"]  # 30 mm apart
    # The paper's 9/16 in head and its socket: a bit can touch the head from up to 20.8 mm off its axis.
    with pytest.raises(ValueError, match=r"30\.0 mm apart: both could land on the head and agree; give offsets at least 41\.7 mm"):
        registry.method("scan-turn", reference="zero", strategy_overrides=close, scenario=scan)
    # A smaller head and socket (M5-sized): the same points are far enough apart.
    small = scan.model_copy(update={"fastener": scan.fastener.model_copy(
        update={"head_across_flats": 0.008, "socket_across_flats": 0.0084, "socket_wall_thickness": 0.002})})
    registry.method("scan-turn", reference="zero", strategy_overrides=close, scenario=small).strategy.check(small)
    # Without the touch-off the offsets are never used, so nothing is refused.
    registry.method("scan-turn", reference="zero", strategy_overrides=[*close, "touch_off=false"], scenario=scan)
    # The defaults hold for every fastener preset.
    from forcealign.pipeline.fasteners import fastener_presets

    for preset in fastener_presets().values():
        ScanTurnConfig().check(scan.model_copy(update={"fastener": preset.fastener}))
