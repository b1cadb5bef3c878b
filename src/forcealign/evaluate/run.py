"""Evaluate a predictor on a fastening task (paper III-C, Table III): parallel, resumable, deterministic."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from pydantic import ValidationError

from forcealign.evaluate.errors import EvaluationError
from forcealign.evaluate.folder import EvaluationFolder, new_manifest, read_results
from forcealign.evaluate.summary import EvaluationSummary
from forcealign.evaluate.workers import run_pool
from forcealign.fasten import registry
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.predictors import PredictorFactory
from forcealign.fasten.records import FAILURE_CAUSES
from forcealign.fasten.tasks import TaskSpec, load_task, make_trials
from forcealign.learn import LearnError
from forcealign.progress import progress_bar
from forcealign.provenance import recorded_summary
from forcealign.scenario import ScenarioConfig

SUMMARY_JSON, SUMMARY_MD = "summary.json", "summary.md"


def evaluate(
    model: str | Path | PredictorFactory,
    task: TaskSpec | str,
    out_dir: str | Path,
    trials: int = 200,
    workers: int = 2,
    seed: int = 0,
    scenario: ScenarioConfig | None = None,
    fastening: FasteningConfig | None = None,
    progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> EvaluationSummary:
    """Run trials 0 .. ``trials`` - 1 of ``task`` (or resume them) and write ``summary.json`` / ``summary.md``.

    ``model`` is a trained model folder or a picklable :class:`PredictorFactory`.
    ``scenario`` defaults to the one the model's training data was collected in, so
    the fastening probes feel the contact the model learned. Trial i depends only
    on (``seed``, i): the summary is the same for any ``workers``, and a rerun into
    the same ``out_dir`` simulates only the trials not yet journalled. More trials
    than a previous run extend it; fewer summarise the first ``trials``.
    """
    if trials < 1:
        raise EvaluationError(f"trials = {trials} must be >= 1")
    if workers < 1:
        raise EvaluationError(f"workers = {workers} must be >= 1")
    spec = load_task(task) if isinstance(task, str) else task
    if isinstance(model, (str, Path)):
        # The paper's method with this model, as registry.method decides it (in its training
        # scenario). The model is loaded here once as well, so a bad folder is one clear error,
        # not a dead worker pool.
        try:
            chosen = registry.method("paper", model)
        except LearnError as exc:
            raise EvaluationError(str(exc)) from exc
        factory, trained_in = chosen.predictor, chosen.scenario
    else:
        factory, trained_in = model, ScenarioConfig()
    scenario = scenario or trained_in
    fastening = fastening or FasteningConfig()
    fastening.strategy.check(scenario)  # here, not in each worker: one clear error, nothing written
    predictor = factory.fingerprint()
    manifest = new_manifest(
        spec.trial_fields(), seed, predictor, scenario.model_dump(mode="json"), fastening.model_dump(mode="json")
    )
    folder = EvaluationFolder.open(Path(out_dir), manifest, trials)
    try:
        todo = [t for t in make_trials(spec, trials, seed, scenario) if t.trial_id not in folder.done]
        if log is not None and len(todo) < trials:
            log(f"{out_dir}: {trials - len(todo)} of {trials} trials already finished, running {len(todo)}")
        bar = progress_bar(total=trials, initial=trials - len(todo), unit="trial", desc=f"evaluate {spec.name}",
                           enabled=progress)
        if todo:
            rows = run_pool(todo, min(workers, len(todo)), scenario, fastening, factory)
            try:
                for row in rows:
                    result = folder.add(row)
                    bar.update(1)
                    bar.set_postfix(success=result.success, refresh=False)
            finally:
                rows.close()  # stop the workers before anything else touches the folder
        bar.close()
        summary = EvaluationSummary.of(spec, seed, [folder.done[i] for i in range(trials)], predictor)
        folder.write(SUMMARY_JSON, summary.model_dump_json(indent=2) + "\n")
        folder.write(SUMMARY_MD, summary.to_markdown())
    finally:
        folder.close()
    return summary


def summarise_first(out_dir: str | Path, task: TaskSpec | str, trials: int) -> EvaluationSummary:
    """The Table III row of an evaluation's first ``trials`` trials (all finished), read only:
    the folder's own summary is left as it is."""
    spec = load_task(task) if isinstance(task, str) else task
    summary = read_summary(out_dir)
    results = read_results(out_dir)
    missing = [i for i in range(trials) if i not in results]
    if missing:
        raise EvaluationError(f"{out_dir}: holds {len(results)} trials, not the first {trials} (trial {missing[0]} is missing)")
    return EvaluationSummary.of(spec, summary.seed, [results[i] for i in range(trials)], summary.predictor)


def read_summary(out_dir: str | Path) -> EvaluationSummary:
    path = Path(out_dir) / SUMMARY_JSON
    try:
        return EvaluationSummary.model_validate(recorded_summary(json.loads(path.read_text()), FAILURE_CAUSES))
    except (OSError, json.JSONDecodeError, ValidationError) as exc:
        raise EvaluationError(f"{path}: no readable evaluation summary ({exc})") from exc
