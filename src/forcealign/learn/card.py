"""The model card: everything a trained model is besides its tensors.

Written as JSON next to the safetensors weights. It is enough to rebuild the
inference model (feature schema, encoder, normalisation, OOD thresholds,
architecture via the training config) and to trace it (dataset fingerprint,
metrics, library versions).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
from collections.abc import Mapping
from importlib.metadata import PackageNotFoundError, version
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from forcealign.learn.config import TrainingConfig
from forcealign.learn.features import FeatureSpec
from forcealign.provenance import FORMATS

FORMAT, FORMAT_VERSION = FORMATS["model"].name, FORMATS["model"].version
WEIGHTS_FILE = "model.safetensors"
CARD_FILE = "card.json"


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class DatasetRecord(_Record):
    fingerprint: str  # sha256 of the arrays trained on (after dropping failed rows)
    source: str
    source_info: Any = None  # the dataset's own info, where it offers a JSON-able one
    n_samples: int
    n_train: int
    n_val: int
    n_dropped: int


class OodRecord(_Record):
    detectors: tuple[str, ...]
    spread_threshold: float | None = None
    mahalanobis_threshold: float | None = None


class WeightsRecord(_Record):
    file: str = WEIGHTS_FILE
    sha256: str
    tensors: dict[str, tuple[int, ...]]


class ModelCard(_Record):
    format: Literal["forcealign.misalignment-model"] = "forcealign.misalignment-model"
    format_version: int = FORMAT_VERSION
    versions: dict[str, str]
    config: TrainingConfig
    inputs: tuple[FeatureSpec, ...]
    encoded_columns: tuple[str, ...]
    target: FeatureSpec
    encoder: dict[str, Any]
    input_normaliser: dict[str, list[float]]
    target_normaliser: dict[str, list[float]]
    ood: OodRecord
    dataset: DatasetRecord
    weights: WeightsRecord
    metrics: dict[str, Any] | None = None


def library_versions() -> dict[str, str]:
    found = {"python": platform.python_version()}
    for package in ("forcealign", "torch", "numpy", "safetensors"):
        try:
            found[package] = version(package)
        except PackageNotFoundError:
            found[package] = "not installed"
    return found


def fingerprint(arrays: Mapping[str, np.ndarray]) -> str:
    """sha256 over names, shapes and float64 bytes: equal data gives an equal print."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        array = np.ascontiguousarray(arrays[name], dtype=np.float64)
        digest.update(f"{name}:{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def describe_source(source: object) -> tuple[str, Any]:
    """A label for the card and the dataset's own info, if it has JSON-able info."""
    info = getattr(source, "info", None)
    if isinstance(info, BaseModel):
        info = info.model_dump(mode="json")
    elif dataclasses.is_dataclass(info) and not isinstance(info, type):
        info = dataclasses.asdict(info)
    try:
        json.dumps(info)
    except (TypeError, ValueError):
        info = None
    label = getattr(source, "label", None) or getattr(source, "folder", None) or getattr(source, "path", None)
    return (str(label) if label is not None else type(source).__name__), info
