"""Errors of the data layer. Each message names the file or field at fault and what to do."""

from __future__ import annotations

from forcealign.errors import ForcealignError


class DatasetError(ForcealignError):
    """Base class: anything wrong with a dataset spec, folder or collection run."""


class SpecError(DatasetError, ValueError):
    """A dataset spec or preset is invalid or unknown."""


class DatasetFormatError(DatasetError):
    """A dataset folder cannot be read: missing, foreign, incompatible or corrupted files."""


class DatasetWriteError(DatasetError, OSError):
    """Writing failed (unwritable folder, disk full); every shard written before stays readable."""


class ResumeMismatchError(DatasetError):
    """The output folder holds a dataset made from a different spec, scenario or simulator."""


class CollectionError(DatasetError):
    """The collection run itself broke (a worker process died), not one sample."""
