"""The learner on a small dataset from the real probe simulator (paper II-B protocol,
shortened: 5 ms steps, 1.5 s descent, 0.5 s settle, +-5 mm and +-0.15 rad)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from forcealign.data import DatasetSpec, MisalignmentSetSpec, collect, load_dataset
from forcealign.learn import load_model, load_training_config, save_model
from forcealign.learn.train import train
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides
from forcealign.sim.episode import ProbeRequest, ProbeSimulator
from test_data_helpers import write_fake_dataset

FIELDS = ("wrench", "q", "tip_position", "tip_quaternion", "misalignment")
FAST_PROBE = ["probe.descent_duration=1.5", "probe.settle_duration=0.5"]


def probe_dataset(simulator: ProbeSimulator, n: int, seed: int) -> dict[str, np.ndarray]:
    """n probes with uniformly random misalignments; a failed probe is a row of NaN, as in a dataset."""
    rng = np.random.default_rng(seed)
    rows: dict[str, list] = {name: [] for name in FIELDS}
    for dx, dy, dtheta in rng.uniform([-0.005, -0.005, -0.15], [0.005, 0.005, 0.15], (n, 3)):
        result = simulator.run(ProbeRequest(misalignment=PlanarPose(x=dx, y=dy, theta=dtheta)))
        for name in FIELDS:
            value = np.asarray(getattr(result, name), dtype=np.float64)
            rows[name].append(value if result.ok or name == "misalignment" else np.full_like(value, math.nan))
    return {name: np.array(values) for name, values in rows.items()}


@pytest.fixture(scope="session")
def probes():
    """48 probes to train on and 12 unseen ones from other draws (about 20 s)."""
    simulator = ProbeSimulator(apply_overrides(ScenarioConfig(), FAST_PROBE))
    return probe_dataset(simulator, 48, seed=7), probe_dataset(simulator, 12, seed=8)


@pytest.fixture(scope="session")
def trained(probes, tmp_path_factory):
    data, unseen = probes
    out = tmp_path_factory.mktemp("fixed-real")
    config = load_training_config("fixed")
    report = train(data, out, config, ensemble=3, unseen=unseen, task="fixed-real", progress=False, log=None)
    return out, report


def test_validation_loss_is_far_below_predicting_the_mean(trained):
    _, report = trained
    assert report.validation.n >= 8
    assert report.validation.loss < 0.05 * report.validation.mean_predictor_loss
    assert report.unseen.loss < 0.05 * report.unseen.mean_predictor_loss
    # Errors well inside the socket's 1.5 mm play.
    assert report.unseen.rmse_dx_mm < 0.75 and report.unseen.rmse_dy_mm < 0.75


def test_ood_flag_fires_far_outside_the_probes_not_on_validation(trained, probes):
    out, report = trained
    data, _ = probes
    model = load_model(out, expect=data)
    assert report.validation.ood_fraction == 0.0
    features = {name: data[name][:10] for name in FIELDS[:4]}
    shifted = {**features, "wrench": 5.0 * features["wrench"], "tip_position": features["tip_position"] + 0.05}
    assert model.estimate(shifted).ood.all()
    # A contact 20 mm off, far outside the +-5 mm trained on.
    assert model.estimate({**features, "tip_position": features["tip_position"] + [0.02, 0.0, 0.0]}).ood.all()


def test_round_trip_and_single_sample_prediction_inside_a_control_loop(trained, probes, tmp_path):
    out, _ = trained
    data, unseen = probes
    model = load_model(out)
    copy = load_model(save_model(model, tmp_path))
    batch = {name: unseen[name] for name in FIELDS[:4]}
    for got, want in zip(copy.predict(batch), model.predict(batch)):
        np.testing.assert_array_equal(got, want)
    sample = {name: data[name][0] for name in FIELDS[:4]}
    dx, dy, dtheta, spread = model.predict(sample)
    np.testing.assert_allclose([dx, dy, dtheta], data["misalignment"][0], atol=3e-3)  # 48 probes, 200 epochs
    assert spread >= 0.0
    calls = 2000
    start = time.perf_counter()
    for _ in range(calls):
        model.predict(sample)
    microseconds = (time.perf_counter() - start) / calls * 1e6
    assert microseconds < 1000.0, f"{microseconds:.0f} us per predict() call"


def test_same_seed_same_weights_on_probes(probes, tmp_path):
    data, _ = probes
    config = load_training_config("fixed", overrides=["epochs=20"])
    a = train(data, tmp_path / "a", config, progress=False, log=None)
    b = train(data, tmp_path / "b", config, progress=False, log=None)
    assert (tmp_path / "a" / "model.safetensors").read_bytes() == (tmp_path / "b" / "model.safetensors").read_bytes()
    assert a.validation.loss == b.validation.loss


def test_trains_from_a_collected_dataset_folder(tmp_path):
    """The path the CLI takes: a folder written by forcealign.data.collect, read with load_dataset."""
    spec = DatasetSpec(
        name="learn-test",
        sampling="random",
        seed=3,
        misalignments=MisalignmentSetSpec(
            counts=(2, 2, 2), dx_range=(-0.005, 0.005), dy_range=(-0.005, 0.005), dtheta_range=(-0.15, 0.15)
        ),
        overrides=tuple(FAST_PROBE),
    )
    collect(spec, tmp_path / "data", workers=1, progress=False)
    config = load_training_config("fixed", overrides=["epochs=5"])
    report = train(tmp_path / "data", tmp_path / "model", config, ensemble=2, progress=False, log=None)
    assert report.task == "data" and report.train.n + report.validation.n == 8
    model = load_model(tmp_path / "model", expect=load_dataset(tmp_path / "data"))
    assert model.card.dataset.source == str(tmp_path / "data")
    assert model.card.dataset.source_info["spec"]["name"] == "learn-test"


def test_trains_on_several_datasets_of_one_scenario_and_refuses_mixed_scenarios(tmp_path):
    """Two collected folders train as one (their rows concatenated); folders collected in
    different scenarios are refused, since the model is only valid for one contact."""
    def spec(name, seed, overrides):
        return DatasetSpec(
            name=name,
            sampling="random",
            seed=seed,
            misalignments=MisalignmentSetSpec(counts=(2, 2, 1), dx_range=(-0.004, 0.004), dy_range=(-0.004, 0.004)),
            overrides=tuple(overrides),
        )

    # Rows written as collect writes them (the concatenation and the refusal depend on the folders, not the physics).
    for name, seed, overrides in (("a", 1, FAST_PROBE), ("b", 2, FAST_PROBE), ("c", 3, [*FAST_PROBE, "probe.settled_band=0.05"])):
        write_fake_dataset(tmp_path / name, spec(name, seed, overrides))
    config = load_training_config("fixed", overrides=["epochs=3"])
    report = train([tmp_path / "a", tmp_path / "b"], tmp_path / "ab", config, ensemble=1, progress=False, log=None)
    assert report.train.n + report.validation.n == sum(load_dataset(tmp_path / name).info.counts.ok for name in "ab")
    card = load_model(tmp_path / "ab").card
    assert card.dataset.source == f"{tmp_path / 'a'} + {tmp_path / 'b'}"
    with pytest.raises(ValueError, match="collected in different scenarios"):
        train([tmp_path / "a", tmp_path / "c"], tmp_path / "ac", config, ensemble=1, progress=False, log=None)


def test_a_model_refuses_in_one_line_a_fastener_it_was_not_fitted_for(trained):
    from forcealign.fasten import registry

    out, _ = trained
    fitted = registry.method("paper", out).scenario.fastener
    assert registry.method("paper", out, scenario_overrides=["probe.read_samples=3"]).scenario.fastener == fitted
    for override, field in (("fastener.head_across_flats=0.013", "head_across_flats"), ("fastener.socket_across_flats=0.0146", "socket_across_flats")):
        with pytest.raises(ValueError, match=rf"fitted for fastener\.{field} = .*collect scans of this fastener") as refused:
            registry.method("paper", out, scenario_overrides=[override])
        assert "\n" not in str(refused.value)


def test_a_model_refuses_data_from_an_engine_it_was_not_told_to_accept(tmp_path):
    """Datasets record their engine (in their scenario); training takes only the engines
    its config names, and across engines the scenarios may differ in the engine alone."""
    def spec(name, seed, engine):
        return DatasetSpec(
            name=name, sampling="random", seed=seed,
            misalignments=MisalignmentSetSpec(counts=(2, 2, 1), dx_range=(-0.004, 0.004), dy_range=(-0.004, 0.004)),
            overrides=(*FAST_PROBE, f"simulation.engine={engine}"),
        )

    for name, seed, engine in (("drake", 1, "drake"), ("mujoco", 2, "mujoco")):
        write_fake_dataset(tmp_path / name, spec(name, seed, engine))
    config = load_training_config("fixed", overrides=["epochs=2"])
    with pytest.raises(ValueError, match=r"collected in mujoco, and this model is trained on drake data only") as refused:
        train(tmp_path / "mujoco", tmp_path / "m", config, ensemble=1, progress=False, log=None)
    assert "\n" not in str(refused.value)
    mujoco_only = load_training_config("fixed", overrides=["epochs=2", "engines=[mujoco]"])
    train(tmp_path / "mujoco", tmp_path / "m", mujoco_only, ensemble=1, progress=False, log=None)
    assert load_model(tmp_path / "m").card.dataset.source_info["scenario"]["simulation"]["engine"] == "mujoco"
    both = load_training_config("fixed", overrides=["epochs=2", "engines=[drake,mujoco]"])
    report = train([tmp_path / "drake", tmp_path / "mujoco"], tmp_path / "dm", both, ensemble=1, progress=False, log=None)
    assert report.train.n + report.validation.n == sum(load_dataset(tmp_path / name).info.counts.ok for name in ("drake", "mujoco"))
