"""The Table III row of an evaluation, with intervals, failure causes and the paper's numbers beside it.

Mean attempts is taken over the *successful* trials, which is how the paper's
column reads: its x-y-theta row, with no success, gives "N/A" rather than 10, and
its fixed row (97.5 % success, 1.02 attempts) could not average below 1.2 if the
failures' attempts counted. Trials whose simulation failed count as failures in
the success rate, as the paper counted its solver crashes.

An attempt here is a descent, the first (blind, measuring) one included. The
paper's 1.02 for the fixed pose cannot count that one: with the estimate off by
up to 15 mm the first descent almost never engages, so its column reads as the
fastening attempts after re-aligning. ``mean_realignments`` (descents - 1) is
that reading, shown beside the paper's number.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

from pydantic import BaseModel, ConfigDict

from forcealign.evaluate.stats import bootstrap_mean_interval, wilson_interval
from forcealign.fasten.records import FAILURE_CAUSES, TrialResult
from forcealign.fasten.tasks import PaperResult, TaskSpec

Interval = tuple[float, float]


class EvaluationSummary(BaseModel):
    """A pure function of the trials' results: timings are left out, so a resumed run gives the same one."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    task: str
    seed: int
    trials: int
    successes: int
    success_rate: float
    success_rate_interval: Interval  # Wilson score, 95 %
    mean_attempts: float | None  # over successful trials; None when none succeeded
    mean_attempts_interval: Interval | None  # percentile bootstrap, 95 %, fixed seed
    mean_realignments: float | None  # the same trials' descents after the first: the paper's reading
    attempts_histogram: dict[int, int]  # successful trials by the attempt that engaged
    failure_causes: dict[str, int]  # every cause of FAILURE_CAUSES, zero included
    max_peak_force: float | None  # N, over every attempt of every trial that has one
    ood_trials: int  # trials with at least one attempt the model flagged out of distribution
    ood_attempts: int
    predictor: dict[str, Any]
    paper: PaperResult | None

    @classmethod
    def of(
        cls, task: TaskSpec, seed: int, results: Iterable[TrialResult], predictor: dict[str, Any]
    ) -> EvaluationSummary:
        ordered = sorted(results, key=lambda r: r.trial_id)
        if not ordered:
            raise ValueError("no trial results to summarise")
        successful = [r.attempts for r in ordered if r.success]
        causes = Counter(r.failure_cause for r in ordered if not r.success)
        unknown = set(causes) - set(FAILURE_CAUSES)
        if unknown:
            raise ValueError(f"failure causes {sorted(unknown)} are not among {FAILURE_CAUSES}")
        peaks = [r.peak_force for r in ordered if math.isfinite(r.peak_force)]
        return cls(
            task=task.name,
            seed=seed,
            trials=len(ordered),
            successes=len(successful),
            success_rate=len(successful) / len(ordered),
            success_rate_interval=wilson_interval(len(successful), len(ordered)),
            mean_attempts=sum(successful) / len(successful) if successful else None,
            mean_attempts_interval=bootstrap_mean_interval(successful),
            mean_realignments=sum(successful) / len(successful) - 1.0 if successful else None,
            attempts_histogram=dict(sorted(Counter(successful).items())),
            failure_causes={cause: causes.get(cause, 0) for cause in FAILURE_CAUSES},
            max_peak_force=max(peaks) if peaks else None,
            ood_trials=sum(r.ood_attempts > 0 for r in ordered),
            ood_attempts=sum(r.ood_attempts for r in ordered),
            predictor=predictor,
            paper=task.paper,
        )

    def to_markdown(self) -> str:
        causes = ", ".join(f"{cause.replace('_', ' ')} {n}" for cause, n in self.failure_causes.items())
        peak = "-" if self.max_peak_force is None else f"{self.max_peak_force:.1f} N"
        return "\n".join(
            [
                f"# Fastening evaluation: task {self.task}, seed {self.seed}",
                "",
                table_iii([self]),
                "",
                f"- failures: {causes}",
                f"- successful trials by attempts used: {self.attempts_histogram or '-'}",
                f"- largest contact force: {peak}",
                f"- trials with an out-of-distribution attempt: {self.ood_trials} ({self.ood_attempts} attempts)",
                "",
                INTERVAL_NOTE,
                "",
            ]
        )


INTERVAL_NOTE = (
    "Success rate: Wilson score 95 % interval. Mean attempts: over successful trials (the paper's reading; "
    "N/A when none succeeded), 95 % percentile bootstrap interval (10,000 resamples, fixed seed). Our attempts "
    "count every descent, the first (measuring) one included; re-alignments are the descents after it, which is "
    "how the paper's column reads (its 1.02 for the fixed pose leaves no room for a blind first descent)."
)


def _percent(value: float) -> str:
    return f"{100.0 * value:.1f} %"


def table_iii(summaries: Sequence[EvaluationSummary], methods: Sequence[str] | None = None) -> str:
    """Table III, ours beside the paper's, one row per summary. With ``methods`` (one
    label per summary) the rows name the method and give the largest contact force."""
    if methods is not None and len(methods) != len(summaries):
        raise ValueError(f"{len(methods)} method labels for {len(summaries)} summaries")
    method_head, method_rule = ("| Method ", "|---") if methods is not None else ("", "")
    force_head, force_rule = (" Max force (N) |", "---|") if methods is not None else ("", "")
    lines = [
        f"| Screw pose {method_head}| Trials | Success (ours) | 95 % CI | Success (paper) | Mean attempts (ours) | 95 % CI "
        f"| Mean re-alignments (ours) | Mean attempts (paper) |{force_head}",
        f"|---{method_rule}|---|---|---|---|---|---|---|---|{force_rule}",
    ]
    for k, s in enumerate(summaries):
        low, high = s.success_rate_interval
        attempts = "N/A" if s.mean_attempts is None else f"{s.mean_attempts:.2f}"
        realignments = "N/A" if s.mean_realignments is None else f"{s.mean_realignments:.2f}"
        interval = "-" if s.mean_attempts_interval is None else "{:.2f}-{:.2f}".format(*s.mean_attempts_interval)
        paper = s.paper
        row = paper.row if paper else s.task
        paper_rate = _percent(paper.success_rate) if paper else "-"
        paper_attempts = ("N/A" if paper.mean_attempts is None else f"{paper.mean_attempts:.2f}") if paper else "-"
        method = f"| {methods[k]} " if methods is not None else ""
        force = "" if methods is None else (" - |" if s.max_peak_force is None else f" {s.max_peak_force:.1f} |")
        lines.append(
            f"| {row} {method}| {s.trials} | {_percent(s.success_rate)} | {_percent(low)}-{_percent(high)} | {paper_rate} "
            f"| {attempts} | {interval} | {realignments} | {paper_attempts} |{force}"
        )
    return "\n".join(lines)
