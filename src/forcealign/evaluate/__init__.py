"""Evaluating fastening (paper III-C, Table III): many trials of a task, in parallel and resumable.

    summary = evaluate("models/fixed", "fixed", "out/eval-fixed", trials=200, workers=2)
    summary.success_rate, summary.success_rate_interval, summary.mean_attempts
"""

from forcealign.evaluate.errors import EvaluationError, EvaluationMismatchError
from forcealign.evaluate.folder import read_results
from forcealign.evaluate.run import SUMMARY_JSON, SUMMARY_MD, evaluate, read_summary, summarise_first
from forcealign.evaluate.stats import bootstrap_mean_interval, wilson_interval
from forcealign.evaluate.summary import EvaluationSummary, table_iii
from forcealign.evaluate.workers import run_trial

__all__ = [
    "SUMMARY_JSON",
    "SUMMARY_MD",
    "EvaluationError",
    "EvaluationMismatchError",
    "EvaluationSummary",
    "bootstrap_mean_interval",
    "evaluate",
    "read_results",
    "read_summary",
    "run_trial",
    "summarise_first",
    "table_iii",
    "wilson_interval",
]
