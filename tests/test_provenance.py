"""Every backward-compatibility rule of forcealign.provenance, with the old record it reads."""

from __future__ import annotations

import json

from forcealign.evaluate import evaluate, read_results
from forcealign.fasten.config import FasteningConfig, PaperConfig, ScanTurnConfig
from forcealign.provenance import FORMATS, recorded_fastening, recorded_scenario, simulation_code_hash, trial_code_hash
from forcealign.scenario import ScenarioConfig
from test_evaluate_helpers import CHEAP, SHORT, ZeroFactory


def test_a_scenario_recorded_before_the_pickup_existed_keeps_the_whole_descent():
    """Models trained on data from before probe.pickup_clearance existed are evaluated
    in the protocol they learned, not today's default."""
    old = ScenarioConfig().model_dump(mode="json")
    del old["probe"]["pickup_clearance"]
    assert recorded_scenario(old).probe.pickup_clearance is None
    assert recorded_scenario(ScenarioConfig().model_dump(mode="json")).probe.pickup_clearance == 0.002
    assert "pickup_clearance" not in old["probe"]  # the record itself is left as it was


def test_a_scenario_recorded_before_the_near_rigid_threshold_existed_keeps_drakes_default():
    old = ScenarioConfig().model_dump(mode="json")
    del old["simulation"]["sap_near_rigid_threshold"]
    assert recorded_scenario(old).simulation.sap_near_rigid_threshold == 1.0
    assert ScenarioConfig().simulation.sap_near_rigid_threshold == 0.0


def test_a_fastening_config_from_before_named_strategies_reads_as_one():
    today = FasteningConfig(strategy=ScanTurnConfig(turn=False)).model_dump(mode="json")
    old_scan = {key: value for key, value in today.items() if key != "strategy"}
    old_scan["scan_turn"] = {key: value for key, value in today["strategy"].items() if key != "name"}
    assert FasteningConfig.model_validate(recorded_fastening(old_scan)) == FasteningConfig(strategy=ScanTurnConfig(turn=False))
    old_paper = {**old_scan, "scan_turn": None}
    assert FasteningConfig.model_validate(recorded_fastening(old_paper)).strategy == PaperConfig()
    assert recorded_fastening(today) == today


def test_an_evaluation_recorded_before_named_strategies_resumes(tmp_path):
    folder = tmp_path / "eval"
    evaluate(ZeroFactory(), "fixed", folder, trials=1, workers=1, scenario=CHEAP, fastening=SHORT, progress=False)
    manifest = json.loads((folder / "evaluation.json").read_text())
    fastening = {key: value for key, value in manifest["fastening"].items() if key != "strategy"}
    manifest["fastening"] = {**fastening, "scan_turn": None}  # as the manifest of an older version reads
    (folder / "evaluation.json").write_text(json.dumps(manifest))
    summary = evaluate(ZeroFactory(), "fixed", folder, trials=2, workers=1, scenario=CHEAP, fastening=SHORT, progress=False)
    assert summary.trials == 2 and set(read_results(folder)) == {0, 1}


def test_formats_and_fingerprints_are_stable_names():
    assert FORMATS["dataset"].name == "forcealign-dataset" and FORMATS["dataset"].version == 2
    assert len(simulation_code_hash()) == 64 and simulation_code_hash() == simulation_code_hash()
    assert trial_code_hash() != simulation_code_hash()
