"""Training, model files and OOD on synthetic probe-like data (fast; see test_learn_real.py
for the same behaviour on simulated probes)."""

from __future__ import annotations

import hashlib
import json
import math
import pathlib
import pickle

import numpy as np
import pytest

import forcealign.data
from figure_checks import assert_figure
from forcealign.learn import (
    FEATURES,
    ModelFileError,
    SchemaMismatchError,
    TrainingConfig,
    load_model,
    load_training_config,
    save_model,
)
from forcealign.learn.card import CARD_FILE, WEIGHTS_FILE
from forcealign.learn.train import train

FEATURE_NAMES = ("wrench", "q", "tip_position", "tip_quaternion")


def synthetic_probes(n: int, seed: int) -> dict[str, np.ndarray]:
    """Arrays shaped like the probe recorder's: the estimate's error shows in the wrench,
    the tip pose and the joints, plus noise; quaternion signs flip as the recorder's do."""
    rng = np.random.default_rng(seed)
    m = rng.uniform([-0.004, -0.004, -0.1], [0.004, 0.004, 0.1], (n, 3))
    wrench = np.c_[np.tanh(m[:, :2] * 300), 10.0 + 50 * m[:, 0], 2 * m[:, 2:], np.zeros((n, 2))]
    yaw = m[:, 2]
    quaternion = np.c_[np.full(n, 1e-3), np.cos(yaw / 2), np.sin(yaw / 2), np.zeros(n)]
    return {
        "wrench": wrench + rng.normal(0.0, 0.01, (n, 6)),
        "q": np.c_[m[:, :1] * 5, m[:, 1:2] * 5, rng.normal(0.0, 0.01, (n, 5))],
        "tip_position": np.c_[0.55 + m[:, 0], m[:, 1], np.full(n, 0.006)],
        "tip_quaternion": quaternion * rng.choice([-1.0, 1.0], n)[:, None],
        "misalignment": m,
    }


def one(arrays: dict[str, np.ndarray], i: int = 0) -> dict[str, np.ndarray]:
    return {name: arrays[name][i] for name in FEATURE_NAMES}


def far_outside(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Contacts unlike any in training: 5x the wrench, the tip 5 cm away."""
    return {**arrays, "wrench": arrays["wrench"] * 5.0, "tip_position": arrays["tip_position"] + [0.05, 0.05, 0.0]}


FAST = load_training_config("fixed", overrides=["epochs=40"])


@pytest.fixture(scope="module")
def data():
    return synthetic_probes(300, seed=0)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("model")
    report = train(data, out, FAST, ensemble=3, unseen=synthetic_probes(60, seed=1), progress=False, log=None)
    return out, report


def test_training_beats_the_mean_and_writes_table_ii_and_curves(trained):
    out, report = trained
    assert report.validation.loss < 0.05 * report.validation.mean_predictor_loss
    assert report.unseen is not None and report.unseen.loss < 0.05 * report.unseen.mean_predictor_loss
    assert len(report.members) == 3 and report.seconds_per_epoch > 0
    names = ("card.json", "model.safetensors", "loss_curves.png", "loss_curves.csv", "loss_curves.json")
    for name in names + ("table2.md", "report.json"):
        assert (out / name).stat().st_size > 0, name
    assert_figure(out / "loss_curves.png")
    curves = json.loads((out / "loss_curves.json").read_text())["members"]
    assert len(curves) == 3 and all(len(c["train"]) == len(c["val"]) == 40 for c in curves)
    assert len((out / "loss_curves.csv").read_text().splitlines()) == 1 + 3 * 40
    table = (out / "table2.md").read_text()
    assert report.table_row() in table and f"{report.unseen.loss:.3g}" in report.table_row()


def test_card_records_schema_normalisation_config_fingerprint_metrics_and_versions(trained):
    out, report = trained
    card = json.loads((out / CARD_FILE).read_text())
    assert [f["name"] for f in card["inputs"]] == list(FEATURE_NAMES)
    assert card["inputs"][0]["units"] == ["N", "N", "N", "N m", "N m", "N m"]
    assert card["target"]["columns"] == ["dx", "dy", "dtheta"]
    assert len(card["input_normaliser"]["mean"]) == len(card["encoded_columns"]) == 20
    assert TrainingConfig.model_validate(card["config"]).ensemble == 3
    assert len(card["dataset"]["fingerprint"]) == 64 and card["dataset"]["n_samples"] == 300
    assert card["metrics"]["table_ii"]["validation"] == pytest.approx(report.validation.loss)
    assert {"python", "torch", "numpy", "safetensors", "forcealign"} <= set(card["versions"])


def test_same_seed_gives_identical_weights_and_another_seed_does_not(data, tmp_path):
    config = load_training_config(overrides=["epochs=3"])
    first = train(data, tmp_path / "a", config, ensemble=2, progress=False, log=None)
    second = train(data, tmp_path / "b", config, ensemble=2, progress=False, log=None)
    other = train(data, tmp_path / "c", config.model_copy(update={"seed": 1}), ensemble=2, progress=False, log=None)
    a, b, c = (load_model(pathlib.Path(r.model_dir)) for r in (first, second, other))
    assert a.tensors.keys() == b.tensors.keys()
    for name in a.tensors:
        np.testing.assert_array_equal(a.tensors[name], b.tensors[name], err_msg=name)
    assert (tmp_path / "a" / WEIGHTS_FILE).read_bytes() == (tmp_path / "b" / WEIGHTS_FILE).read_bytes()
    assert not np.array_equal(a.tensors["member0.layers.0.weight"], c.tensors["member0.layers.0.weight"])
    # Members of one ensemble start from different seeds.
    assert not np.array_equal(a.tensors["member0.layers.0.weight"], a.tensors["member1.layers.0.weight"])


def test_save_load_round_trip_gives_identical_predictions(trained, data, tmp_path):
    out, _ = trained
    model = load_model(out, expect=data)
    copy = load_model(save_model(model, tmp_path / "copy"))
    batch = {name: data[name][:50] for name in FEATURE_NAMES}
    for got, want in zip(copy.predict(batch), model.predict(batch)):
        np.testing.assert_array_equal(got, want)
    assert copy.predict(one(data, 3)) == model.predict(one(data, 3))
    dx, dy, dtheta, spread = model.predict(one(data, 3))
    assert all(isinstance(v, float) for v in (dx, dy, dtheta, spread))
    np.testing.assert_allclose(model.predict(batch).dx[3], dx, rtol=1e-6)


def test_feature_mismatch_is_refused_naming_the_difference(trained, data):
    out, _ = trained
    model = load_model(out)
    sample = one(data)
    with pytest.raises(SchemaMismatchError, match="q: missing"):
        model.predict({k: v for k, v in sample.items() if k != "q"})
    with pytest.raises(SchemaMismatchError, match=r"tip_quaternion: width 3, model expects 4"):
        model.predict({**sample, "tip_quaternion": sample["tip_quaternion"][:3]})
    with pytest.raises(SchemaMismatchError, match="wrench: shape"):
        load_model(out, expect=_Dataset({**data, "wrench": data["wrench"][:, :3]}))
    in_mm = FEATURES["tip_position"].model_copy(update={"units": ("mm", "mm", "mm")})
    specs = [FEATURES[n] for n in FEATURE_NAMES if n != "tip_position"] + [in_mm]
    expected = r"tip_position.units: \('mm', 'mm', 'mm'\), model expects \('m', 'm', 'm'\)"
    with pytest.raises(SchemaMismatchError, match=expected):
        load_model(out, expect=specs)
    load_model(out, expect=[FEATURES[n] for n in FEATURE_NAMES])


class _Payload:
    """Unpickling this would create ``marker``: proof that a load never unpickles."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (pathlib.Path.touch, (self.marker,))


def _copy(out: pathlib.Path, to: pathlib.Path) -> pathlib.Path:
    to.mkdir()
    for name in (CARD_FILE, WEIGHTS_FILE):
        (to / name).write_bytes((out / name).read_bytes())
    return to


def test_corrupt_truncated_or_foreign_files_give_clear_errors(trained, tmp_path):
    out, _ = trained
    with pytest.raises(ModelFileError, match="no card.json"):
        load_model(tmp_path / "nowhere")

    truncated = _copy(out, tmp_path / "truncated")
    data = (truncated / WEIGHTS_FILE).read_bytes()
    (truncated / WEIGHTS_FILE).write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="do not match the sha256"):
        load_model(truncated)

    pickled = _copy(out, tmp_path / "pickled")
    marker = tmp_path / "unpickled"
    payload = pickle.dumps(_Payload(marker))
    (pickled / WEIGHTS_FILE).write_bytes(payload)
    card = json.loads((pickled / CARD_FILE).read_text())
    card["weights"]["sha256"] = hashlib.sha256(payload).hexdigest()  # as if the card were forged too
    (pickled / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelFileError, match="not a readable safetensors file"):
        load_model(pickled)
    assert not marker.exists()

    half_card = _copy(out, tmp_path / "half_card")
    text = (half_card / CARD_FILE).read_text()
    (half_card / CARD_FILE).write_text(text[: len(text) // 2])
    with pytest.raises(ModelFileError, match="not valid JSON"):
        load_model(half_card)

    foreign = _copy(out, tmp_path / "foreign")
    (foreign / CARD_FILE).write_text(json.dumps({"model_type": "bert"}))
    with pytest.raises(ModelFileError, match="not a forcealign model card"):
        load_model(foreign)

    resized = _copy(out, tmp_path / "resized")
    card = json.loads((resized / CARD_FILE).read_text())
    card["config"]["ensemble"] = 4
    (resized / CARD_FILE).write_text(json.dumps(card))
    with pytest.raises(ModelFileError, match="member3.layers.0.weight: missing"):
        load_model(resized)


def test_ood_flag_fires_far_outside_training_data_not_on_validation(trained, data):
    out, report = trained
    model = load_model(out)
    assert report.validation.ood_fraction == 0.0
    assert report.ood_thresholds["spread"] > 0 and report.ood_thresholds["mahalanobis"] > 0
    estimate = model.estimate(far_outside({name: data[name][:20] for name in FEATURE_NAMES}))
    assert estimate.ood.all()
    assert model.estimate(far_outside(one(data))).ood


def test_single_network_flags_ood_by_input_distance(data, tmp_path):
    report = train(data, tmp_path, FAST.model_copy(update={"epochs": 5}), progress=False, log=None)
    assert report.ood_thresholds["spread"] is None and report.validation.ood_fraction == 0.0
    model = load_model(tmp_path)
    assert model.predict(one(data)).spread == 0.0
    assert model.estimate(far_outside(one(data))).ood


class _Dataset:
    """Stands in for forcealign.data.Dataset."""

    info = {"name": "synthetic", "fingerprint": "abc"}
    path = "data/synthetic"

    def __init__(self, arrays):
        self._arrays = arrays

    def arrays(self, names, only_ok=True):
        return {name: self._arrays[name] for name in names}


def test_trains_from_a_dataset_path_via_the_data_layer(data, tmp_path, monkeypatch):
    opened = []
    monkeypatch.setattr(
        forcealign.data, "load_dataset", lambda path: opened.append(str(path)) or _Dataset(data), raising=False
    )
    nan_row = {k: v.copy() for k, v in data.items()}
    nan_row["wrench"][0, 0] = math.nan
    config = FAST.model_copy(update={"epochs": 2})
    report = train("data/fixed-s", tmp_path, config, unseen=nan_row, progress=False, log=None)
    assert opened == ["data/fixed-s"] and report.task == "fixed-s" and report.unseen_dropped == 1
    card = json.loads((tmp_path / CARD_FILE).read_text())
    assert card["dataset"]["source"] == "data/fixed-s" and card["dataset"]["source_info"] == _Dataset.info


def test_unseen_data_without_a_feature_is_refused(data, tmp_path):
    unseen = {k: v for k, v in synthetic_probes(10, seed=2).items() if k != "q"}
    with pytest.raises(SchemaMismatchError, match="q: missing"):
        train(data, tmp_path, FAST.model_copy(update={"epochs": 1}), unseen=unseen, progress=False, log=None)
