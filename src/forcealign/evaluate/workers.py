"""Worker processes: each builds one fastening simulator and one predictor, once, and runs trials.

A predictor factory (``fasten.predictors.PREDICTORS``) travels to spawned workers by
pickling, so it is a small picklable object (a model folder's path, not the loaded model).
"""

from __future__ import annotations

import time
from collections.abc import Generator, Iterable
from concurrent.futures.process import BrokenProcessPool

from forcealign.control.record import describe_failure
from forcealign.evaluate.errors import EvaluationError
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.predictors import PredictorFactory
from forcealign.fasten.records import NAN3, FasteningTrial, TrialResult
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.parallel import imap_unordered
from forcealign.scenario import ScenarioConfig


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
        true_pose=NAN3 if trial.true_pose is None else trial.true_pose.as_tuple(),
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
) -> Generator[dict, None, None]:
    """Yield each trial's ``TrialResult.to_dict()``, in completion order."""
    try:
        yield from imap_unordered(_run, trials, workers, _init_worker, (scenario, config, factory))
    except BrokenProcessPool as exc:
        raise EvaluationError(
            "a worker process died (a crash inside the simulator or predictor, or out of memory); the "
            "finished trials are saved: rerun the same command to resume"
        ) from exc
