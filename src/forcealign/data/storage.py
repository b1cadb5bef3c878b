"""Files of a dataset folder and how each is written so that a crash cannot corrupt it.

    <folder>/info.json              typed metadata (see info.py)
    <folder>/shards/shard-NNNNNN.parquet
    <folder>/journal.jsonl          rows finished since the last shard, one JSON line each
    <folder>/.lock                  flock held by the one collect run writing the folder

Shards are written to a temporary file, fsynced and renamed into place (os.replace is
atomic on POSIX), so a shard is either whole or absent. The journal is appended and
fsynced per row, so a SIGKILL loses only the samples of batches still being simulated
(a worker's rows arrive when its batch finishes); a torn last
line (killed mid-write) is ignored. Rows are moved from the journal into a shard
before it is cleared, and a row found in both is taken from the shard.
"""

from __future__ import annotations

import fcntl
import json
import os
from pathlib import Path
from typing import IO

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from forcealign.data.errors import DatasetFormatError, DatasetWriteError
from forcealign.data.schema import SCHEMA

SHARD_DIR = "shards"
JOURNAL_FILE = "journal.jsonl"
TMP_PREFIX = ".tmp-"


def shard_paths(folder: Path) -> list[Path]:
    return sorted((folder / SHARD_DIR).glob("shard-*.parquet"))


def shard_path(folder: Path, index: int) -> Path:
    return folder / SHARD_DIR / f"shard-{index:06d}.parquet"


def remove_temp_files(folder: Path) -> None:
    """Half-written temporaries of a killed run; never part of the dataset."""
    for directory in (folder, folder / SHARD_DIR):
        for path in directory.glob(f"{TMP_PREFIX}*"):
            path.unlink(missing_ok=True)


def _fsync_dir(directory: Path) -> None:
    # The rename itself must reach the disk, or a power cut can undo it.
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _atomic_replace(path: Path, write) -> None:
    tmp = path.with_name(f"{TMP_PREFIX}{path.name}")
    try:
        with open(tmp, "wb") as file:
            write(file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise DatasetWriteError(f"{path}: cannot write ({exc.strerror or exc})") from exc


def write_text_atomic(path: Path, text: str) -> None:
    _atomic_replace(path, lambda file: file.write(text.encode()))


def write_shard(path: Path, table: pa.Table) -> None:
    _atomic_replace(path, lambda file: pq.write_table(table, file))


def read_shard(path: Path) -> pa.Table:
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise DatasetFormatError(
            f"{path}: unreadable shard, truncated or corrupted ({exc}); delete it and rerun the same "
            f"collect command to simulate its samples again"
        ) from exc
    if not table.schema.equals(SCHEMA):
        raise DatasetFormatError(f"{path}: its columns differ from this format's:\n{table.schema}")
    return table


def read_shards(folder: Path, planned: int) -> pa.Table:
    """Every shard's rows, sorted by sample id, checked for duplicates and foreign ids."""
    paths = shard_paths(folder)
    tables = [read_shard(path) for path in paths]
    table = pa.concat_tables(tables) if tables else SCHEMA.empty_table()
    ids = table.column("sample_id").to_numpy()
    if len(ids) and (ids.min() < 0 or ids.max() >= planned):
        raise DatasetFormatError(f"{folder}: sample ids outside the plan's [0, {planned}) in {SHARD_DIR}/")
    unique, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        duplicate = int(unique[counts > 1][0])
        holders = [p.name for p, t in zip(paths, tables) if duplicate in set(t.column("sample_id").to_pylist())]
        raise DatasetFormatError(f"{folder}: sample {duplicate} appears more than once, in {', '.join(holders)}")
    return table.take(np.argsort(ids, kind="stable"))


class Journal:
    """Append-only log of finished rows, fsynced per row."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self._file = open(path, "a", encoding="utf-8")
        except OSError as exc:
            raise DatasetWriteError(f"{path}: cannot open ({exc.strerror or exc})") from exc

    def append(self, row: dict) -> None:
        try:
            self._file.write(json.dumps(row) + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise DatasetWriteError(f"{self.path}: cannot write ({exc.strerror or exc})") from exc

    def clear(self) -> None:
        try:
            self._file.truncate(0)
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise DatasetWriteError(f"{self.path}: cannot truncate ({exc.strerror or exc})") from exc

    def close(self) -> None:
        self._file.close()


def read_journal(path: Path) -> list[dict]:
    if not path.exists():
        return []
    lines = path.read_text(encoding="utf-8").split("\n")
    rows = []
    for number, line in enumerate(lines, start=1):
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError as exc:
            if number == len(lines):  # the torn tail of a killed write: its sample was in flight
                break
            raise DatasetFormatError(f"{path}:{number}: corrupted journal line ({exc})") from exc
    return rows


LOCK_FILE = ".lock"


def lock_folder(folder: Path, error: type[Exception], what: str, busy: str, subfolders: tuple[str, ...] = ()) -> IO:
    """Create ``folder`` (and ``subfolders`` in it) and hold its exclusive lock for this
    run, so two runs never write one folder; the lock goes with the returned file.
    Failures raise ``error``: '<folder>: cannot create the <what> folder', or '<folder>: <busy>'."""
    try:
        for sub in subfolders or ("",):
            (folder / sub).mkdir(parents=True, exist_ok=True)
        lock = open(folder / LOCK_FILE, "a")
    except OSError as exc:
        raise error(f"{folder}: cannot create the {what} folder ({exc.strerror or exc})") from exc
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise error(f"{folder}: {busy}") from None
    return lock
