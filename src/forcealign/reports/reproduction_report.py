"""What a reproduction's report says: Tables I-III beside the paper's (Table III for both
methods), Figures 2-4, the scan and fastening figures, the recordings, and how it was made
(commands, versions, compute time per stage). Renders the record ``pipeline.reproduce.run``
returns (``pipeline.records.Reproduction``); reads no dataset and runs nothing."""

from __future__ import annotations

import math
from pathlib import Path

from forcealign.data import list_presets, preset
from forcealign.evaluate import EvaluationSummary, table_iii
from forcealign.evaluate.summary import INTERVAL_NOTE
from forcealign.fasten.tasks import load_task
from forcealign.learn.report import PAPER_TABLE_II
from forcealign.pipeline.records import Reproduction
from forcealign.reports.figures import loss_figure
from forcealign.reports.plots import plot_descent_histogram, plot_offsets_by_descents, plot_scans, plot_sweep, plot_wrench_series
from forcealign.reports.report import Block, Code, Heading, Image, Link, Paragraph, Table, render_html, render_markdown
from forcealign.reports.robustness import table_markdown as robustness_table
from forcealign.reports.xy_study import study_blocks, study_figures

# Table II's rows by task.
_TABLE_II_ROW = {"fixed": "fixed screw pose", "xy": "unfixed (x-y) screw pose", "xyt": "unfixed (x-y-theta) screw pose"}
_METHOD_LABEL = {"paper": "the paper's", "scan-turn": "scan and turn"}


def write_report(r: Reproduction) -> tuple[Path, Path]:
    """Draw every figure the report shows under ``<out>/figures`` and write ``report.md`` and a
    self-contained ``report.html`` in ``<out>``."""
    figures = draw_figures(r)
    study = {} if r.study is None else study_figures(r.study, r.out_dir / "figures", r.study_wrench_map)
    blocks = build_report(r, figures, study)
    markdown, page = r.out_dir / "report.md", r.out_dir / "report.html"
    markdown.write_text(render_markdown(blocks))
    page.write_text(render_html(blocks, r.out_dir, f"forcealign reproduction ({r.scale.name})"))
    return markdown, page


def draw_figures(r: Reproduction) -> dict[str, Path]:
    """Figures 2-4, the scan figure (with scan and turn), and the offsets and descents figures, by name."""
    folder, data = r.out_dir / "figures", r.figures
    results = {_METHOD_LABEL.get(method, method): by_task for method, by_task in r.results.items()}
    figures = {
        "figure2": plot_wrench_series(data.probe, folder / "figure2.png"),
        "figure3": plot_sweep(data.sweep, data.sweep_axis, folder / "figure3.png"),
        "figure4": loss_figure(data.loss_curves, folder / "figure4.png"),
        "offsets": plot_offsets_by_descents(results, folder / "offsets_by_descents.png"),
        "descents": plot_descent_histogram(results, folder / "descents.png"),
    }
    if data.scans is not None and data.fastener is not None:
        figures["scans"] = plot_scans(data.scans, data.fastener, folder / "scans.png")
    return figures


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
               for role, name in zip(("train", "unseen"), _datasets(task))]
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


def _robustness_section(r: Reproduction) -> list[Block]:
    if not r.robustness:
        return []
    names = ", ".join(dict.fromkeys(row.perturbation for row in r.robustness))
    return [
        Heading("Robustness: a perturbed cell"),
        Paragraph(
            f"Both methods' x-y-theta models on the same trials (seed 0), in cells drawn per trial from {names} "
            "(presets/perturbations.yaml; the realistic cell is every perturbation at once: sensor noise, bias and "
            "drift, delay, friction, stiffness, head and socket tolerances, tilt, surface height, estimate tails, arm mass)."
        ),
        _markdown_table(robustness_table(r.robustness)),
    ]


def _image(r: Reproduction, path: Path, caption: str) -> Image:
    return Image(path.relative_to(r.out_dir).as_posix(), caption)


def _fastening_figures(r: Reproduction, figures: dict[str, Path]) -> list[Block]:
    blocks: list[Block] = [
        _image(r, figures["offsets"],
               "Each trial's initial x-y estimate error, coloured by the descents it took (crosses: failed), per method and task"),
        _image(r, figures["descents"], "Trials by the descent that engaged, per method and task"),
    ]
    if "scans" in figures:
        blocks.insert(0, _image(r, figures["scans"],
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


def build_report(r: Reproduction, figures: dict[str, Path], study: dict[str, Path]) -> list[Block]:
    """The report's blocks; ``figures`` as :func:`draw_figures` drew them, ``study`` as
    ``reports.xy_study.study_figures`` drew the study's (empty without a study)."""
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
        *_robustness_section(r),
        Heading("Figures"),
        _image(r, figures["figure2"], "Figure 2: contact wrench over one probe, dx = 3 mm"),
        _image(r, figures["figure3"], "Figure 3: settled contact wrench against the x offset"),
        _image(r, figures["figure4"], "Figure 4: training and validation loss of each task's networks"),
        *_fastening_figures(r, figures),
        *([] if r.study is None else study_blocks(r.study, study, r.out_dir)),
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


def _datasets(task: str) -> tuple[str, str]:
    datasets, _ = load_task(task).reproduced()
    return datasets.train, datasets.unseen
