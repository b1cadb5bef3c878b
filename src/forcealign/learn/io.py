"""Model directories: ``model.safetensors`` (tensors) + ``card.json`` (everything else).

Loading never unpickles: tensors come from safetensors, the rest from JSON
validated against :class:`ModelCard`. The card records the weights' sha256,
so a truncated or swapped weights file is caught before it is parsed.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import safetensors
import safetensors.numpy
from pydantic import ValidationError

from forcealign.learn.card import CARD_FILE, FORMAT, FORMAT_VERSION, ModelCard, WeightsRecord
from forcealign.learn.config import layer_shapes
from forcealign.learn.ensemble import MisalignmentModel, tensor_name
from forcealign.learn.errors import ModelFileError, SchemaMismatchError
from forcealign.learn.features import FeatureSource, FeatureSpec, SupportsArrays, gather
from forcealign.learn.ood import WHITENER
from forcealign.provenance import recorded_scenario
from forcealign.scenario import ScenarioConfig


def serialise(tensors: Mapping[str, np.ndarray]) -> bytes:
    return safetensors.numpy.save({name: np.ascontiguousarray(t) for name, t in tensors.items()})


def weights_record(tensors: Mapping[str, np.ndarray]) -> WeightsRecord:
    return WeightsRecord(
        sha256=hashlib.sha256(serialise(tensors)).hexdigest(),
        tensors={name: tuple(t.shape) for name, t in sorted(tensors.items())},
    )


def save_model(model: MisalignmentModel, directory: str | Path) -> Path:
    """Write the model to ``directory`` (created if needed); returns the directory."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    data = serialise(model.tensors)
    card = model.card.model_copy(update={"weights": weights_record(model.tensors)})
    # Weights first: a crash between the two writes leaves a card whose sha256
    # does not match, which load_model reports, rather than a silently stale pair.
    _write_atomic(directory / card.weights.file, data)
    _write_atomic(directory / CARD_FILE, card.model_dump_json(indent=2).encode())
    return directory


def load_model(directory: str | Path, expect: FeatureSource | Sequence[FeatureSpec] | None = None) -> MisalignmentModel:
    """Load a model directory; with ``expect``, also refuse features that differ from the model's.

    ``expect`` is a dataset or mapping of arrays (names and widths are checked)
    or a list of :class:`FeatureSpec` (names, widths, columns and units).
    Raises :class:`ModelFileError` for missing, truncated or foreign files and
    :class:`SchemaMismatchError` for a schema mismatch.
    """
    directory = Path(directory)
    card = _read_card(directory)
    tensors = _read_tensors(directory, card)
    model = MisalignmentModel(card, tensors)
    if expect is not None:
        check_schema(model, expect)
    return model


def training_scenario(directory: str | Path) -> ScenarioConfig:
    """The scenario the model's training dataset was collected in, as its card records it
    (else the defaults): the protocol a model is valid for. Loads the whole model, so a
    bad folder is one clear error before any work starts."""
    info = load_model(directory).card.dataset.source_info
    if isinstance(info, dict) and isinstance(info.get("scenario"), dict):
        return recorded_scenario(info["scenario"])
    return ScenarioConfig()


def check_schema(model: MisalignmentModel, expect: FeatureSource | Sequence[FeatureSpec]) -> None:
    if isinstance(expect, SupportsArrays):
        gather(expect, model.encoder.inputs)
    elif isinstance(expect, Mapping):
        model.check_features(expect)
    else:
        given = {spec.name: spec for spec in expect}
        differences = []
        for spec in model.card.inputs:
            other = given.get(spec.name)
            if other is None:
                differences.append(f"{spec.name}: missing")
            elif other != spec:
                fields = [f for f in ("width", "columns", "units") if getattr(other, f) != getattr(spec, f)]
                differences += [
                    f"{spec.name}.{f}: {getattr(other, f)}, model expects {getattr(spec, f)}" for f in fields
                ]
        if differences:
            raise SchemaMismatchError(differences)


def _read_card(directory: Path) -> ModelCard:
    path = directory / CARD_FILE
    if not path.is_file():
        raise ModelFileError(f"{directory}: no {CARD_FILE}, so not a forcealign model directory")
    try:
        raw = json.loads(path.read_bytes())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelFileError(f"{path}: not valid JSON ({exc}); the file is truncated or not a model card") from None
    found = raw.get("format") if isinstance(raw, dict) else None
    if found != FORMAT:
        raise ModelFileError(f"{path}: not a forcealign model card (format {found!r}, expected {FORMAT!r})")
    if raw.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: card format version {raw.get('format_version')!r}; this forcealign reads version {FORMAT_VERSION}"
        )
    try:
        card = ModelCard.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"])
        raise ModelFileError(f"{path}: invalid model card at {where}: {first['msg']}") from None
    if Path(card.weights.file).name != card.weights.file:
        raise ModelFileError(f"{path}: weights file {card.weights.file!r} must be a plain file name")
    return card


def _read_tensors(directory: Path, card: ModelCard) -> dict[str, np.ndarray]:
    path = directory / card.weights.file
    if not path.is_file():
        raise ModelFileError(f"{path}: missing; the card names it as the weights file")
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest() != card.weights.sha256:
        raise ModelFileError(
            f"{path}: contents do not match the sha256 in {CARD_FILE} (truncated, corrupted or from another model)"
        )
    try:
        tensors = safetensors.numpy.load(data)
    except safetensors.SafetensorError as exc:
        raise ModelFileError(f"{path}: not a readable safetensors file ({exc})") from None
    expected = _expected_shapes(card)
    found = {name: tuple(t.shape) for name, t in tensors.items()}
    if found != expected:
        differences = [f"{n}: missing" for n in expected if n not in found]
        differences += [f"{n}: unexpected" for n in found if n not in expected]
        differences += [
            f"{n}: shape {found[n]}, expected {s}" for n, s in expected.items() if n in found and found[n] != s
        ]
        raise ModelFileError(f"{path}: tensors do not fit the card's architecture: " + "; ".join(differences[:5]))
    return tensors


def _expected_shapes(card: ModelCard) -> dict[str, tuple[int, ...]]:
    config, n_inputs = card.config, len(card.encoded_columns)
    shapes: dict[str, tuple[int, ...]] = {WHITENER: (n_inputs, n_inputs)}
    for k in range(config.ensemble):
        for i, (out, inp) in enumerate(layer_shapes(config.network, n_inputs, card.target.width)):
            shapes[tensor_name(k, i, "weight")] = (out, inp)
            shapes[tensor_name(k, i, "bias")] = (out,)
    return shapes


def _write_atomic(path: Path, data: bytes) -> None:
    temporary = path.with_name(path.name + ".partial")
    temporary.write_bytes(data)
    os.replace(temporary, path)
