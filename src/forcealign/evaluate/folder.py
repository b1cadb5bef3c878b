"""An evaluation folder and how it survives a crash.

    <folder>/evaluation.json   what the trials depend on (task, seed, predictor, scenario, code)
    <folder>/trials.jsonl      one TrialResult per line, appended and fsynced as each trial ends
    <folder>/summary.json      the Table III row (rewritten atomically after every run)
    <folder>/summary.md
    <folder>/.lock             flock held by the one run writing the folder

A SIGKILL loses only the trials in flight; a torn last journal line (killed
mid-write) is cut off on the next open, and the rerun simulates those trials again.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any

from forcealign.data.errors import DatasetError
from forcealign.data.storage import LOCK_FILE, Journal, lock_folder, read_journal, write_text_atomic
from forcealign.evaluate.codec import trial_from_dict
from forcealign.evaluate.errors import EvaluationError, EvaluationMismatchError
from forcealign.fasten.records import TrialResult
from forcealign.provenance import (
    FORMATS,
    package_version,
    recorded_fastening,
    simulation_code_hash,
    trial_code_hash,
)
from forcealign.scenario import EngineName

FORMAT, FORMAT_VERSION = FORMATS["evaluation"].name, FORMATS["evaluation"].version
MANIFEST_FILE, JOURNAL_FILE = "evaluation.json", "trials.jsonl"


def code_fingerprint(engine: EngineName) -> dict[str, str]:
    """What the trials of an evaluation simulated in ``engine`` depend on."""
    # The trial role's closure holds the probe role's; both stay, as stored manifests name both.
    return {"drake": package_version("drake"), "simulation_code": simulation_code_hash(engine), "trial_code": trial_code_hash(engine)}


def new_manifest(task: dict, seed: int, predictor: dict, scenario: dict, fastening: dict) -> dict[str, Any]:
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "task": task,
        "seed": seed,
        "predictor": predictor,
        "scenario": scenario,
        "fastening": fastening,
        "code": code_fingerprint(scenario["simulation"]["engine"]),  # today's scenario, dumped whole
    }
    return json.loads(json.dumps(manifest))  # tuples as lists, exactly as a stored manifest reads back


def _differences(old: Any, new: Any, prefix: str) -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        return [d for key in sorted(set(old) | set(new)) for d in _differences(old.get(key), new.get(key), f"{prefix}.{key}")]
    return [] if old == new else [f"{prefix}: {old!r} in the folder, {new!r} now"]


class EvaluationFolder:
    """Owns an evaluation folder during a run: the lock, the manifest check and the journal."""

    def __init__(self, folder: Path, lock: IO, done: dict[int, TrialResult]):
        self.folder = folder
        self._lock = lock
        self.done = done
        self._journal = Journal(folder / JOURNAL_FILE)

    @classmethod
    def open(cls, folder: Path, manifest: dict[str, Any], trials: int = 0) -> EvaluationFolder:
        """``trials``: how many the caller needs; an evaluation that already holds them all
        opens even if the code changed since, as nothing would be simulated."""
        lock = lock_folder(folder, EvaluationError, "evaluation", "another evaluation is writing to this folder")
        try:
            _check_manifest(folder, manifest, trials)
            done = _recover(folder / JOURNAL_FILE)
            return cls(folder, lock, done)
        except BaseException:
            lock.close()
            raise

    def add(self, row: dict) -> TrialResult:
        self._journal.append(row)
        result = trial_from_dict(row)
        self.done[result.trial_id] = result
        return result

    def write(self, name: str, text: str) -> Path:
        write_text_atomic(self.folder / name, text)
        return self.folder / name

    def close(self) -> None:
        self._journal.close()
        self._lock.close()


def _check_manifest(folder: Path, manifest: dict[str, Any], trials: int = 0) -> None:
    path = folder / MANIFEST_FILE
    if not path.exists():
        if any(p.name != LOCK_FILE for p in folder.iterdir()):
            raise EvaluationError(f"{folder}: not empty and has no {MANIFEST_FILE}; refusing to evaluate into it")
        write_text_atomic(path, json.dumps(manifest, indent=2) + "\n")
        return
    try:
        stored = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise EvaluationError(f"{path}: unreadable ({exc}); evaluate into a new folder") from exc
    if not isinstance(stored, dict) or stored.get("format") != FORMAT:
        raise EvaluationError(f"{path}: not a forcealign evaluation folder")
    if isinstance(stored.get("fastening"), dict):
        stored = {**stored, "fastening": recorded_fastening(stored["fastening"])}
    diffs = [d for key in manifest for d in _differences(stored.get(key), manifest[key], key)]
    if diffs and trials > 0 and all(d.startswith("code.") for d in diffs) and set(range(trials)) <= set(read_results(folder)):
        return  # nothing left to simulate, so no trials from two versions of the code can mix
    if diffs:
        code = ""
        if any(d.startswith(("code.simulation_code", "code.trial_code")) for d in diffs):
            code = (
                "\ncode.simulation_code and code.trial_code fingerprint the code a trial depends on "
                "(forcealign.provenance.role_files('probe', engine) and role_files('trial', engine)): resume it with the code "
                "that began it"
            )
        raise EvaluationMismatchError(
            f"{path}: this folder holds an evaluation of a different task, seed, model, scenario or code, so it "
            "cannot be resumed:\n  " + "\n  ".join(diffs[:10]) + code + "\nuse another --out folder, or the settings that made this one"
        )


def _recover(path: Path) -> dict[int, TrialResult]:
    """Finished trials in the journal, after cutting off a torn last line (so the next append starts clean)."""
    if path.exists():
        data = path.read_bytes()
        if data and not data.endswith(b"\n"):
            with open(path, "r+b") as file:
                file.truncate(data.rfind(b"\n") + 1)
                os.fsync(file.fileno())
    return read_results(path.parent)


def read_results(folder: str | Path) -> dict[int, TrialResult]:
    """The finished trials of an evaluation folder, read only (no lock, nothing repaired)."""
    folder = Path(folder)
    try:
        rows = read_journal(folder / JOURNAL_FILE)
        results = [trial_from_dict(row) for row in rows]
    except (DatasetError, ValueError, TypeError) as exc:
        raise EvaluationError(f"{folder / JOURNAL_FILE}: corrupted journal ({exc})") from exc
    done: dict[int, TrialResult] = {}
    for result in results:
        done.setdefault(result.trial_id, result)
    return done
