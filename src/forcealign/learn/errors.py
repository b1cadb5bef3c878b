"""Errors a caller can act on: which file is bad, or which feature differs."""

from __future__ import annotations

from forcealign.errors import ForcealignError


class LearnError(ForcealignError):
    """Base class for forcealign.learn errors."""


class ModelFileError(LearnError):
    """A model directory or file is missing, truncated, foreign or inconsistent."""


class SchemaMismatchError(LearnError):
    """Features given to a model differ from those it was trained on.

    ``differences`` lists each difference as one line, e.g.
    ``"q: width 6, model expects 7"``.
    """

    def __init__(self, differences: list[str], context: str = "features"):
        self.differences = differences
        super().__init__(f"{context} do not match the model's schema: " + "; ".join(differences))
