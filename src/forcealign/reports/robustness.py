"""The robustness study's table and figure (``pipeline.robustness``), from its finished rows."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from forcealign.pipeline.perturbations import load_perturbation
from forcealign.pipeline.robustness import Row
from forcealign.reports.document import check_document, with_table
from forcealign.reports.plots import plot_robustness

TABLE_FILE, FIGURE_FILE = "robustness.md", "robustness.png"


def update_document(path: Path, rows: Sequence[Row]) -> Path:
    """Rewrite the table block of ``path`` (``reports.document``) with the rows' table,
    leaving the rest of the page as it is: the whole block, so a run of fewer rows than the
    page held leaves only those."""
    if not rows:
        raise ValueError(f"--update {path}: no rows to write")
    path.write_text(with_table(check_document(path), table_markdown(rows)))
    return path


def write_report(rows: Sequence[Row], out: Path) -> tuple[Path, Path]:
    """``robustness.md`` (the table, then each level with its source) and ``robustness.png``
    (success against level) in ``out``, from at least one row."""
    if not rows:
        raise ValueError("no robustness rows to report")
    out.mkdir(parents=True, exist_ok=True)
    table = out / TABLE_FILE
    table.write_text(to_markdown(rows))
    points = [
        (row.perturbation, 1 if row.level == "realistic" else 2, method_label(row), row.summary.success_rate, *row.summary.success_rate_interval)
        for row in rows
    ]
    return table, plot_robustness(points, out / FIGURE_FILE)


def to_markdown(rows: Sequence[Row]) -> str:
    """The table, then each perturbation's realistic level and its source."""
    lines = [table_markdown(rows), "Levels and their sources:", ""]
    for name, preset in {row.perturbation: load_perturbation(row.perturbation) for row in rows}.items():
        realistic = ", ".join((*preset.realistic.scenario, *preset.realistic.task))
        lines.append(f"- **{name}**: {preset.description}. Realistic: `{realistic}`. Source: {preset.source}")
    return "\n".join(lines) + "\n"


def method_label(row: Row) -> str:
    """The method, and what answered in its model's place where that was a reference predictor."""
    return f"{row.method} ({row.reference})" if row.reference else row.method


def table_markdown(rows: Sequence[Row]) -> str:
    """One line per row: success with its interval, descents and re-alignments, peak force."""
    lines = [
        "| perturbation | level | method | trials | success (95 % CI) | descents / re-alignments | max peak force |",
        "|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        s = row.summary
        low, high = s.success_rate_interval
        descents = "-" if s.mean_attempts is None else f"{s.mean_attempts:.2f} / {s.mean_realignments:.2f}"
        peak = "-" if s.max_peak_force is None else f"{s.max_peak_force:.1f} N"
        lines.append(
            f"| {row.perturbation} | {row.level} | {method_label(row)} | {s.trials} | {100 * s.success_rate:.1f} % "
            f"({100 * low:.1f}-{100 * high:.1f}) | {descents} | {peak} |"
        )
    return "\n".join(lines) + "\n"
