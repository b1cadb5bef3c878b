"""Errors of the evaluation layer. Each message names the folder or field at fault and what to do."""

from __future__ import annotations

from forcealign.errors import ForcealignError


class EvaluationError(ForcealignError):
    """Base class: the evaluation run itself broke (not one trial, which is recorded instead)."""


class EvaluationMismatchError(EvaluationError):
    """The output folder holds an evaluation of a different task, seed, model, scenario or code."""
