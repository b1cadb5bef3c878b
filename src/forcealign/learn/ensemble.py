"""The trained model at inference time: K members, numpy, stacked.

Members' layers are stacked so that one call runs all of them with a handful
of numpy operations (the first layer as a single matrix product), which keeps
a single-sample prediction in the tens of microseconds: torch's per-call
dispatch would cost more than the arithmetic.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from forcealign.learn.card import ModelCard
from forcealign.learn.features import InputEncoder
from forcealign.learn.loss import axis_weights
from forcealign.learn.normalise import Normaliser
from forcealign.learn.ood import WHITENER


def _gelu(x: np.ndarray) -> np.ndarray:
    """torch's exact GELU. scipy.special loads only for a network that uses it (half a second)."""
    from scipy.special import erf

    return 0.5 * x * (1.0 + erf(x / np.sqrt(2.0)))


ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "tanh": np.tanh,
    "relu": lambda x: np.maximum(x, 0.0),
    "gelu": _gelu,
}


def tensor_name(member: int, layer: int, kind: str) -> str:
    return f"member{member}.layers.{layer}.{kind}"


class Prediction(NamedTuple):
    """Ensemble-mean misalignment (m, m, rad) and the members' spread (see ``ood``).

    Floats for one sample, (N,) arrays for a batch.
    """

    dx: Any
    dy: Any
    dtheta: Any
    spread: Any


@dataclass(frozen=True)
class Estimate:
    """Everything the model says about one sample (shapes (3,), ()) or a batch ((N, 3), (N,))."""

    mean: np.ndarray  # (dx, dy, dtheta), m and rad
    std: np.ndarray  # per-axis standard deviation across members
    spread: np.ndarray
    mahalanobis: np.ndarray
    ood: np.ndarray  # bool


class MisalignmentModel:
    """Predicts (dx, dy, dtheta) from named feature arrays; build it with
    :func:`forcealign.learn.train.train` or :func:`forcealign.learn.io.load_model`."""

    def __init__(self, card: ModelCard, tensors: Mapping[str, np.ndarray]):
        self.card = card
        self.tensors = dict(tensors)
        config = card.config
        self.encoder = InputEncoder.from_dict(card.encoder)
        self._inputs = Normaliser.from_dict(card.input_normaliser)
        self._targets = Normaliser.from_dict(card.target_normaliser)
        self._activation = ACTIVATIONS[config.network.activation]
        self._axis_weights = axis_weights(config.loss.radius)
        members, n_layers = config.ensemble, config.network.hidden_layers + 1
        # float32, as trained: it is also three times faster than float64 for these matrix-vector products.
        self._weights = [
            np.ascontiguousarray(
                np.stack([np.asarray(tensors[tensor_name(k, i, "weight")], np.float32).T for k in range(members)])
            )
            for i in range(n_layers)
        ]
        self._biases = [
            np.stack([np.asarray(tensors[tensor_name(k, i, "bias")], np.float32) for k in range(members)])[:, None, :]
            for i in range(n_layers)
        ]
        # First layer of every member as one (inputs, members * width) product.
        self._first_weight = np.ascontiguousarray(np.concatenate(list(self._weights[0]), axis=1))
        self._first_bias = self._biases[0][:, 0, :].reshape(-1)
        self._whitener = np.asarray(tensors[WHITENER], np.float64)
        ood = card.ood
        self._thresholds = [
            (kind, value)
            for kind, value in (("spread", ood.spread_threshold), ("mahalanobis", ood.mahalanobis_threshold))
            if kind in ood.detectors and value is not None
        ]

    @property
    def members(self) -> int:
        return self.card.config.ensemble

    def check_features(self, features: Mapping[str, Any]) -> None:
        """Raise :class:`SchemaMismatchError` naming each input that is missing or the wrong width."""
        self.encoder.check(features)

    def predict(self, features: Mapping[str, Any]) -> Prediction:
        """(dx, dy, dtheta, spread) for one sample (1-D arrays) or a batch ((N, width) arrays)."""
        estimate = self.estimate(features)
        mean = estimate.mean
        if mean.ndim == 1:
            return Prediction(float(mean[0]), float(mean[1]), float(mean[2]), float(estimate.spread))
        return Prediction(mean[:, 0], mean[:, 1], mean[:, 2], estimate.spread)

    def estimate(self, features: Mapping[str, Any]) -> Estimate:
        encoded = self.encoder.encode(features)
        single = encoded.ndim == 1
        z = self._inputs.apply(encoded.reshape(-1, encoded.shape[-1]))
        outputs = self._forward(z)  # (members, N, 3), standardised
        # Written out rather than np.mean/np.std: a third of the single-sample cost otherwise.
        centre = outputs.sum(axis=0) / len(outputs)
        deviation = outputs - centre
        mean = self._targets.invert(centre)
        std = np.sqrt((deviation * deviation).sum(axis=0) / len(outputs)) * self._targets.std
        spread = np.sqrt(std**2 @ self._axis_weights)
        whitened = z @ self._whitener
        mahalanobis = np.sqrt((whitened * whitened).sum(axis=-1))
        scores = {"spread": spread, "mahalanobis": mahalanobis}
        ood = np.zeros(len(z), dtype=bool)
        for kind, value in self._thresholds:
            ood |= scores[kind] > value
        if single:
            return Estimate(mean[0], std[0], spread[0], mahalanobis[0], ood[0])
        return Estimate(mean, std, spread, mahalanobis, ood)

    def members_predict(self, features: Mapping[str, Any]) -> np.ndarray:
        """Each member's (N, 3) prediction in m and rad, stacked (members, N, 3)."""
        encoded = self.encoder.encode(features)
        z = self._inputs.apply(encoded.reshape(-1, encoded.shape[-1]))
        return self._targets.invert(self._forward(z))

    def _forward(self, z: np.ndarray) -> np.ndarray:
        """Normalised inputs (N, D) -> standardised outputs (members, N, 3), float64."""
        members = self.members
        h = self._activation(z.astype(np.float32) @ self._first_weight + self._first_bias)
        h = h.reshape(len(z), members, -1).transpose(1, 0, 2)
        for weight, bias in zip(self._weights[1:-1], self._biases[1:-1]):
            h = self._activation(h @ weight + bias)
        return (h @ self._weights[-1] + self._biases[-1]).astype(np.float64)
