"""Opening a dataset folder for collection: create it or resume it, then add rows."""

from __future__ import annotations

import time
from pathlib import Path
from typing import IO

import numpy as np
import pyarrow as pa
from pydantic import ValidationError

from forcealign.data.errors import DatasetFormatError, DatasetWriteError, ResumeMismatchError
from forcealign.data.info import INFO_FILE, DatasetInfo, info_json, new_info, read_info
from forcealign.data.plan import SamplePlan
from forcealign.data.schema import rows_to_table
from forcealign.data.spec import DatasetSpec
from forcealign.data.storage import (
    JOURNAL_FILE,
    LOCK_FILE,
    SHARD_DIR,
    Journal,
    lock_folder,
    read_journal,
    read_shards,
    remove_temp_files,
    shard_path,
    shard_paths,
    write_shard,
    write_text_atomic,
)
from forcealign.provenance import recorded_code, recorded_scenario
from forcealign.scenario import ScenarioConfig


def _differences(old: object, new: object, prefix: str = "") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        found = []
        for key in sorted(set(old) | set(new), key=str):
            found += _differences(old.get(key), new.get(key), f"{prefix}.{key}" if prefix else str(key))
        return found
    return [] if old == new else [f"{prefix}: {old!r} in the folder, {new!r} now"]


def _as_recorded(scenario: dict) -> dict:
    """A stored scenario as its version meant it (fields added since take their old
    values), to compare with today's; one this version cannot read (a field from a later
    one) is compared as stored, so the difference names that field."""
    try:
        return recorded_scenario(scenario).model_dump(mode="json")
    except ValidationError:
        return scenario


class DatasetWriter:
    """Owns a dataset folder during a collection run (an exclusive lock keeps out a second run)."""

    def __init__(
        self, folder: Path, lock: IO, info: DatasetInfo, existing: pa.Table, shard_size: int, flush_interval_s: float
    ):
        self.folder = folder
        self._lock = lock
        self.info = info
        self.done_ids: set[int] = set(existing.column("sample_id").to_pylist())
        statuses = existing.column("status").to_pylist()
        # ok and failed count every finished row; info.json's counts only those in shards.
        self.ok = statuses.count("ok")
        self.failed = len(statuses) - self.ok
        self._shard_counts = info.counts.model_copy(
            update={"written": len(statuses), "ok": self.ok, "failed": self.failed}
        )
        self._shard_size = shard_size
        self._flush_interval_s = flush_interval_s
        self._buffer: list[dict] = []
        self._last_flush = time.monotonic()
        indices = [int(p.stem.split("-")[1]) for p in shard_paths(folder)]
        self._next_shard = max(indices, default=-1) + 1
        self._journal = Journal(folder / JOURNAL_FILE)

    @classmethod
    def open(
        cls,
        folder: Path,
        spec: DatasetSpec,
        scenario: ScenarioConfig,
        plan: SamplePlan,
        shard_size: int = 256,
        flush_interval_s: float = 60.0,
    ) -> DatasetWriter:
        lock = lock_folder(
            folder, DatasetWriteError, "dataset", "another collect run is writing to this folder", (SHARD_DIR,)
        )
        try:
            info = cls._open_info(folder, spec, scenario)
            remove_temp_files(folder)
            existing = read_shards(folder, len(plan))
            _check_against_plan(folder, existing, plan)
            writer = cls(folder, lock, info, existing, shard_size, flush_interval_s)
            writer._recover_journal(len(plan))
        except BaseException:
            lock.close()
            raise
        return writer

    @staticmethod
    def _open_info(folder: Path, spec: DatasetSpec, scenario: ScenarioConfig) -> DatasetInfo:
        fresh = new_info(spec, scenario)
        if not (folder / INFO_FILE).exists():
            if shard_paths(folder) or any(p.name not in (SHARD_DIR, LOCK_FILE) for p in folder.iterdir()):
                raise DatasetFormatError(f"{folder}: not empty and has no {INFO_FILE}; refusing to collect into it")
            write_text_atomic(folder / INFO_FILE, info_json(fresh))
            return fresh
        stored = read_info(folder)
        # A fingerprint over every engine's modules that still matches today's reads as this
        # engine's (recorded_code); a resume stamps the info so at once.
        stamped = False
        if stored.versions.simulation_code != fresh.versions.simulation_code:
            fingerprint = recorded_code(stored.versions.simulation_code, "probe", scenario.simulation.engine)
            stamped = fingerprint != stored.versions.simulation_code
            stored = stored.model_copy(update={"versions": stored.versions.model_copy(update={"simulation_code": fingerprint})})
        diffs = _differences(stored.spec.model_dump(mode="json"), spec.model_dump(mode="json"))
        diffs = [f"spec.{d}" for d in diffs if not d.startswith("description")]
        recorded = _as_recorded(stored.scenario)
        diffs += [f"scenario.{d}" for d in _differences(recorded, fresh.scenario)]
        versions = [
            f"versions.{key}: {getattr(stored.versions, key)} in the folder, {getattr(fresh.versions, key)} now"
            for key in ("drake", "mujoco", "simulation_code")
            if getattr(stored.versions, key) != getattr(fresh.versions, key)
            # A Drake dataset does not depend on MuJoCo (and one made before it recorded none).
            and not (key == "mujoco" and recorded.get("simulation", {}).get("engine") == "drake")
        ]
        # A complete dataset of the same spec and scenario has nothing left to simulate, so
        # no rows from two simulators can mix: it is kept as it was made (its info.json
        # still names the code that made it, unless recorded_code restated that above).
        complete = stored.counts.planned > 0 and stored.counts.written >= stored.counts.planned
        if not (complete and not diffs):
            diffs += versions
        if diffs:
            code = ""
            if any(d.startswith("versions.simulation_code") for d in diffs):
                code = (
                    "\nversions.simulation_code fingerprints the code a row depends on (the probe's physics and control: "
                    f"forcealign.provenance.role_files('probe', {scenario.simulation.engine!r})); it changed since git commit "
                    f"{stored.git_commit} began "
                    "this dataset: resume it with that code"
                )
            raise ResumeMismatchError(
                f"{folder / INFO_FILE}: this folder holds a different dataset, so it cannot be resumed:\n  "
                + "\n  ".join(diffs[:10])
                + code
                + "\nuse another --out folder, or the spec that made this one"
            )
        if stamped:
            write_text_atomic(folder / INFO_FILE, info_json(stored))
        return stored

    def _recover_journal(self, planned: int) -> None:
        rows = [r for r in read_journal(self._journal.path) if r["sample_id"] not in self.done_ids]
        if any(not 0 <= r["sample_id"] < planned for r in rows):
            raise DatasetFormatError(f"{self._journal.path}: sample ids outside the plan's [0, {planned})")
        unique = {r["sample_id"]: r for r in rows}  # a row journalled twice is the same sample
        for row in unique.values():
            self._count(row)
        self._buffer = list(unique.values())
        self.done_ids |= set(unique)
        self.flush()

    def add(self, row: dict) -> None:
        """Journal a finished row; write a shard when the buffer is full or old enough."""
        self._journal.append(row)
        self._count(row)
        self._buffer.append(row)
        self.done_ids.add(row["sample_id"])
        if len(self._buffer) >= self._shard_size or time.monotonic() - self._last_flush >= self._flush_interval_s:
            self.flush()

    def flush(self) -> None:
        self._last_flush = time.monotonic()
        if not self._buffer:
            return
        path = shard_path(self.folder, self._next_shard)
        try:
            write_shard(path, rows_to_table(self._buffer))
        except DatasetWriteError as exc:
            raise DatasetWriteError(
                f"{exc}; the {self._next_shard} shards before it in {self.folder / SHARD_DIR} are intact and "
                f"readable, and its rows are kept in {JOURNAL_FILE}: free space or fix permissions, then rerun "
                f"the same command to resume"
            ) from exc
        self._next_shard += 1
        ok = sum(row["status"] == "ok" for row in self._buffer)
        counts = self._shard_counts
        self._shard_counts = counts.model_copy(update={
            "written": counts.written + len(self._buffer),
            "ok": counts.ok + ok,
            "failed": counts.failed + len(self._buffer) - ok,
        })
        self._buffer = []
        self._journal.clear()
        self.info = self.info.model_copy(update={"counts": self._shard_counts})
        write_text_atomic(self.folder / INFO_FILE, info_json(self.info))

    def _count(self, row: dict) -> None:
        if row["status"] == "ok":
            self.ok += 1
        else:
            self.failed += 1

    def close(self) -> None:
        try:
            self.flush()
        finally:
            self._release()

    def abort(self) -> None:
        """Close after an error: try to write a last shard, but let the first error be the one seen;
        rows that do not make it into a shard stay in the journal for the next run."""
        try:
            self.flush()
        except DatasetWriteError:
            pass
        finally:
            self._release()

    def _release(self) -> None:
        self._journal.close()
        self._lock.close()


def _check_against_plan(folder: Path, existing: pa.Table, plan: SamplePlan) -> None:
    """Stored rows must be the plan's requests: catches a plan that changed under the same spec
    (e.g. a numpy whose random stream differs)."""
    if not len(existing):
        return
    ids = existing.column("sample_id").to_numpy()
    misalignment = np.array(existing.column("misalignment").to_pylist())
    screw = np.array(existing.column("screw_pose").to_pylist())
    if not (np.array_equal(misalignment, plan.misalignments[ids]) and np.array_equal(screw, plan.screw_poses[ids])):
        raise ResumeMismatchError(
            f"{folder}: stored samples do not match this spec's sample plan (same spec, different plan: "
            f"was it made by another numpy version?); collect into a new folder"
        )
