"""Collection with the real simulator (cheap episodes): worker-count independence,
SIGKILL and resume, injected failures, and the Ray backend."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from forcealign.data import CollectionError, collect, load_dataset, measure_sample_cost, preset
from forcealign.data.errors import SpecError
from forcealign.data.plan import random_order
from forcealign.data.storage import JOURNAL_FILE, shard_paths
from test_data_helpers import CRASHING_ID, FAILING_IDS, SMALL_SPEC, crashing_runner, deterministic, failing_runner, run_without_network


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """SMALL_SPEC collected by one worker: what every other run must reproduce."""
    folder = tmp_path_factory.mktemp("reference") / "ds"
    report = collect(SMALL_SPEC, folder, workers=1, progress=False)
    assert report.complete and report.simulated == 27
    return load_dataset(folder)


def test_reference_rows_are_real_probes(reference):
    assert len(reference) == 27 and reference.info.counts.failed == 0
    arrays = reference.arrays(["wrench", "misalignment", "screw_pose", "estimated_pose"])
    np.testing.assert_allclose(arrays["estimated_pose"], arrays["screw_pose"] + arrays["misalignment"])
    assert np.all(np.isfinite(arrays["wrench"]))
    assert np.median(arrays["wrench"][:, 2]) > 1.0  # the bit pushes down on the head: +z force on the bit
    assert len(np.unique(arrays["screw_pose"], axis=0)) == 3


def test_two_workers_give_identical_rows(reference, tmp_path):
    report = collect(SMALL_SPEC, tmp_path / "ds", workers=2, progress=False, shard_size=5)
    assert report.complete and report.simulated == 27
    two = load_dataset(tmp_path / "ds")
    assert len(shard_paths(tmp_path / "ds")) == 6
    assert deterministic(two.table).equals(deterministic(reference.table))
    again = collect(SMALL_SPEC, tmp_path / "ds", workers=2, progress=False)  # finished: nothing to do
    assert again.skipped == 27 and again.simulated == 0


def test_mujoco_batches_give_the_rows_of_one_arm_at_a_time(tmp_path):
    """MuJoCo workers step 4 arms together: the rows are those of each probe alone, with
    the realistic cell's draws per sample."""
    spec = SMALL_SPEC.with_overrides(["simulation.engine=mujoco", "perturbation.sensor.force_noise=0.1",
                                      "perturbation.world.friction=[0.45, 0.8]", "perturbation.world.link_mass_error=0.1"])
    four = collect(spec, tmp_path / "four", workers=2, progress=False, batch_size=4)
    one = collect(spec, tmp_path / "one", workers=1, progress=False, batch_size=1)
    assert four.complete and one.complete and four.failed == 0
    assert deterministic(load_dataset(tmp_path / "four").table).equals(deterministic(load_dataset(tmp_path / "one").table))
    with pytest.raises(SpecError, match="batch_size = 0"):
        collect(spec, tmp_path / "none", progress=False, batch_size=0)


def _rows_on_disk(folder: Path) -> int:
    """Distinct samples in the shards and the journal's complete lines (a row can be in both
    for a moment, between a shard's write and the journal's truncation)."""
    ids = set()
    for path in shard_paths(folder):
        try:
            ids |= set(pq.read_table(path, columns=["sample_id"])["sample_id"].to_pylist())
        except OSError:  # a shard being renamed into place
            continue
    journal = folder / JOURNAL_FILE
    for line in journal.read_text().splitlines(keepends=True) if journal.exists() else ():
        if line.endswith("\n"):
            ids.add(json.loads(line)["sample_id"])
    return len(ids)


def test_sigkill_then_resume_has_exactly_the_planned_samples(reference, tmp_path):
    folder = tmp_path / "ds"
    spec_file = tmp_path / "spec.json"
    spec_file.write_text(SMALL_SPEC.model_dump_json())
    script = (
        "from forcealign.data import DatasetSpec, collect\n"
        "if __name__ == '__main__':\n"
        f"    spec = DatasetSpec.model_validate_json(open({str(spec_file)!r}).read())\n"
        f"    collect(spec, {str(folder)!r}, workers=2, progress=False, shard_size=3)\n"
    )
    # A session of its own, so that killing its group takes the spawned workers too.
    run = subprocess.Popen([sys.executable, "-c", script], start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (folder.exists() and shard_paths(folder) and _rows_on_disk(folder) >= 4):
            assert run.poll() is None, "the collection ended before it could be killed"
            assert time.monotonic() < deadline, "no shard appeared in time"
            time.sleep(0.02)
    finally:
        os.killpg(run.pid, signal.SIGKILL)
        run.wait()
    assert run.returncode == -signal.SIGKILL

    before = load_dataset(folder)
    assert 3 <= len(before) < 27 and len(set(before.sample_ids)) == len(before)
    report = collect(SMALL_SPEC, folder, workers=2, progress=False, shard_size=3)
    assert report.skipped >= 4 and report.skipped + report.simulated == 27 and report.complete

    resumed = load_dataset(folder)
    np.testing.assert_array_equal(resumed.sample_ids, np.arange(27))  # no gaps, no duplicates
    assert deterministic(resumed.table).equals(deterministic(reference.table))
    assert resumed.info.counts.written == 27 and not list(folder.rglob(".tmp-*"))


def test_an_injected_simulation_failure_becomes_a_failed_row(reference, tmp_path):
    report = collect(SMALL_SPEC, tmp_path / "ds", workers=2, progress=False, runner_factory=failing_runner)
    assert report.complete and report.failed == len(FAILING_IDS) and report.ok == 27 - len(FAILING_IDS)
    dataset = load_dataset(tmp_path / "ds")
    failed = [row for row in dataset.rows() if row["status"] == "failed"]
    assert {row["sample_id"] for row in failed} == FAILING_IDS
    assert failed[0]["error"] == "RuntimeError: injected solver failure in sample 1"  # first line only
    assert np.isnan(failed[0]["wrench"]).all()
    assert failed[0]["misalignment"] == reference.table.column("misalignment")[1].as_py()
    survivors = np.array([i not in FAILING_IDS for i in range(27)])
    assert deterministic(dataset.table).filter(survivors).equals(deterministic(reference.table).filter(survivors))
    assert dataset.info.counts.failed == len(FAILING_IDS)


def _collect_on_ray(folder: Path, overrides: list[str] | None = None, batch_size: int | None = None) -> None:
    """SMALL_SPEC (with ``overrides``) collected on a local Ray with two workers, in a network namespace."""
    script = (
        "from test_data_helpers import SMALL_SPEC\n"
        "from forcealign.data import collect\n"
        f"spec = SMALL_SPEC.with_overrides({list(overrides or [])!r})\n"
        f"report = collect(spec, {str(folder)!r}, workers=2, backend='ray', progress=False, batch_size={batch_size!r})\n"
        "assert report.complete, report\n"
    )
    done = run_without_network(script)
    assert done.returncode == 0, done.stderr[-2000:]


# Ray starts a local cluster in a network namespace (about 20 s on 2 cores).
def test_ray_backend_gives_the_process_pool_rows(reference, tmp_path):
    pytest.importorskip("ray")
    folder = tmp_path / "ds"
    _collect_on_ray(folder)
    assert deterministic(load_dataset(folder).table).equals(deterministic(reference.table))


@pytest.mark.slow
def test_mujoco_batches_on_ray_give_the_process_pool_rows(tmp_path):
    pytest.importorskip("ray")
    overrides = ["simulation.engine=mujoco"]
    _collect_on_ray(tmp_path / "ray", overrides, batch_size=4)
    collect(SMALL_SPEC.with_overrides(overrides), tmp_path / "pool", workers=1, progress=False, batch_size=1)
    assert deterministic(load_dataset(tmp_path / "ray").table).equals(deterministic(load_dataset(tmp_path / "pool").table))


@pytest.mark.slow
@pytest.mark.parametrize("batch_size, blamed", [(None, "sample 6"), (4, "the batch of 4 samples from sample ")])
def test_a_sample_that_crashes_its_ray_actor_twice_ends_the_run_and_keeps_what_finished(tmp_path, batch_size, blamed):
    """One request at a time (Drake's batch) the crashing sample is blamed; in batches of 4,
    the batch that holds it is retried and then blamed, and every other finished batch kept."""
    pytest.importorskip("ray")
    folder = tmp_path / "ds"
    script = (
        "from test_data_helpers import SMALL_SPEC, crashing_runner\n"
        "from forcealign.data import CollectionError, collect\n"
        "try:\n"
        f"    collect(SMALL_SPEC, {str(folder)!r}, workers=2, backend='ray', progress=False, runner_factory=crashing_runner,"
        f" batch_size={batch_size!r})\n"
        "except CollectionError as exc:\n"
        "    print(f'REFUSED {exc}')\n"
    )
    done = run_without_network(script)
    # A lost node would hand the sample to the actor left; a sample that kills that one too is the simulator's crash.
    assert f"REFUSED {blamed}" in done.stdout, done.stdout + done.stderr[-2000:]
    assert "'s Ray actor died 2 times (a crash inside the simulator;" in done.stdout
    kept = load_dataset(folder)
    assert 0 < len(kept) < 27 and CRASHING_ID not in set(kept.sample_ids)
    if batch_size is not None:
        assert len(kept) % batch_size in (0, 27 % batch_size)  # whole batches (the plan's last is short)


def test_a_ray_address_that_does_not_answer_is_one_line_and_fast(tmp_path):
    pytest.importorskip("ray")
    script = (
        "import time\n"
        "from test_data_helpers import SMALL_SPEC\n"
        "from forcealign.data import CollectionError, collect\n"
        "start = time.monotonic()\n"
        "try:\n"
        f"    collect(SMALL_SPEC, {str(tmp_path / 'ds')!r}, workers=1, backend='ray', address='127.0.0.1:9', progress=False)\n"
        "except CollectionError as exc:\n"
        "    print(f'{time.monotonic() - start:.1f}|{exc}')\n"
    )
    done = run_without_network(script, timeout_s=120)
    seconds, _, message = done.stdout.strip().partition("|")
    assert message.startswith("--address 127.0.0.1:9: no Ray cluster answers there"), done.stdout + done.stderr[-2000:]
    assert "\n" not in message and float(seconds) < 15.0


def test_a_dead_worker_stops_the_run_and_keeps_what_finished(tmp_path):
    folder = tmp_path / "ds"
    with pytest.raises(CollectionError, match="a worker process died .* rerun the same command to resume"):
        collect(SMALL_SPEC, folder, workers=1, progress=False, runner_factory=crashing_runner)
    kept = load_dataset(folder)
    # Collection visits the plan in its random order: what finished came before the crash in it.
    order = list(random_order(27))
    assert len(kept) < 27 and set(kept.sample_ids) <= set(order[: order.index(CRASHING_ID)])


def test_measured_sample_cost_is_a_real_episode_time():
    cost = measure_sample_cost(preset("smoke"), samples=2)
    assert 0.01 < cost.core_seconds < 30.0 and cost.samples == 2 and cost.cores >= 1
    assert cost.core_seconds <= cost.wall_seconds * 1.2  # one process uses at most about one core
    assert ("machine is busy" in cost.describe()) == cost.busy


def test_a_mujoco_collection_records_its_engine_and_its_rows_do_not_depend_on_workers(tmp_path):
    spec = SMALL_SPEC.with_overrides(["simulation.engine=mujoco"])
    one = collect(spec, tmp_path / "one", workers=1, progress=False)
    two = collect(spec, tmp_path / "two", workers=2, progress=False, shard_size=5)
    assert one.complete and two.complete and one.failed == 0
    first, second = load_dataset(tmp_path / "one"), load_dataset(tmp_path / "two")
    assert first.info.scenario["simulation"]["engine"] == "mujoco"
    assert deterministic(first.table).equals(deterministic(second.table))
    wrench = first.arrays(["wrench"])["wrench"]
    assert np.median(wrench[:, 2]) > 1.0  # the head pushes the bit up, as in Drake


@pytest.mark.slow
def test_a_mujoco_collection_on_ray_gives_the_process_pool_rows(tmp_path):
    pytest.importorskip("ray")
    spec = SMALL_SPEC.with_overrides(["simulation.engine=mujoco"])
    collect(spec, tmp_path / "pool", workers=2, progress=False)
    folder = tmp_path / "ray"
    _collect_on_ray(folder, ["simulation.engine=mujoco"])
    assert deterministic(load_dataset(folder).table).equals(deterministic(load_dataset(tmp_path / "pool").table))
