"""Train a misalignment model end to end: split, fit K members, calibrate, report, save.

``out_dir`` receives the model (``model.safetensors`` + ``card.json``), the loss
curves (``loss_curves.{png,csv,json}``, paper Fig. 4), the Table II row
(``table2.md``) and the full report (``report.json``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from torch import nn

from forcealign.learn.card import DatasetRecord, ModelCard, OodRecord, describe_source, fingerprint, library_versions
from forcealign.learn.config import TrainingConfig
from forcealign.learn.ensemble import MisalignmentModel, tensor_name
from forcealign.learn.features import FEATURES, FeatureSource, InputEncoder, gather
from forcealign.learn.fit import History, Split, deterministic_torch, fit_network
from forcealign.learn.io import save_model, weights_record
from forcealign.learn.loss import misalignment_loss_np
from forcealign.learn.model import MisalignmentMLP
from forcealign.learn.normalise import Normaliser
from forcealign.learn.ood import WHITENER, fit_whitener, threshold
from forcealign.learn.plots import write_curves
from forcealign.learn.report import REPORT_FILE, MemberMetrics, SplitMetrics, TrainingReport
from forcealign.provenance import recorded_scenario
from forcealign.scenario import DRAKE_ONLY_FIELDS, EngineName, ScenarioConfig

TABLE_FILE = "table2.md"


def train(
    data: FeatureSource | str | Path | Sequence[FeatureSource | str | Path],
    out_dir: str | Path,
    config: TrainingConfig | None = None,
    ensemble: int | None = None,
    unseen: FeatureSource | str | Path | None = None,
    *,
    task: str | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = print,
) -> TrainingReport:
    """Train ``ensemble`` networks (default ``config.ensemble``) on ``data`` and write them to ``out_dir``.

    ``data`` and ``unseen`` are dataset directories (read with
    ``forcealign.data.load_dataset``), datasets, or mappings of arrays. ``unseen``
    is only evaluated, as the paper's "unseen data" column. ``log`` receives the
    Table II row; ``progress`` shows a bar per epoch.
    """
    config = config or TrainingConfig()
    if ensemble is not None:
        config = TrainingConfig.model_validate({**config.model_dump(), "ensemble": ensemble})
    out_dir = Path(out_dir)  # created by save_model, once the data has been read and trained on
    target = config.features.target
    names = [*config.features.inputs, target]
    given = _as_list(data)
    sources = [_open(d) for d in given]
    label, info = _describe_all(sources, config.engines)  # refuses mixed scenarios and engines before any training
    arrays, dropped = _gather_all(sources, names)
    train_idx, val_idx = _split(len(arrays[target]), config)
    pick = lambda idx: {name: a[idx] for name, a in arrays.items()}  # noqa: E731
    train_arrays, val_arrays = pick(train_idx), pick(val_idx)

    encoder = InputEncoder.fit(config.features.inputs, config.features.orientation_encoding, train_arrays)
    x_train, x_val = encoder.encode(train_arrays), encoder.encode(val_arrays)
    inputs = Normaliser.fit(x_train)
    targets = Normaliser.fit(train_arrays[target]) if config.network.normalise_targets else Normaliser.identity(3)
    split = Split(
        inputs.apply(x_train), train_arrays[target], inputs.apply(x_val), val_arrays[target], targets.mean, targets.std
    )

    start = time.perf_counter()
    seeds = [config.seed + k for k in range(config.ensemble)]
    networks: list[MisalignmentMLP] = []
    histories: list[History] = []
    with deterministic_torch(config.num_threads):
        for k, seed in enumerate(seeds):
            label = f"member {k + 1}/{config.ensemble}" if config.ensemble > 1 else "training"
            network, history = fit_network(split, config, seed, progress=progress, label=label)
            networks.append(network)
            histories.append(history)
    training_seconds = time.perf_counter() - start

    tensors = _tensors(networks)
    tensors[WHITENER] = fit_whitener(split.x_train, config.ood.ridge)
    card = ModelCard(
        versions=library_versions(),
        config=config,
        inputs=tuple(encoder.specs),
        encoded_columns=tuple(encoder.columns),
        target=FEATURES[target],
        encoder=encoder.to_dict(),
        input_normaliser=inputs.to_dict(),
        target_normaliser=targets.to_dict(),
        ood=OodRecord(detectors=config.ood.detectors),
        dataset=DatasetRecord(
            fingerprint=fingerprint(arrays),
            source=" + ".join(map(str, given)) if all(isinstance(d, (str, Path)) for d in given) else label,
            source_info=info,
            n_samples=len(arrays[target]),
            n_train=len(train_idx),
            n_val=len(val_idx),
            n_dropped=dropped,
        ),
        weights=weights_record(tensors),
    )
    card = card.model_copy(update={"ood": _calibrate(MisalignmentModel(card, tensors), val_arrays, config)})
    model = MisalignmentModel(card, tensors)

    unseen_arrays, unseen_dropped = (
        _gather_all([_open(d) for d in _as_list(unseen)], names) if unseen is not None else (None, None)
    )
    radius = config.loss.radius
    measure = lambda a: _measure(model, a, target, train_arrays[target].mean(axis=0), radius)  # noqa: E731
    train_metrics, val_metrics = measure(train_arrays), measure(val_arrays)
    unseen_metrics = measure(unseen_arrays) if unseen_arrays is not None else None
    members = _member_metrics(model, seeds, train_arrays, val_arrays, target, radius)
    metrics = {
        "table_ii": {
            "train": train_metrics.loss,
            "validation": val_metrics.loss,
            "unseen": None if unseen_metrics is None else unseen_metrics.loss,
        },
        "train": train_metrics.model_dump(),
        "validation": val_metrics.model_dump(),
        "unseen": None if unseen_metrics is None else unseen_metrics.model_dump(),
    }
    model = MisalignmentModel(card.model_copy(update={"metrics": metrics}), tensors)
    save_model(model, out_dir)

    task = task or (Path(data).name if isinstance(data, (str, Path)) else "model")
    files = write_curves(histories, seeds, out_dir, title=f"{task}: training and validation loss")
    files |= {"card": out_dir / "card.json", "weights": out_dir / card.weights.file}
    files |= {"table": out_dir / TABLE_FILE, "report": out_dir / REPORT_FILE}
    report = TrainingReport(
        task=task,
        model_dir=str(out_dir),
        ensemble=config.ensemble,
        epochs=config.epochs,
        train=train_metrics,
        validation=val_metrics,
        unseen=unseen_metrics,
        unseen_dropped=unseen_dropped,
        members=members,
        ood_thresholds={"spread": card.ood.spread_threshold, "mahalanobis": card.ood.mahalanobis_threshold},
        seconds_per_epoch=float(np.mean([np.mean(h.seconds) for h in histories])),
        training_seconds=training_seconds,
        files={name: str(path) for name, path in files.items()},
    )
    (out_dir / TABLE_FILE).write_text(report.table_markdown())
    (out_dir / REPORT_FILE).write_text(report.model_dump_json(indent=2))
    if log is not None:
        log(report.table_markdown())
    return report


def _as_list(data) -> list:
    return list(data) if isinstance(data, (list, tuple)) else [data]


def _gather_all(sources: list[FeatureSource], names: list[str]) -> tuple[dict[str, np.ndarray], int]:
    """Several datasets as one: their rows concatenated in the order given."""
    parts = [gather(source, names) for source in sources]
    arrays = {name: np.concatenate([p[0][name] for p in parts]) for name in names}
    return arrays, sum(p[1] for p in parts)


def _describe_all(sources: list[FeatureSource], engines: tuple[EngineName, ...]) -> tuple[str, object]:
    """The card's label and dataset info. Datasets trained on together must have been
    collected in one scenario (the model is only valid for the contact it learned), and
    each in one of ``engines``; with several engines, their scenarios may differ in the
    engine and its own section only."""
    described = [describe_source(source) for source in sources]
    recorded = [info.get("scenario") if isinstance(info, dict) else None for _, info in described]
    for (label, _), scenario in zip(described, recorded):
        engine = recorded_scenario(scenario).simulation.engine if scenario is not None else None
        if engine is not None and engine not in engines:
            raise ValueError(
                f"{label} was collected in {engine}, and this model is trained on {', '.join(engines)} data only "
                f"(--set engines=[{','.join(dict.fromkeys([*engines, engine]))}] trains across them)"
            )
    # Read as recorded (fields added since take their old values), so old and new records of
    # one scenario compare equal, and without what the record's engine does not read.
    scenarios = [_as_simulated(recorded_scenario(s), across_engines=len(engines) > 1) if s is not None else None for s in recorded]
    if any(s != scenarios[0] for s in scenarios[1:]):
        labels = ", ".join(label for label, _ in described)
        raise ValueError(f"the datasets {labels} were collected in different scenarios; train on one scenario at a time")
    return " + ".join(label for label, _ in described), described[0][1]


def _as_simulated(scenario: ScenarioConfig, across_engines: bool) -> dict:
    """The fields of ``scenario`` its engine simulates with (Drake does not read the mujoco
    section, MuJoCo not ``DRAKE_ONLY_FIELDS``); ``across_engines`` drops the engine's own
    settings and its name too, so that two engines' records of one cell compare equal."""
    record = scenario.model_dump(mode="json")
    engine = scenario.simulation.engine
    if engine == "drake" or across_engines:
        record.pop("mujoco")
    if engine == "mujoco" or across_engines:
        for section, field in DRAKE_ONLY_FIELDS:
            record[section].pop(field)
    if across_engines:
        record["simulation"].pop("engine")
    return record


def _open(data: FeatureSource | str | Path) -> FeatureSource:
    if isinstance(data, (str, Path)):
        # Imported here so that training on in-memory arrays does not need the data layer.
        from forcealign.data import load_dataset

        return load_dataset(data)
    return data


def _split(n: int, config: TrainingConfig) -> tuple[np.ndarray, np.ndarray]:
    n_val = max(1, round(config.val_fraction * n))
    if n - n_val < 2:
        raise ValueError(f"{n} usable samples: too few to train (need at least 2 after holding out {n_val})")
    order = np.random.default_rng(config.seed).permutation(n)
    # Every member shares this split, so the validation set that calibrates the
    # OOD thresholds is unseen by all of them.
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def _tensors(networks: list[MisalignmentMLP]) -> dict[str, np.ndarray]:
    tensors = {}
    for k, network in enumerate(networks):
        for i, layer in enumerate(network.layers):
            assert isinstance(layer, nn.Linear)
            tensors[tensor_name(k, i, "weight")] = layer.weight.detach().numpy().copy()
            tensors[tensor_name(k, i, "bias")] = layer.bias.detach().numpy().copy()
    return tensors


def _calibrate(model: MisalignmentModel, val_arrays: Mapping[str, np.ndarray], config: TrainingConfig) -> OodRecord:
    estimate = model.estimate(val_arrays)
    ood = config.ood
    limit = lambda scores: threshold(scores, ood.quantile, ood.margin)  # noqa: E731
    return OodRecord(
        detectors=ood.detectors,
        # One network has no spread to threshold; the Mahalanobis score still applies.
        spread_threshold=limit(estimate.spread) if "spread" in ood.detectors and model.members > 1 else None,
        mahalanobis_threshold=limit(estimate.mahalanobis) if "mahalanobis" in ood.detectors else None,
    )


def _measure(
    model: MisalignmentModel, arrays: Mapping[str, np.ndarray], target: str, train_mean: np.ndarray, radius: float
) -> SplitMetrics:
    estimate = model.estimate(arrays)
    return SplitMetrics.measure(estimate.mean, arrays[target], train_mean, radius, estimate.ood)


def _member_metrics(
    model: MisalignmentModel,
    seeds: list[int],
    train_arrays: Mapping[str, np.ndarray],
    val_arrays: Mapping[str, np.ndarray],
    target: str,
    radius: float,
) -> tuple[MemberMetrics, ...]:
    train_pred, val_pred = model.members_predict(train_arrays), model.members_predict(val_arrays)
    return tuple(
        MemberMetrics(
            seed=seed,
            train_loss=misalignment_loss_np(train_pred[k], train_arrays[target], radius),
            val_loss=misalignment_loss_np(val_pred[k], val_arrays[target], radius),
        )
        for k, seed in enumerate(seeds)
    )
