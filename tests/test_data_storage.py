"""Dataset folders: round trip, clear errors on damaged or foreign files, resume checks,
write failures. Rows come from a fake runner; no simulation, no worker processes."""

from __future__ import annotations

import errno
import json
import shutil

import numpy as np
import pyarrow.parquet as pq
import pytest

from forcealign.data import (
    DatasetFormatError,
    DatasetSpec,
    DatasetWriteError,
    MisalignmentSetSpec,
    ResumeMismatchError,
    collect,
    load_dataset,
    plan_samples,
)
from forcealign.data.info import FORMAT_VERSION
from forcealign.data.runner import run_samples
from forcealign.data.storage import JOURNAL_FILE, shard_paths
from forcealign.data.writer import DatasetWriter
from test_data_helpers import CHEAP, fake_runner, write_fake_dataset

SPEC = DatasetSpec(name="fake", misalignments=MisalignmentSetSpec(counts=(3, 2, 2)), overrides=CHEAP)  # 12 samples


@pytest.fixture()
def folder(tmp_path):
    path = tmp_path / "ds"
    write_fake_dataset(path, SPEC, shard_size=5)
    return path


def test_round_trip_arrays_ordered_by_sample_id(folder):
    assert len(shard_paths(folder)) == 3  # 5 + 5 + 2 rows
    dataset = load_dataset(folder)
    assert len(dataset) == 12 and dataset.is_complete and dataset.missing_ids().size == 0
    np.testing.assert_array_equal(dataset.sample_ids, np.arange(12))
    assert dataset.info.spec == SPEC and dataset.info.seed == SPEC.seed
    assert dataset.info.counts.planned == 12 and dataset.info.counts.written == 12
    assert dataset.info.counts.failed == 2  # the fake runner fails ids 3 and 8
    assert dataset.info.features["wrench"].unit.startswith("N")
    assert dataset.info.versions.drake and dataset.info.format_version == FORMAT_VERSION

    arrays = dataset.arrays(["wrench", "q", "tip_position", "tip_quaternion", "misalignment", "screw_pose",
                             "estimated_pose", "engaged", "sample_id"])
    shapes = {name: value.shape for name, value in arrays.items()}
    assert shapes == {"wrench": (10, 6), "q": (10, 7), "tip_position": (10, 3), "tip_quaternion": (10, 4),
                      "misalignment": (10, 3), "screw_pose": (10, 3), "estimated_pose": (10, 3),
                      "engaged": (10,), "sample_id": (10,)}
    ok_ids = [i for i in range(12) if i % 5 != 3]
    np.testing.assert_array_equal(arrays["sample_id"], ok_ids)
    np.testing.assert_array_equal(arrays["wrench"][:, 5], ok_ids)  # the fake puts the id there
    assert dataset.arrays(["q"], only_ok=False)["q"].shape == (12, 7)


def test_rows_include_failed_samples_with_their_reason(folder):
    rows = list(load_dataset(folder))
    assert [row["sample_id"] for row in rows] == list(range(12))
    failed = [row for row in rows if row["status"] == "failed"]
    assert [row["sample_id"] for row in failed] == [3, 8]
    assert failed[0]["error"] == "RuntimeError: fake solver failure"
    assert len(list(load_dataset(folder).rows(only_ok=True))) == 10
    assert rows[0]["series_wrench"][1][2] == 10.0


def test_arrays_refuse_unknown_and_ragged_features(folder):
    dataset = load_dataset(folder)
    with pytest.raises(Exception, match="no feature 'force'.*wrench"):
        dataset.arrays(["force"])
    with pytest.raises(Exception, match="series_wrench' varies in length"):
        dataset.arrays(["series_wrench"])


def test_missing_info_json(tmp_path):
    with pytest.raises(DatasetFormatError, match=r"info.json: missing; .* is not a forcealign dataset"):
        load_dataset(tmp_path)


def test_corrupted_info_json(folder):
    (folder / "info.json").write_bytes(b'{"format": "forcealign-dataset", "format_ver\x00')
    with pytest.raises(DatasetFormatError, match=r"ds/info.json: corrupted, not valid JSON"):
        load_dataset(folder)


def test_foreign_info_json(folder):
    (folder / "info.json").write_text(json.dumps({"codebase_version": "v2.0", "robot_type": "so100"}))
    with pytest.raises(DatasetFormatError, match=r"info.json: not a forcealign dataset .*found None"):
        load_dataset(folder)


def test_incompatible_format_version(folder):
    info = json.loads((folder / "info.json").read_text())
    info["format_version"] = FORMAT_VERSION + 1
    (folder / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetFormatError, match=rf"format version {FORMAT_VERSION + 1}, but forcealign .* reads"):
        load_dataset(folder)


def test_edited_info_json(folder):
    info = json.loads((folder / "info.json").read_text())
    info["spec"]["misalignments"]["counts"] = [3, 2]
    (folder / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetFormatError, match=r"info.json: corrupted, edited, or written by an incompatible forcealign .*: spec.misalignments.counts"):
        load_dataset(folder)


def test_truncated_shard_names_the_file(folder):
    shard = shard_paths(folder)[1]
    data = shard.read_bytes()
    shard.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetFormatError, match=rf"{shard.name}: unreadable shard, truncated or corrupted"):
        load_dataset(folder)
    # Resuming into it stops with the same clear error instead of re-collecting blindly.
    with pytest.raises(DatasetFormatError, match=shard.name):
        write_fake_dataset(folder, SPEC)


def test_duplicate_rows_are_detected(folder):
    first = shard_paths(folder)[0]
    shutil.copy(first, first.with_name("shard-000099.parquet"))
    with pytest.raises(DatasetFormatError, match=r"sample 0 appears more than once, in shard-000000.parquet, shard-000099"):
        load_dataset(folder)


def test_journal_rows_survive_and_a_torn_last_line_is_ignored(tmp_path):
    folder = tmp_path / "ds"
    write_fake_dataset(folder, SPEC, shard_size=100, ids=[0, 1])  # closed: 1 shard
    # Simulate a SIGKILL: rows journalled but never sharded, the last one torn mid-write.
    runner = fake_runner(SPEC.scenario_config())
    plan = plan_samples(SPEC, SPEC.scenario_config())
    lines = [json.dumps(run_samples(runner, [plan.request(i)])[0]) for i in (1, 2, 3, 4)]  # 1 is already in a shard
    (folder / JOURNAL_FILE).write_text("\n".join(lines) + "\n" + lines[0][: len(lines[0]) // 2])
    assert len(load_dataset(folder)) == 2  # the loader reads shards only
    write_fake_dataset(folder, SPEC, ids=[])  # reopening moves the journal into a shard
    dataset = load_dataset(folder)
    np.testing.assert_array_equal(dataset.sample_ids, [0, 1, 2, 3, 4])
    np.testing.assert_array_equal(dataset.missing_ids(), np.arange(5, 12))
    assert not dataset.is_complete and (folder / JOURNAL_FILE).read_text() == ""


def test_resume_refuses_a_different_spec(folder):
    other = SPEC.model_copy(update={"misalignments": MisalignmentSetSpec(counts=(3, 2, 3))})
    with pytest.raises(ResumeMismatchError, match=r"cannot be resumed:\n  spec.misalignments.counts: \[3, 2, 2\]"):
        write_fake_dataset(folder, other)
    finer = SPEC.model_copy(update={"overrides": (*CHEAP, "simulation.time_step=0.002")})
    with pytest.raises(ResumeMismatchError, match=r"scenario.simulation.time_step: 0.02 in the folder, 0.002 now"):
        write_fake_dataset(folder, finer)
    # Only the description may change.
    write_fake_dataset(folder, SPEC.model_copy(update={"description": "renamed"}), ids=[])


def test_refuses_a_non_dataset_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(DatasetFormatError, match="not empty and has no info.json"):
        write_fake_dataset(tmp_path, SPEC)


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(DatasetWriteError, match=r"file/ds: cannot create the dataset folder"):
        collect(SPEC, blocker / "ds", workers=1, progress=False, runner_factory=fake_runner)


def test_disk_full_stops_cleanly_and_keeps_finished_shards(tmp_path, monkeypatch):
    import forcealign.data.storage as storage

    real_write = storage.pq.write_table
    calls = []

    def write_until_full(table, where, **kwargs):
        calls.append(1)
        if len(calls) > 1:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(table, where, **kwargs)

    monkeypatch.setattr(storage.pq, "write_table", write_until_full)
    folder = tmp_path / "ds"
    with pytest.raises(DatasetWriteError, match=r"shard-000001.parquet: cannot write \(No space left on device\); "
                                                r"the 1 shards before it .* are intact"):
        collect(SPEC, folder, workers=2, progress=False, shard_size=4, runner_factory=fake_runner)
    assert not list(folder.rglob(".tmp-*"))
    kept = load_dataset(folder).sample_ids  # the first 4 to finish, in whatever order the workers did them
    assert len(kept) == 4 and set(kept) <= set(range(12))
    assert pq.read_table(shard_paths(folder)[0]).num_rows == 4
    # With space again, the same call resumes and completes.
    monkeypatch.setattr(storage.pq, "write_table", real_write)
    report = collect(SPEC, folder, workers=2, progress=False, shard_size=4, runner_factory=fake_runner)
    assert report.skipped >= 4 and report.complete
    np.testing.assert_array_equal(load_dataset(folder).sample_ids, np.arange(12))


def test_a_second_writer_is_locked_out(folder):
    scenario = SPEC.scenario_config()
    writer = DatasetWriter.open(folder, SPEC, scenario, plan_samples(SPEC, scenario))
    try:
        with pytest.raises(DatasetWriteError, match="another collect run is writing"):
            DatasetWriter.open(folder, SPEC, scenario, plan_samples(SPEC, scenario))
    finally:
        writer.close()


def test_a_dataset_stays_readable_when_the_scenario_model_changes(folder):
    # The scenario is stored as a plain mapping: a later forcealign that adds a field can still load it.
    info = json.loads((folder / "info.json").read_text())
    info["scenario"]["probe"]["a_field_from_another_version"] = 1.0
    (folder / "info.json").write_text(json.dumps(info))
    assert len(load_dataset(folder)) == 12
    with pytest.raises(ResumeMismatchError, match=r"scenario.probe.a_field_from_another_version: 1.0 in the folder"):
        write_fake_dataset(folder, SPEC)


def _made_by_other_code(folder):
    info = json.loads((folder / "info.json").read_text())
    info["versions"]["simulation_code"] = "0" * 64
    (folder / "info.json").write_text(json.dumps(info))


def test_resume_refuses_a_changed_simulator(tmp_path):
    folder = tmp_path / "partial"
    write_fake_dataset(folder, SPEC, ids=range(6))
    _made_by_other_code(folder)
    with pytest.raises(ResumeMismatchError, match=r"versions.simulation_code: 0{64} in the folder, [0-9a-f]{64} now"):
        write_fake_dataset(folder, SPEC)


def test_a_complete_dataset_opens_under_changed_code_and_stays_as_made(folder):
    _made_by_other_code(folder)
    before = load_dataset(folder)
    write_fake_dataset(folder, SPEC, ids=[])  # what collect does with a complete folder: nothing to simulate
    assert json.loads((folder / "info.json").read_text())["versions"]["simulation_code"] == "0" * 64
    after = load_dataset(folder)
    assert len(after) == len(before) == 12
