"""The paper's configuration is the default; every choice is a validated field."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from forcealign.learn.config import TrainingConfig, load_training_config
from forcealign.learn.fit import Split, deterministic_torch, fit_network, misalignment_loss
from forcealign.learn.loss import baseline_loss, misalignment_loss_np
from forcealign.learn.model import MisalignmentMLP


def test_defaults_are_the_papers_network():
    config = TrainingConfig()
    assert config.network.width == 200 and config.network.hidden_layers == 2
    assert config.network.activation == "tanh"
    assert config.features.inputs == ("wrench", "q", "tip_position", "tip_quaternion")
    assert config.loss.radius == pytest.approx(0.0143 / 2)
    assert config.loss.l2 > 0.0


def test_presets_set_the_papers_epochs():
    assert load_training_config("fixed").epochs == 200
    assert load_training_config("unfixed").epochs == 1000
    with pytest.raises(ValueError, match="unknown training preset 'nope'"):
        load_training_config("nope")


def test_overrides_are_validated():
    config = load_training_config("fixed", overrides=["network.width=64", "features.orientation_encoding=yaw"])
    assert config.network.width == 64 and config.features.orientation_encoding == "yaw" and config.epochs == 200
    with pytest.raises(ValidationError, match="Extra inputs are not permitted"):
        load_training_config(overrides=["network.widht=64"])
    with pytest.raises(ValidationError, match="unknown input feature"):
        load_training_config(overrides=["features.inputs=[wrench, torque]"])
    with pytest.raises(ValidationError, match="a target and cannot be an input"):
        load_training_config(overrides=["features.inputs=[wrench, misalignment]"])
    with pytest.raises(ValueError, match="must look like section.field=value"):
        load_training_config(overrides=["epochs"])


def test_config_is_frozen():
    with pytest.raises(ValidationError):
        TrainingConfig().epochs = 5


def test_mlp_has_three_linear_layers_with_xavier_weights_and_zero_biases():
    torch.manual_seed(0)
    network = MisalignmentMLP(TrainingConfig().network, n_inputs=20)
    shapes = [tuple(layer.weight.shape) for layer in network.layers]
    assert shapes == [(200, 20), (200, 200), (3, 200)]
    assert isinstance(network.activation, torch.nn.Tanh)
    for layer in network.layers:
        out, inp = layer.weight.shape
        assert layer.weight.abs().max() <= math.sqrt(6.0 / (inp + out))  # xavier_uniform_ bound
        assert torch.all(layer.bias == 0)


def test_loss_is_equation_3():
    rng = np.random.default_rng(0)
    prediction, target = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    r = 0.00715
    expected = sum(np.mean((prediction[:, j] - target[:, j]) ** 2) * w for j, w in enumerate([1.0, 1.0, r]))
    assert misalignment_loss_np(prediction, target, r) == pytest.approx(expected)
    weights = torch.tensor([1.0, 1.0, r], dtype=torch.float64)
    torch_loss = misalignment_loss(torch.as_tensor(prediction), torch.as_tensor(target), weights)
    assert torch_loss.item() == pytest.approx(expected)
    mean_prediction = np.broadcast_to(target.mean(axis=0), target.shape)
    assert baseline_loss(target, r) == pytest.approx(misalignment_loss_np(mean_prediction, target, r))


def test_l2_term_shrinks_the_weights():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=(64, 4)), rng.normal(scale=1e-3, size=(64, 3))
    split = Split(x[:48], y[:48], x[48:], y[48:], y[:48].mean(axis=0), y[:48].std(axis=0))

    def squared_weights(l2: float) -> float:
        overrides = ["epochs=30", "network.width=16", "optimiser.batch_size=4", "optimiser.lr=0.01", f"loss.l2={l2}"]
        config = load_training_config(overrides=overrides)
        with deterministic_torch(1):
            network, _ = fit_network(split, config, seed=0)
        return sum(float(layer.weight.detach().square().sum()) for layer in network.layers)

    assert squared_weights(0.1) < 0.5 * squared_weights(0.0)
