"""Every backward-compatibility rule of forcealign.provenance, with the old record it reads."""

from __future__ import annotations

import hashlib
import json

import pytest

from forcealign.data import DatasetSpec, MisalignmentSetSpec, ResumeMismatchError, load_dataset
from forcealign.evaluate import evaluate, read_results, read_summary
from forcealign.fasten.config import FasteningConfig, PaperConfig, ScanTurnConfig
from forcealign.provenance import (
    FORMATS,
    every_engine_code_hash,
    package_root,
    recorded_code,
    recorded_fastening,
    recorded_scenario,
    recorded_summary,
    simulation_code_hash,
    trial_code_hash,
)
from forcealign.scenario import ScenarioConfig
from test_data_helpers import write_fake_dataset
from test_evaluate_helpers import CHEAP, SHORT, ZeroFactory


def test_a_scenario_recorded_before_the_pickup_existed_keeps_the_whole_descent():
    """Models trained on data from before probe.pickup_clearance existed are evaluated
    in the protocol they learned, not today's default."""
    old = ScenarioConfig().model_dump(mode="json")
    del old["probe"]["pickup_clearance"]
    assert recorded_scenario(old).probe.pickup_clearance is None
    assert recorded_scenario(ScenarioConfig().model_dump(mode="json")).probe.pickup_clearance == 0.002
    assert "pickup_clearance" not in old["probe"]  # the record itself is left as it was


def test_a_scenario_recorded_before_the_mujoco_engine_existed_was_simulated_in_drake(tmp_path):
    old = ScenarioConfig().model_dump(mode="json")
    del old["simulation"]["engine"], old["mujoco"]
    mujoco = ScenarioConfig.model_validate({**ScenarioConfig().model_dump(mode="json"), "simulation": {"engine": "mujoco"}})
    assert recorded_scenario(old).simulation.engine == "drake"
    assert recorded_scenario(mujoco.model_dump(mode="json")).simulation.engine == "mujoco"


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


def test_a_summary_recorded_before_a_failure_cause_existed_counts_it_as_none(tmp_path):
    folder = tmp_path / "eval"
    evaluate(ZeroFactory(), "fixed", folder, trials=1, workers=1, scenario=CHEAP, fastening=SHORT, progress=False)
    today = json.loads((folder / "summary.json").read_text())
    old = {**today, "failure_causes": {c: n for c, n in today["failure_causes"].items() if c != "surface_not_found"}}
    (folder / "summary.json").write_text(json.dumps(old))  # as a summary from before the touch-off could refuse reads
    assert read_summary(folder).failure_causes == today["failure_causes"]
    assert list(read_summary(folder).failure_causes)[-1] == "surface_not_found"
    assert recorded_summary(today, tuple(today["failure_causes"])) == today


def test_formats_and_fingerprints_are_stable_names():
    assert FORMATS["dataset"].name == "forcealign-dataset" and FORMATS["dataset"].version == 2
    for engine in ("drake", "mujoco"):
        assert len(simulation_code_hash(engine)) == 64 and simulation_code_hash(engine) == simulation_code_hash(engine, package_root())
        assert trial_code_hash(engine) != simulation_code_hash(engine)
    assert simulation_code_hash("drake") != simulation_code_hash("mujoco")


def _as_fingerprinted_over_every_engine(info_path):
    info = json.loads(info_path.read_text())
    info["versions"]["simulation_code"] = every_engine_code_hash("probe")
    info_path.write_text(json.dumps(info))


def test_an_incomplete_dataset_fingerprinted_over_every_engine_resumes_and_is_stamped_with_its_engines(tmp_path):
    """Before fingerprints were per engine, a Drake dataset's named MuJoCo's modules too;
    where that still matches today's code, so does the code its rows depend on."""
    write_fake_dataset(tmp_path / "ds", FAKE, ids=range(2))
    _as_fingerprinted_over_every_engine(tmp_path / "ds" / "info.json")
    write_fake_dataset(tmp_path / "ds", FAKE, ids=[])  # opened, nothing added: stamped at once
    assert json.loads((tmp_path / "ds" / "info.json").read_text())["versions"]["simulation_code"] == simulation_code_hash("drake")
    write_fake_dataset(tmp_path / "ds", FAKE, ids=range(2, FAKE.sample_count))
    assert len(load_dataset(tmp_path / "ds")) == FAKE.sample_count
    assert json.loads((tmp_path / "ds" / "info.json").read_text())["versions"]["simulation_code"] == simulation_code_hash("drake")
    # One that no longer matches (the code changed since) is refused, as any other.
    write_fake_dataset(tmp_path / "other", FAKE, ids=range(2))
    info = json.loads((tmp_path / "other" / "info.json").read_text())
    info["versions"]["simulation_code"] = "0" * 64
    (tmp_path / "other" / "info.json").write_text(json.dumps(info))
    with pytest.raises(ResumeMismatchError, match=r"role_files\('probe', 'drake'\)"):
        write_fake_dataset(tmp_path / "other", FAKE)
    # A MuJoCo result's fingerprint is the one over every engine: it reads as it is.
    assert recorded_code(every_engine_code_hash("trial"), "trial", "mujoco") == trial_code_hash("mujoco")
    assert recorded_code(every_engine_code_hash("trial"), "trial", "drake") == trial_code_hash("drake")


def _folder_hash() -> str:
    """versions.simulation_code as forcealign computed it before fingerprints by role:
    whole folders, byte for byte."""
    root, digest = package_root(), hashlib.sha256()
    for name in ("sim", "control", "geometry", "models", "scenario.py", "data/runner.py", "data/plan.py"):
        target = root / name
        for path in sorted(target.rglob("*")) if target.is_dir() else [target]:
            if path.is_file() and "__pycache__" not in path.parts:
                digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


FAKE = DatasetSpec(name="fake", misalignments=MisalignmentSetSpec(counts=(2, 2, 1)))


def _as_made_by_folder_hashes(folder):
    info = json.loads((folder / "info.json").read_text())
    info["versions"]["simulation_code"] = _folder_hash()
    (folder / "info.json").write_text(json.dumps(info))


def test_an_incomplete_dataset_fingerprinted_by_folders_is_refused_on_resume(tmp_path):
    """No rule reads an old fingerprint as a new one: the rows made so far were made by
    code the new fingerprint cannot vouch for."""
    write_fake_dataset(tmp_path / "ds", FAKE, ids=range(2))
    _as_made_by_folder_hashes(tmp_path / "ds")
    with pytest.raises(ResumeMismatchError, match=r"versions\.simulation_code: [0-9a-f]{64} in the folder.*\n.*role_files\('probe', 'drake'\)"):
        write_fake_dataset(tmp_path / "ds", FAKE)


def test_a_complete_dataset_fingerprinted_by_folders_still_opens(tmp_path):
    write_fake_dataset(tmp_path / "ds", FAKE)
    _as_made_by_folder_hashes(tmp_path / "ds")
    write_fake_dataset(tmp_path / "ds", FAKE, ids=[])  # what collect does with a complete folder
    assert len(load_dataset(tmp_path / "ds")) == FAKE.sample_count
