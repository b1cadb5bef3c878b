"""TrialResult <-> the JSON line of the journal (``TrialResult.to_dict`` one way, this the other)."""

from __future__ import annotations

import dataclasses
from typing import Any

from forcealign.fasten.records import AttemptRecord, TrialResult

_TUPLES = {"true_pose", "initial_estimate", "final_estimate"}
_ATTEMPT_TUPLES = {"estimate", "wrench", "correction"}


def trial_from_dict(row: dict) -> TrialResult:
    """Rebuild a journalled result; unknown keys are an error, not silently dropped."""
    known = {f.name for f in dataclasses.fields(TrialResult)}
    if set(row) - known:
        raise ValueError(f"unknown trial result fields {sorted(set(row) - known)}")
    values: dict[str, Any] = {k: (tuple(v) if k in _TUPLES else v) for k, v in row.items() if k != "attempt_log"}
    attempts = []
    for attempt in row.get("attempt_log", []):
        fields: dict[str, Any] = {k: (tuple(v) if k in _ATTEMPT_TUPLES else v) for k, v in attempt.items()}
        attempts.append(AttemptRecord(**fields))
    return TrialResult(**values, attempt_log=attempts)
