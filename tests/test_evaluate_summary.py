"""Table III statistics and the summary, on hand-made trial results (no simulation)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from forcealign.evaluate import EvaluationSummary, bootstrap_mean_interval, table_iii, wilson_interval
from forcealign.evaluate.codec import trial_from_dict
from forcealign.fasten.records import AttemptRecord, TrialResult
from forcealign.fasten.tasks import load_task


@pytest.mark.parametrize(
    ("successes", "trials", "expected"),
    [  # Newcombe (1998), Stat. Med. 17:857, Table I, method 3 (Wilson score, no continuity correction)
        (81, 263, (0.2553, 0.3662)),
        (15, 148, (0.0624, 0.1605)),
        (0, 20, (0.0, 0.1611)),
        (1, 29, (0.0061, 0.1718)),
    ],
)
def test_wilson_interval_matches_published_values(successes, trials, expected):
    assert wilson_interval(successes, trials) == pytest.approx(expected, abs=5e-5)


def test_wilson_interval_edges_and_errors():
    low, high = wilson_interval(200, 200)
    assert high == 1.0 and low == pytest.approx(1 - 0.018846, abs=1e-5)  # mirror of 0/200
    assert wilson_interval(195, 200)[0] < 0.975 < wilson_interval(195, 200)[1]
    for bad in ((1, 0), (-1, 10), (11, 10)):
        with pytest.raises(ValueError):
            wilson_interval(*bad)


def test_bootstrap_interval_is_deterministic_and_brackets_the_mean():
    values = [1, 1, 1, 2, 2, 3, 5, 1, 1, 2]
    first = bootstrap_mean_interval(values)
    assert first == bootstrap_mean_interval(values)
    assert first[0] < np.mean(values) < first[1]
    assert bootstrap_mean_interval([1, 1, 1]) == (1.0, 1.0)
    assert bootstrap_mean_interval([]) is None


def _result(trial_id, success, attempts, cause="", peak=12.0, ood=0, status="ok"):
    return TrialResult(
        trial_id=trial_id, status=status, error="", success=success, attempts=attempts, peak_force=peak,
        failure_cause=cause, ood_attempts=ood, true_pose=(0.55, 0.0, 0.0), initial_estimate=(0.56, 0.0, 0.1),
        final_estimate=(0.55, 0.0, 0.0),
        attempt_log=[AttemptRecord(estimate=(0.56, 0.0, 0.1), wrench=(0.0,) * 6, engaged=success, peak_force=peak,
                                   aborted=False)],
    )


def test_summary_counts_mean_attempts_over_successful_trials_only():
    results = [
        _result(0, True, 1), _result(1, True, 3, peak=33.0), _result(2, False, 10, "model_inaccuracy", ood=2),
        _result(3, False, 0, "simulation_failure", peak=math.nan, status="failed"), _result(4, True, 2),
    ]
    summary = EvaluationSummary.of(load_task("xy"), 0, reversed(results), {"kind": "test"})
    assert (summary.trials, summary.successes, summary.success_rate) == (5, 3, 0.6)
    assert summary.mean_attempts == 2.0  # (1 + 3 + 2) / 3: the failures' attempts do not count
    assert summary.mean_realignments == 1.0  # the descents after the first, measuring one
    assert summary.attempts_histogram == {1: 1, 2: 1, 3: 1}
    assert summary.failure_causes == {"model_inaccuracy": 1, "force_limit": 0, "simulation_failure": 1, "out_of_attempts": 0,
                                       "false_engagement": 0, "surface_not_found": 0}
    assert summary.max_peak_force == 33.0 and (summary.ood_trials, summary.ood_attempts) == (1, 2)
    assert summary.success_rate_interval == wilson_interval(3, 5)
    again = EvaluationSummary.model_validate_json(summary.model_dump_json())
    assert again == summary


def test_no_success_gives_na_and_the_markdown_shows_the_papers_numbers():
    summary = EvaluationSummary.of(load_task("xyt"), 0, [_result(0, False, 10, "out_of_attempts")], {})
    assert summary.mean_attempts is None and summary.mean_attempts_interval is None and summary.mean_realignments is None
    text = summary.to_markdown()
    assert "| Unfixed (X-Y-theta) | 1 | 0.0 % |" in text and "N/A" in text
    fixed = EvaluationSummary.of(load_task("fixed"), 0, [_result(0, True, 1)], {})
    assert "97.5 %" in table_iii([fixed]) and "1.02" in table_iii([fixed])
    with pytest.raises(ValueError, match="not among"):
        EvaluationSummary.of(load_task("fixed"), 0, [_result(0, False, 1, "bad luck")], {})


def test_a_journalled_result_reads_back_equal():
    import json

    result = _result(7, False, 10, "model_inaccuracy", peak=math.nan)
    back = trial_from_dict(json.loads(json.dumps(result.to_dict())))
    assert json.dumps(back.to_dict()) == json.dumps(result.to_dict())  # NaN included, which == would not show
    assert isinstance(back.true_pose, tuple) and isinstance(back.attempt_log[0], AttemptRecord)
    with pytest.raises(ValueError, match="unknown"):
        trial_from_dict({**result.to_dict(), "extra": 1})
