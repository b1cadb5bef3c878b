"""Worker processes: each builds one fastening simulator and one predictor, once, and runs trials.

A predictor factory travels to spawned workers by pickling, so it must be a small
picklable object (a model folder's path, not the loaded model), and it names what
its predictions depend on (``fingerprint``) so a resume can refuse a different one.
"""

from __future__ import annotations

import hashlib
import time
from collections.abc import Iterable, Iterator, Mapping
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from forcealign.evaluate.errors import EvaluationError
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.episode import FasteningSimulator
from forcealign.fasten.predictors import CoarseToFine, learned_predictor
from forcealign.fasten.records import FasteningTrial, TrialResult
from forcealign.learn import Estimate
from forcealign.learn.card import CARD_FILE
from forcealign.parallel import imap_unordered
from forcealign.scenario import ScenarioConfig
from forcealign.sim.episode import describe_failure


class Predictor(Protocol):
    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate: ...


class PredictorFactory(Protocol):
    """Picklable; called once in each worker."""

    def fingerprint(self) -> dict[str, Any]: ...

    def __call__(self) -> Predictor: ...


@dataclass(frozen=True)
class ModelPredictor:
    """A trained model folder (``forcealign train --out``), loaded in the worker."""

    model_dir: str

    def fingerprint(self) -> dict[str, Any]:
        # The card records the weights' sha256, so its bytes pin the whole model; the path may move.
        card = (Path(self.model_dir) / CARD_FILE).read_bytes()
        return {"kind": "model", "card_sha256": hashlib.sha256(card).hexdigest()}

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
        digest = lambda folder: hashlib.sha256((Path(folder) / CARD_FILE).read_bytes()).hexdigest()  # noqa: E731
        return {
            "kind": "scan_models",
            "coarse_card_sha256": digest(self.coarse_dir),
            "fine_card_sha256": None if self.fine_dir is None else digest(self.fine_dir),
            "fine_range": self.fine_range,
        }

    def __call__(self) -> Predictor:
        fine = None if self.fine_dir is None else learned_predictor(self.fine_dir)
        return CoarseToFine(learned_predictor(self.coarse_dir), fine, self.fine_range)


def failed_result(trial: FasteningTrial, exc: BaseException, compute_time: float) -> TrialResult:
    """A trial whose run raised (a solver crash, a broken predictor): recorded, never fatal."""
    estimate = trial.estimate.as_tuple()
    return TrialResult(
        trial_id=trial.trial_id,
        status="failed",
        error=describe_failure(exc),
        success=False,
        attempts=0,
        peak_force=float("nan"),
        failure_cause="simulation_failure",
        ood_attempts=0,
        true_pose=trial.true_pose.as_tuple(),
        initial_estimate=estimate,
        final_estimate=estimate,
        compute_time=compute_time,
    )


def run_trial(simulator: FasteningSimulator, trial: FasteningTrial) -> TrialResult:
    start = time.perf_counter()
    try:
        return simulator.run(trial)
    except Exception as exc:  # noqa: BLE001 - one broken trial must not stop the evaluation
        return failed_result(trial, exc, time.perf_counter() - start)


_simulator: FasteningSimulator | None = None


def _init_worker(scenario: ScenarioConfig, config: FasteningConfig, factory: PredictorFactory) -> None:
    global _simulator
    _simulator = FasteningSimulator(scenario, config, factory())


def _run(trial: FasteningTrial) -> dict:
    assert _simulator is not None, "worker initializer did not run"
    return run_trial(_simulator, trial).to_dict()


def run_pool(
    trials: Iterable[FasteningTrial],
    workers: int,
    scenario: ScenarioConfig,
    config: FasteningConfig,
    factory: PredictorFactory,
) -> Iterator[dict]:
    """Yield each trial's ``TrialResult.to_dict()``, in completion order."""
    try:
        yield from imap_unordered(_run, trials, workers, _init_worker, (scenario, config, factory))
    except BrokenProcessPool as exc:
        raise EvaluationError(
            "a worker process died (a crash inside the simulator or predictor, or out of memory); the "
            "finished trials are saved: rerun the same command to resume"
        ) from exc