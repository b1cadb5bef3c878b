"""What a reproduction's report says: Tables I-III beside the paper's (Table III for both
methods), Figures 2-4, the scan and fastening figures, the recordings, and how it was made
(commands, versions, compute time per stage). Renders what the pipeline produced; runs nothing."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from forcealign.data import CollectReport, list_presets, preset
from forcealign.evaluate import EvaluationSummary, table_iii
from forcealign.evaluate.summary import INTERVAL_NOTE
from forcealign.fasten.records import TrialResult
from forcealign.fasten.tasks import load_task
from forcealign.learn import TrainingReport
from forcealign.learn.report import PAPER_TABLE_II
from forcealign.pipeline.scales import ReproduceScale
from forcealign.pipeline.xy_study import XyStudy
from forcealign.reports.plots import plot_descent_histogram, plot_offsets_by_descents
from forcealign.reports.report import Block, Code, Heading, Image, Link, Paragraph, Table
from forcealign.reports.xy_study import study_blocks, study_figures

# Table II's rows by task.
_TABLE_II_ROW = {"fixed": "fixed screw pose", "xy": "unfixed (x-y) screw pose", "xyt": "unfixed (x-y-theta) screw pose"}
_METHOD_LABEL = {"paper": "the paper's", "scan-turn": "scan and turn"}


@dataclass(frozen=True)
class Recording:
    role: str  # "success" or "failure"
    task: str
    path: Path
    evaluated: TrialResult  # as the evaluation recorded it
    replayed: TrialResult  # the recording's run of the same trial
    method: str = "paper"


@dataclass(frozen=True)
class Reproduction:
    scale: ReproduceScale
    out_dir: Path
    command: str
    versions: dict[str, str]
    stages: dict[str, dict[str, Any]]  # reproduce.json's stages
    collected: dict[str, CollectReport]
    trained: dict[str, TrainingReport]  # by task (the paper's models), and scan-coarse, scan-fine
    methods: dict[str, dict[str, EvaluationSummary]]  # method -> task -> Table III row
    results: dict[str, dict[str, list[TrialResult]]]  # method -> task -> the trials its row counts
    recordings: list[Recording]
    ablation: dict[str, EvaluationSummary] = field(default_factory=dict)  # variant -> x-y-theta row
    study: XyStudy | None = None

    @property
    def summaries(self) -> dict[str, EvaluationSummary]:
        """The paper's method, by task."""
        return self.methods["paper"]


def _seconds(value: float) -> str:
    return f"{value:.0f} s" if value >= 10 else f"{value:.1f} s"


def _counts(counts: tuple[int, int, int]) -> str:
    return " x ".join(str(n) for n in counts)


def _loss(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.3g}"


def table_i(r: Reproduction) -> Table:
    paper_hours = {p.name: p.paper_hours for p in list_presets()}
    rows = []
    entries = [(task, role, name) for task in r.summaries
               for role, name in (("train", load_task(task).datasets.train), ("unseen", load_task(task).datasets.unseen))]
    if r.scale.scan_turn is not None:
        scan = r.scale.scan_turn
        entries += [("scan and turn", role, name) for role, name in zip(
            ("train (coarse)", "unseen (coarse)", "train (fine)", "unseen (fine)"), scan.datasets())]
    for task, role, name in entries:
        ours, full = preset(name, r.scale.dataset_scale(name)), preset(name)
        report = r.collected[name]
        rows.append([
            name, task, role,
            f"{_counts(ours.screw_poses.counts)} ({_counts(full.screw_poses.counts)})",
            f"{_counts(ours.misalignments.counts)} ({_counts(full.misalignments.counts)})",
            f"{ours.sample_count:,} ({full.sample_count:,})",
            str(report.failed),
            _seconds(r.stages[f"collect {name}"]["seconds"]),
            f"{paper_hours[name]} h" if paper_hours.get(name) else "-",
        ])
    return Table(
        ["Dataset", "Task", "Role", "Screw poses x, y, theta: ours (paper)", "Misalignments dx, dy, dtheta: ours (paper)",
         "Samples: ours (paper)", "Failed", "Collection, ours (wall)", "Paper (32 parallel)"],
        rows,
    )


def table_ii(r: Reproduction) -> Table:
    rows = []
    for task, report in r.trained.items():
        paper = PAPER_TABLE_II.get(_TABLE_II_ROW.get(task, ""), (None, None, None))
        unseen = report.unseen.loss if report.unseen is not None else None
        rows.append([
            _TABLE_II_ROW.get(task, f"{task} (scan model, not in the paper)"), f"{report.ensemble} x {report.epochs}",
            _loss(report.train.loss), _loss(paper[0]), _loss(report.validation.loss), _loss(paper[1]),
            _loss(unseen), _loss(paper[2]),
        ])
    return Table(
        ["Task", "Networks x epochs", "Train (ours)", "Train (paper)", "Validation (ours)", "Validation (paper)",
         "Unseen (ours)", "Unseen (paper)"],
        rows,
    )


def failure_table(methods: dict[str, dict[str, EvaluationSummary]]) -> Table:
    causes = list(next(iter(methods["paper"].values())).failure_causes)
    rows = [
        [task, _METHOD_LABEL.get(method, method), *(str(s.failure_causes[c]) for c in causes),
         "-" if s.max_peak_force is None else f"{s.max_peak_force:.1f} N", f"{s.ood_trials} / {s.trials}"]
        for method, summaries in methods.items() for task, s in summaries.items()
    ]
    return Table(["Task", "Method", *(c.replace("_", " ") for c in causes), "Largest |F|", "Trials with an OOD attempt"], rows)


def table_iii_both(r: Reproduction) -> Table:
    """Table III, one row per task and method, the same trials for both."""
    rows, labels = [], []
    for task in r.summaries:
        for method, summaries in r.methods.items():
            if task in summaries:
                rows.append(summaries[task])
                labels.append(_METHOD_LABEL.get(method, method))
    return _markdown_table(table_iii(rows, labels))


def _ablation_section(r: Reproduction) -> list[Block]:
    if not r.ablation:
        return []
    trials = next(iter(r.ablation.values())).trials
    return [
        Heading("Scan and turn: what each ingredient buys"),
        Paragraph(
            f"The first {trials} x-y-theta trials of Table III (seed 0), each variant on the same trials: the full "
            "strategy, its coarse model alone (no fine model near the head), no turn (the rotation is left to the "
            "hexagon's +-13 degree fit window), and the paper's method."
        ),
        _markdown_table(table_iii(list(r.ablation.values()), list(r.ablation))),
    ]


def _fastening_figures(r: Reproduction) -> list[Block]:
    results = {_METHOD_LABEL.get(method, method): by_task for method, by_task in r.results.items()}
    figures = r.out_dir / "figures"
    plot_offsets_by_descents(results, figures / "offsets_by_descents.png")
    plot_descent_histogram(results, figures / "descents.png")
    blocks = [
        Image("figures/offsets_by_descents.png",
              "Each trial's initial x-y estimate error, coloured by the descents it took (crosses: failed), per method and task"),
        Image("figures/descents.png", "Trials by the descent that engaged, per method and task"),
    ]
    if (figures / "scans.png").is_file() and r.scale.scan_turn is not None:
        blocks.insert(0, Image("figures/scans.png",
                               "One tilt scan per misalignment over the head's outline: the six contact offsets (E frame)"))
    return blocks


def _markdown_table(markdown: str) -> Table:
    lines = [line.strip().strip("|").split("|") for line in markdown.strip().splitlines()]
    return Table([c.strip() for c in lines[0]], [[c.strip() for c in row] for row in lines[2:]])


def _recording_blocks(r: Reproduction) -> list[Block]:
    blocks: list[Block] = []
    for rec in r.recordings:
        outcome = "succeeded" if rec.replayed.success else f"failed ({rec.replayed.failure_cause.replace('_', ' ')})"
        same = rec.replayed.success == rec.evaluated.success and rec.replayed.attempts == rec.evaluated.attempts
        note = "as in the evaluation" if same else "the evaluation recorded a different outcome for this trial"
        blocks.append(Link(
            rec.path.relative_to(r.out_dir).as_posix(),
            f"{_METHOD_LABEL.get(rec.method, rec.method)}, {rec.role}: task {rec.task}, trial {rec.evaluated.trial_id}, "
            f"{outcome} after {rec.replayed.attempts} attempt(s), {note}",
        ))
    for method in r.methods:
        if not any(rec.role == "failure" and rec.method == method for rec in r.recordings):
            blocks.append(Paragraph(f"With {_METHOD_LABEL.get(method, method)} method no trial failed, so there is no failure to record."))
    return blocks


def _study_section(r: Reproduction) -> list[Block]:
    if r.study is None:
        return []
    return study_blocks(r.study, study_figures(r.study, r.out_dir / "figures"), r.out_dir)


def build_report(r: Reproduction) -> list[Block]:
    total = sum(stage["seconds"] for stage in r.stages.values())
    stage_rows = [
        [name, _seconds(stage["seconds"]), "reused from an earlier run" if stage.get("reused") else "ran now",
         stage.get("command") or "-"]
        for name, stage in r.stages.items()
    ]
    commands = [r.command, ""] + [s["command"] for s in r.stages.values() if s.get("command")]
    return [
        Heading(f"forcealign: reproduction of the paper at scale '{r.scale.name}'", 1),
        Paragraph(r.scale.description),
        Paragraph(
            "Learning Robotic Tool-Screw Misalignment from Force Feedback: datasets (Table I), the misalignment "
            "networks (Table II, Figure 4) and closed-loop fastening (Table III), with the paper's numbers beside ours. "
            "Our datasets are the paper's presets shrunk by the scale's factors (paper counts in brackets)."
        ),
        Heading("Table I: datasets"),
        table_i(r),
        Heading("Table II: Eq. 3 losses (m^2 + r rad^2; the paper labels them m)"),
        table_ii(r),
        Heading("Table III: fastening"),
        Paragraph(
            "The paper's method (probe, predict from the settled wrench, re-align) and scan and turn (tilt scan, "
            "re-align in x-y, turn in place through a period of the hexagon; README 'Unknown rotation') on the same "
            "trials of each task. The paper ran its method only."
            if len(r.methods) > 1 else "The paper's method on each task."
        ),
        table_iii_both(r),
        Paragraph(INTERVAL_NOTE + " Paper: 200 trials per task."),
        failure_table(r.methods),
        *_ablation_section(r),
        Heading("Figures"),
        Image("figures/figure2.png", "Figure 2: contact wrench over one probe, dx = 3 mm"),
        Image("figures/figure3.png", "Figure 3: settled contact wrench against the x offset"),
        Image("figures/figure4.png", "Figure 4: training and validation loss of each task's networks"),
        *_fastening_figures(r),
        *_study_section(r),
        Heading("Meshcat recordings"),
        *_recording_blocks(r),
        Heading("How this was made"),
        Paragraph("The whole reproduction, then each stage as its own command (every one resumes):"),
        Code("\n".join(commands)),
        Table(["Package", "Version"], [[k, v] for k, v in r.versions.items()]),
        Heading("Compute time per stage"),
        Paragraph(f"Total {_seconds(total)} of wall time on this machine, counting each stage once."),
        Table(["Stage", "Wall time", "This run", "Command"], stage_rows),
    ]
