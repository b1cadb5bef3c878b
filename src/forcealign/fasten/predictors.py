"""What the fastening loop asks after each failed attempt: how far, and which way, it missed.

Anything with ``estimate(features) -> forcealign.learn.Estimate`` serves: a trained
:class:`forcealign.learn.MisalignmentModel`, the two scan models of scan and turn
(:class:`CoarseToFine`), or the two references that check the loop itself without
learning. ``features`` holds one attempt's settled ``wrench``, ``q``,
``tip_position``, ``tip_quaternion`` and the controller's own ``estimated_pose``
(scan and turn: its ``scan`` and ``prior_radius``).

Evaluation workers build their predictor from a *factory* (:data:`PREDICTORS`): a
small picklable object that names what its predictions depend on (``fingerprint``),
so a resumed evaluation can refuse a different one.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from forcealign.learn.card import CARD_FILE
from forcealign.learn.ensemble import Estimate, MisalignmentModel
from forcealign.learn.features import Target
from forcealign.learn.io import load_model
from forcealign.scenario import PlanarPose

PredictorName = Literal["model", "scan-models", "oracle", "zero"]


class Predictor(Protocol):
    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate: ...


class PredictorFactory(Protocol):
    """Picklable; called once in each worker."""

    def fingerprint(self) -> dict[str, Any]: ...

    def __call__(self) -> Predictor: ...


def _certain(mean: np.ndarray) -> Estimate:
    return Estimate(mean=mean, std=np.zeros(3), spread=np.asarray(0.0), mahalanobis=np.asarray(0.0), ood=np.asarray(False))


# The oracle's error stream, apart from every other seeded stream. A trial's answers are
# drawn from a stream of the trial itself (its number, true pose and estimate, which depend
# only on the evaluation's seed and the number), so a rerun or a resume gives the same
# answers and another seed other ones.
_ORACLE_STREAM = 0x0AC1E


def _trial_stream(trial_id: int, true_pose: PlanarPose, estimate: PlanarPose) -> np.random.Generator:
    words = np.frombuffer(np.array([*true_pose.as_tuple(), *estimate.as_tuple()]).tobytes(), dtype=np.uint32)
    return np.random.default_rng([_ORACLE_STREAM, trial_id, *words.tolist()])


def _check_error(error: tuple[float, float]) -> None:
    if not all(math.isfinite(spread) and spread >= 0.0 for spread in error):
        raise ValueError(f"oracle error {error}: each spread must be a finite number of metres >= 0")


class OraclePredictor:
    """Returns the true misalignment, in W or (``target="misalignment_E"``) in the
    estimate's frame. A test device: the controller itself never receives the true pose.
    It is told it at construction or, built without one (``per_trial``), by
    :meth:`start_trial`, which the simulation calls for every trial as it stands the screw.

    ``error`` (m) makes it a model of a given accuracy: the standard deviation per axis
    of a Gaussian error added to the x-y answer, the first for answers asked with no
    prior (a trial's first scan, or the first after a miss: the coarse scan model's
    regime; every answer of the paper's loop, which gives none) and the second for
    answers asked within a prior radius (after a re-alignment: the fine model's). So an
    evaluation measures what a scan model of that accuracy would buy, with no model."""

    def __init__(self, true_pose: PlanarPose | None = None, target: Target = "misalignment", error: tuple[float, float] = (0.0, 0.0)):
        _check_error(error)
        self._true = None if true_pose is None else np.array(true_pose.as_tuple())
        self.per_trial = true_pose is None
        self.target = target
        self._error = error
        self._rng: np.random.Generator | None = None

    def start_trial(self, trial_id: int, true_pose: PlanarPose, estimate: PlanarPose) -> None:
        """Trial ``trial_id`` begins: its truth (if this oracle is told each trial's), and its answers' errors from its own stream."""
        if self.per_trial:
            self._true = np.array(true_pose.as_tuple())
        self._rng = _trial_stream(trial_id, true_pose, estimate)

    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate:
        if self._true is None:
            raise RuntimeError("the oracle has not been told the true pose: start_trial() first")
        estimate = np.asarray(features["estimated_pose"], dtype=float)
        error = estimate - self._true
        if self.target == "misalignment_E":
            c, s = np.cos(estimate[2]), np.sin(estimate[2])
            error = np.array([c * error[0] + s * error[1], -s * error[0] + c * error[1], error[2]])
        if self._error != (0.0, 0.0):
            if self._rng is None:
                raise RuntimeError("an oracle with an error draws it per trial: start_trial() first")
            near = bool(np.isfinite(features.get("prior_radius", np.inf)))
            error[:2] += self._rng.normal(0.0, self._error[int(near)], 2)
        return _certain(error)


class ZeroPredictor:
    """Always says 'no misalignment': success then rests on the clearance alone."""

    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate:
        return _certain(np.zeros(3))


class CoarseToFine:
    """Two scan models (target misalignment_E): the coarse one, trained over the whole
    noise range, and the fine one, trained within ``fine_range`` of the head.

    Neither model can tell from a scan alone which regime it is in: near the head the
    coarse model is poor (few of its samples are there), and far from it the fine one
    extrapolates without its out-of-distribution flag noticing. What decides is what
    the controller knows before it scans, ``features["prior_radius"]``: how far off it
    can be (the noise range on the first descent; after a re-alignment by a
    prediction, the fine range). The fine model then answers unless it flags its input
    or places the head outside its range."""

    target = "misalignment_E"

    def __init__(self, coarse, fine, fine_range: float):
        for name, model in (("coarse", coarse), ("fine", fine)):
            target = None if model is None else model.card.target.name
            if target not in (None, self.target):
                raise ValueError(f"the {name} scan model predicts {target!r}; the scan-and-turn strategy needs {self.target!r}")
        self.coarse, self.fine, self.fine_range = coarse, fine, fine_range

    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate:
        if self.fine is None:
            return self.coarse.estimate(features)
        if float(features.get("prior_radius", np.inf)) <= self.fine_range:
            # The head must be near: the fine model answers, flagged or not. The coarse
            # one is worse there than a flagged fine answer: near the head its error reaches 10 mm.
            return self.fine.estimate(features)
        # Nothing known: the coarse model decides the regime; near the head its error
        # stays below twice the fine range on the held-out scans.
        coarse = self.coarse.estimate(features)
        if self._radius(coarse) <= 2.0 * self.fine_range:
            fine = self.fine.estimate(features)
            if self._radius(fine) <= self.fine_range and not bool(fine.ood):
                return fine
        return coarse

    @staticmethod
    def _radius(said: Estimate) -> float:
        return float(np.hypot(*np.asarray(said.mean)[:2]))


def learned_predictor(model_dir: str) -> MisalignmentModel:
    """A trained model folder (``forcealign train --out``), schema-checked on load."""
    return load_model(model_dir)


def _card_sha256(folder: str) -> str:
    # The card records the weights' sha256, so its bytes pin the whole model; the path may move.
    return hashlib.sha256((Path(folder) / CARD_FILE).read_bytes()).hexdigest()


@dataclass(frozen=True)
class ModelPredictor:
    """A trained model folder (``forcealign train --out``), loaded in the worker."""

    model_dir: str

    def fingerprint(self) -> dict[str, Any]:
        return {"kind": "model", "card_sha256": _card_sha256(self.model_dir)}

    def __call__(self) -> Predictor:
        return learned_predictor(self.model_dir)


@dataclass(frozen=True)
class ScanModels:
    """The scan-and-turn strategy's models: coarse (whole noise range) and optionally
    fine (near the head), loaded in the worker."""

    coarse_dir: str
    fine_dir: str | None = None
    fine_range: float = 0.003

    def fingerprint(self) -> dict[str, Any]:
        return {
            "kind": "scan_models",
            "coarse_card_sha256": _card_sha256(self.coarse_dir),
            "fine_card_sha256": None if self.fine_dir is None else _card_sha256(self.fine_dir),
            "fine_range": self.fine_range,
        }

    def __call__(self) -> Predictor:
        fine = None if self.fine_dir is None else learned_predictor(self.fine_dir)
        return CoarseToFine(learned_predictor(self.coarse_dir), fine, self.fine_range)


@dataclass(frozen=True)
class Oracle:
    """The oracle (a test device: the controller never has the true pose): of one screw
    pose, or with ``true_pose`` None told each trial's by the simulation; ``error`` as
    :class:`OraclePredictor`'s."""

    true_pose: tuple[float, float, float] | None = None
    target: Target = "misalignment"
    error: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        _check_error(self.error)  # refused where the factory is made, not in a worker

    def fingerprint(self) -> dict[str, Any]:
        return {
            "kind": "oracle",
            "true_pose": None if self.true_pose is None else list(self.true_pose),
            "target": self.target,
            "error": list(self.error),
        }

    def __call__(self) -> Predictor:
        pose = None if self.true_pose is None else PlanarPose(x=self.true_pose[0], y=self.true_pose[1], theta=self.true_pose[2])
        return OraclePredictor(pose, self.target, self.error)


@dataclass(frozen=True)
class Zero:
    def fingerprint(self) -> dict[str, Any]:
        return {"kind": "zero"}

    def __call__(self) -> Predictor:
        return ZeroPredictor()


PREDICTORS: dict[PredictorName, type] = {"model": ModelPredictor, "scan-models": ScanModels, "oracle": Oracle, "zero": Zero}
