"""Evaluation with the real FasteningSimulator (cheap episodes): resume after SIGKILL,
worker-count independence, recorded failures, refused resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from forcealign.evaluate import EvaluationMismatchError, evaluate, read_results, read_summary
from forcealign.evaluate.folder import JOURNAL_FILE
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.tasks import make_trials
from test_evaluate_helpers import CHEAP, NEAR, NOMINAL_X, SHORT, RaisingFactory, ZeroFactory

TRIALS = 8


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """NEAR, uninterrupted, on one worker: what every other run must reproduce."""
    folder = tmp_path_factory.mktemp("reference") / "eval"
    summary = evaluate(ZeroFactory(), NEAR, folder, trials=TRIALS, workers=1, scenario=CHEAP, fastening=SHORT,
                       progress=False)
    return folder, summary


def test_reference_has_both_outcomes_and_its_files(reference):
    folder, summary = reference
    assert summary.trials == TRIALS and 0 < summary.successes < TRIALS
    assert summary.failure_causes["simulation_failure"] == 0
    assert summary.max_peak_force is not None and summary.max_peak_force < 40.0
    assert read_summary(folder) == summary
    assert "| near |" in (folder / "summary.md").read_text()
    results = read_results(folder)
    assert sorted(results) == list(range(TRIALS))
    assert all(r.attempts == SHORT.max_attempts for r in results.values() if not r.success)


def _journal_lines(folder) -> int:
    path = folder / JOURNAL_FILE
    return path.read_text().count("\n") if path.exists() else 0


def test_sigkill_then_resume_gives_the_uninterrupted_summary(reference, tmp_path):
    folder = tmp_path / "eval"
    script = (
        "from test_evaluate_helpers import CHEAP, NEAR, SHORT, ZeroFactory\n"
        "from forcealign.evaluate import evaluate\n"
        "if __name__ == '__main__':\n"
        f"    evaluate(ZeroFactory(), NEAR, {str(folder)!r}, trials={TRIALS}, workers=2, scenario=CHEAP,\n"
        "             fastening=SHORT, progress=False)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")])}
    # A session of its own, so that killing its group takes the spawned workers too.
    run = subprocess.Popen([sys.executable, "-c", script], start_new_session=True, env=env)
    try:
        deadline = time.monotonic() + 120
        while _journal_lines(folder) < 2:
            assert run.poll() is None, "the evaluation ended before it could be killed"
            assert time.monotonic() < deadline, "no trial finished in time"
            time.sleep(0.02)
    finally:
        os.killpg(run.pid, signal.SIGKILL)
        run.wait()
    assert run.returncode == -signal.SIGKILL
    finished = len(read_results(folder))
    assert 2 <= finished < TRIALS and not (folder / "summary.json").exists()

    resumed = evaluate(ZeroFactory(), NEAR, folder, trials=TRIALS, workers=2, scenario=CHEAP, fastening=SHORT,
                       progress=False)
    assert resumed == reference[1]
    assert _journal_lines(folder) == TRIALS  # the finished trials were not run again
    assert json.loads((folder / "summary.json").read_text()) == json.loads((reference[0] / "summary.json").read_text())


def test_a_folder_of_another_evaluation_is_refused(reference, tmp_path):
    folder, _ = reference
    with pytest.raises(EvaluationMismatchError, match=r"seed: 0 in the folder, 1 now"):
        evaluate(ZeroFactory(), NEAR, folder, trials=TRIALS, seed=1, scenario=CHEAP, fastening=SHORT, progress=False)
    with pytest.raises(EvaluationMismatchError, match="predictor.kind"):
        evaluate(RaisingFactory(), NEAR, folder, trials=TRIALS, scenario=CHEAP, fastening=SHORT, progress=False)


def test_a_finished_evaluation_reads_under_changed_code_but_does_not_extend(tmp_path):
    folder = tmp_path / "eval"
    first = evaluate(ZeroFactory(), "fixed", folder, trials=2, workers=1, scenario=CHEAP, fastening=SHORT, progress=False)
    manifest = json.loads((folder / "evaluation.json").read_text())
    manifest["code"]["trial_code"] = "0" * 64
    (folder / "evaluation.json").write_text(json.dumps(manifest))
    again = evaluate(ZeroFactory(), "fixed", folder, trials=2, workers=1, scenario=CHEAP, fastening=SHORT, progress=False)
    assert again == first
    with pytest.raises(EvaluationMismatchError, match="code.trial_code"):
        evaluate(ZeroFactory(), "fixed", folder, trials=3, workers=1, scenario=CHEAP, fastening=SHORT, progress=False)


def test_a_simulation_failure_is_recorded_and_the_evaluation_completes(tmp_path):
    trials = make_trials(NEAR, 4, seed=0, scenario=CHEAP)
    doomed = {t.trial_id for t in trials if t.estimate.x > NOMINAL_X}
    assert 0 < len(doomed) < 4
    summary = evaluate(RaisingFactory(), NEAR, tmp_path / "eval", trials=4, workers=1, scenario=CHEAP,
                       fastening=SHORT, progress=False)
    results = read_results(tmp_path / "eval")
    failed = {i for i, r in results.items() if r.failure_cause == "simulation_failure"}
    # A doomed trial that engages at once never asks the predictor; every other doomed trial fails.
    assert failed == {i for i in doomed if not results[i].success}
    assert failed and all(results[i].status == "failed" for i in failed)
    assert all("injected solver failure" in results[i].error and "\n" not in results[i].error for i in failed)
    assert summary.failure_causes["simulation_failure"] == len(failed) and summary.trials == 4


def test_a_force_limit_abort_is_recorded_with_its_cause(tmp_path):
    # A limit below the probe's settled push (about 10 N): every descent is stopped.
    strict = FasteningConfig(max_attempts=2, force_limit=2.0)
    summary = evaluate(ZeroFactory(), "fixed", tmp_path / "eval", trials=2, workers=1, scenario=CHEAP,
                       fastening=strict, progress=False)
    assert summary.failure_causes["force_limit"] == 2 and summary.successes == 0
    for result in read_results(tmp_path / "eval").values():
        assert result.status == "ok" and all(a.aborted for a in result.attempt_log) and result.attempts == 2


def test_a_bad_model_folder_or_a_foreign_folder_is_one_clear_error(tmp_path):
    from forcealign.evaluate import EvaluationError

    with pytest.raises(EvaluationError, match="no card.json"):
        evaluate(tmp_path / "no-model", "fixed", tmp_path / "eval", trials=1, progress=False)
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(EvaluationError, match="not empty and has no evaluation.json"):
        evaluate(ZeroFactory(), "fixed", tmp_path / "busy", trials=1, scenario=CHEAP, progress=False)


def test_a_strategy_that_cannot_run_in_the_scenario_is_refused_before_anything_is_written(tmp_path):
    from forcealign.fasten.config import ScanTurnConfig
    from forcealign.scenario import load_scenario

    close = ScanTurnConfig(touch_off_offsets=((0.0, 0.04), (0.0, 0.02)))
    with pytest.raises(ValueError, match=r"20\.0 mm apart"):
        evaluate(ZeroFactory(), "xyt", tmp_path / "eval", trials=2, workers=2, scenario=load_scenario("scan"),
                 fastening=FasteningConfig(strategy=close), progress=False)
    assert not (tmp_path / "eval").exists() or not any((tmp_path / "eval").iterdir())
