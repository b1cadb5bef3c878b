"""Rendering the x-y (or x-y-theta) study (``pipeline.xy_study``): its tables, the learning-curve figure and the
wrench map, as report blocks for ``study.md`` / ``study.html`` and for the reproduction report.
The wrench map's arrays come from ``pipeline.xy_study.load_wrench_map``: nothing here reads a dataset."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: plots are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.ticker import NullLocator  # noqa: E402

from forcealign.evaluate import EvaluationSummary  # noqa: E402
from forcealign.fasten.tasks import PaperResult  # noqa: E402
from forcealign.pipeline.xy_study import StudyRow, WrenchMap, XyStudy  # noqa: E402
from forcealign.reports.report import Block, Heading, Image, Paragraph, Table, render_html, render_markdown  # noqa: E402


def _row_name(study: XyStudy) -> str:
    """The paper's row the study takes apart."""
    return {"xy": "x-y", "xyt": "x-y-theta"}[study.row]


def _paper_says(paper: PaperResult | None) -> str:
    if paper is None:
        return "The task gives no row of the paper's to compare with."
    attempts = "no successful trial" if paper.mean_attempts is None else f"{paper.mean_attempts} attempts"
    return f"The paper: {100 * paper.success_rate:.0f} % success, {attempts}."


def _rate(s: EvaluationSummary) -> str:
    low, high = s.success_rate_interval
    return f"{100 * s.success_rate:.1f} % ({100 * low:.1f}-{100 * high:.1f})"


def _realign(s: EvaluationSummary) -> str:
    return "-" if s.mean_realignments is None else f"{s.mean_realignments:.2f}"


def _row_cells(row: StudyRow) -> list[str]:
    t = row.training
    unseen = t.unseen
    rmse = "-" if unseen is None else f"{unseen.rmse_dx_mm:.2f} / {unseen.rmse_dy_mm:.2f} / {unseen.rmse_dtheta_deg:.2f}"
    return [
        f"{row.samples:,}", " + ".join(row.inputs), f"{t.train.loss:.3g} / {t.validation.loss:.3g} / "
        + ("-" if unseen is None else f"{unseen.loss:.3g}"), rmse,
        _rate(row.uniform), _realign(row.uniform), _rate(row.grid), _realign(row.grid),
    ]


_HEADER = ["Training samples", "Inputs", "Loss train / val / unseen", "Unseen RMSE dx, dy (mm) / dtheta (deg)",
           "Success, screw uniform (95 % CI)", "Re-alignments", "Success, screw on a training pose (95 % CI)",
           "Re-alignments"]


def study_figures(study: XyStudy, folder: Path, wrench_map: WrenchMap | None) -> dict[str, Path]:
    """learning_curve.png always; wrench_map.png and wrench_sweeps.png when the study has a
    wrench map, whose arrays ``wrench_map`` must then hold (``pipeline.xy_study.load_wrench_map``)."""
    if study.wrench_map is not None and wrench_map is None:
        raise ValueError(f"the study has the wrench map {study.wrench_map}: pass its arrays (pipeline.xy_study.load_wrench_map)")
    folder.mkdir(parents=True, exist_ok=True)
    paths = {"curve": _curve_figure(study, folder / "learning_curve.png")}
    if wrench_map is not None:
        paths["map"] = _map_figure(wrench_map, folder / "wrench_map.png")
        paths["sweeps"] = _sweep_figure(wrench_map, folder / "wrench_sweeps.png")
    return paths


def _size_axis(ax: plt.Axes, n: np.ndarray) -> None:
    """A log axis of training-set sizes ticked at the study's sizes only: the default minor
    labels (3x10^3, 4x10^3, ...) overlap between points a few thousand apart."""
    ax.set_xscale("log")
    ax.set_xticks(n, [f"{v:,}" for v in n])
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("training samples")


def _curve_figure(study: XyStudy, path: Path) -> Path:
    rows = sorted(study.curve, key=lambda r: r.samples)
    n = np.array([r.samples for r in rows])
    fig, (ax_s, ax_e) = plt.subplots(1, 2, figsize=(10, 4))
    for key, label, marker in (("uniform", "screw uniform over the envelope", "o"), ("grid", "screw on a training pose", "s")):
        summaries = [getattr(r, key) for r in rows]
        rate = np.array([s.success_rate for s in summaries]) * 100
        # Clipped at 0: at 0 % or 100 % the Wilson bound and the rate can differ in their last bit.
        low = np.maximum(rate - np.array([s.success_rate_interval[0] for s in summaries]) * 100, 0.0)
        high = np.maximum(np.array([s.success_rate_interval[1] for s in summaries]) * 100 - rate, 0.0)
        ax_s.errorbar(n, rate, yerr=[low, high], marker=marker, capsize=3, label=label)
    paper = study.paper
    if paper is not None:
        ax_s.axhline(paper.success_rate * 100, color="k", linestyle="--", linewidth=1, label=f"paper: {100 * paper.success_rate:.0f} %")
    _size_axis(ax_s, n)
    ax_s.set_ylim(-2, 102)
    ax_s.set_ylabel("fastening success (%)")
    ax_s.set_title(f"Table III {_row_name(study)}, {rows[0].uniform.trials} trials each", fontsize=10)
    ax_s.legend(fontsize=8)
    unseen = [r.training.unseen for r in rows if r.training.unseen is not None]
    if len(unseen) == len(rows):
        ax_e.plot(n, [u.rmse_dx_mm for u in unseen], "o-", color="C0", label="dx, unseen (new screw poses)")
        ax_e.plot(n, [u.rmse_dy_mm for u in unseen], "s-", color="C1", label="dy, unseen (new screw poses)")
    validation = [r.training.validation for r in rows]
    ax_e.plot(n, [v.rmse_dx_mm for v in validation], "o--", color="C0", label="dx, validation (training poses)")
    ax_e.plot(n, [v.rmse_dy_mm for v in validation], "s--", color="C1", label="dy, validation (training poses)")
    ax_e.axhline(0.75, color="k", linestyle="--", linewidth=1, label="clearance per side, 0.75 mm")
    _size_axis(ax_e, n)
    ax_e.set_yscale("log")
    ax_e.set_ylabel("RMSE (mm)")
    ax_e.set_title("Held-out probes", fontsize=10)
    ax_e.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


_NAMES = ["fx (N)", "fy (N)", "fz (N)", "tx (N m)", "ty (N m)", "tz (N m)"]


def _sweep_figure(wrench_map: WrenchMap, path: Path) -> Path:
    """The map's rows through the centre: the wrench along a pure x offset and along a pure y offset."""
    xy, wrench = wrench_map.misalignment[:, :2] * 1e3, wrench_map.wrench
    fig, axes = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for column, (axis, other) in enumerate(((0, 1), (1, 0))):
        line = np.abs(xy[:, other]) < 1e-6
        order = np.argsort(xy[line, axis])
        offset, values = xy[line, axis][order], wrench[line][order]
        for k in range(3):
            axes[0, column].plot(offset, values[:, k], ".-", label=_NAMES[k])
            axes[1, column].plot(offset, values[:, 3 + k], ".-", label=_NAMES[3 + k])
        name = "dx" if axis == 0 else "dy"
        axes[0, column].set_title(f"pure {name} ({'dy' if axis == 0 else 'dx'} = 0, dtheta = 0)", fontsize=10)
        axes[1, column].set_xlabel(f"{name} (mm)")
    axes[0, 0].set_ylabel("force (N)")
    axes[1, 0].set_ylabel("torque (N m)")
    for ax in axes.flat:
        ax.axvspan(-0.75, 0.75, color="0.9", zorder=0)
        ax.legend(fontsize=7)
    fig.suptitle("Settled wrench F_So_W along the x and y axes (shaded: within the clearance)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _map_figure(wrench_map: WrenchMap, path: Path) -> Path:
    xy, wrench = wrench_map.misalignment[:, :2] * 1e3, wrench_map.wrench
    names = _NAMES
    fig, axes = plt.subplots(2, 3, figsize=(12, 7))
    for k, ax in enumerate(axes.flat):
        scatter = ax.scatter(xy[:, 0], xy[:, 1], c=wrench[:, k], s=6, marker="s", cmap="coolwarm" if k != 2 else "viridis")
        fig.colorbar(scatter, ax=ax)
        ax.set_title(names[k], fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("dx (mm)")
        ax.set_ylabel("dy (mm)")
    fig.suptitle("Settled wrench F_So_W over the x-y misalignment (dtheta = 0, nominal screw pose)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _ceiling_table(ceilings) -> Table:
    rows = []
    for c in ceilings:
        reading = "exact" if c.noise_std is None else f"noise {c.noise_std[0]:g} N, {c.noise_std[3] * 1e3:g} mN m"
        rows += [[reading, str(r.k), f"{r.rmse_dx_mm:.2f}", f"{r.rmse_dy_mm:.2f}", f"{r.median_error_mm:.2f}",
                  f"{r.p90_error_mm:.2f}", f"{100 * r.within_clearance:.1f} %"] for r in c.rows]
    return Table(["Wrench read", "k", "RMSE dx (mm)", "RMSE dy (mm)", "Median error (mm)", "90th percentile (mm)",
                  "Fits in one step"], rows)


def study_blocks(study: XyStudy, figures: dict[str, Path], root: Path) -> list[Block]:
    """The study's section: the curve, uniform against grid, the ablation and the ceiling, the paper beside each."""
    collected = (f"{study.data_collected:,} of {study.data_planned:,} planned samples collected"
                 if study.data_collected < study.data_planned else f"all {study.data_planned:,} samples")
    blocks: list[Block] = [
        Heading(f"The {_row_name(study)} row, taken apart"),
        Paragraph(
            f"The paper's method (its inputs, MLP and training preset) trained on nested random subsets of {study.data} "
            f"({collected}), each model evaluated on the same {study.config.trials} trials (seed {study.config.seed}) "
            f"twice: task '{study.uniform_task}' ({study.uniform_description.rstrip('.')}) and task "
            f"'{study.grid_task}' ({study.grid_description}). {_paper_says(study.paper)}"
        ),
        Heading("Learning curve", 3),
        Table(_HEADER, [_row_cells(r) for r in sorted(study.curve, key=lambda r: r.samples)]),
        Image(figures["curve"].relative_to(root).as_posix(), "Success and unseen error against the training-set size"),
    ]
    if study.ablations:
        full = [r for r in study.curve if r.samples == study.ablations[0].samples]
        blocks += [
            Heading("Input ablation", 3),
            Paragraph("The same subset and training, fewer inputs; the paper's full input is the curve's row."),
            Table(_HEADER, [_row_cells(r) for r in [*study.ablations, *full]]),
        ]
    if study.ceiling is not None:
        c = study.ceiling
        blocks += [
            Heading("What one settled wrench can tell", 3),
            Paragraph(
                f"Leave-one-out k-nearest-neighbour estimates of (dx, dy) from the settled wrench alone, on the dense "
                f"wrench map {study.wrench_map} ({c.samples:,} probes, {c.spacing_mm:.2f} mm apart, dtheta = 0): the "
                f"best single-wrench estimator we built, so a ceiling for any method that reads one settled wrench. "
                f"An estimate fits when its x-y error is under the clearance, {c.clearance_mm:.2f} mm per side."
            ),
            _ceiling_table([c, *filter(None, [study.ceiling_noisy])]),
        ]
        if study.ceiling_noisy is not None and study.ceiling_noisy.noise_std is not None:
            force, torque = study.ceiling_noisy.noise_std[0], study.ceiling_noisy.noise_std[3]
            blocks.append(Paragraph(
                f"Read with sensor noise (standard deviation {force:g} N per force axis, {torque * 1e3:g} mN m per "
                f"torque axis, the order of a wrist F/T sensor's) against exact references, the best estimator "
                f"fits {100 * study.ceiling_noisy.best.within_clearance:.1f} % of the probes in one step, against "
                f"{100 * c.best.within_clearance:.1f} % with exact readings."
            ))
        if study.ceiling_spacing:
            blocks += [
                Paragraph(
                    "With a sparser sample as the reference (every 2nd, 3rd, ... point of the map per axis; the paper's "
                    "21^3 grid is 1.5 mm apart), estimated at the points left out:"
                ),
                Table(["Reference spacing (mm)", "Reference probes", "Best k", "Median error (mm)", "90th percentile (mm)",
                       "Fits in one step"],
                      [[f"{r.spacing_mm:.1f}", f"{r.references:,}", str(r.best.k), f"{r.best.median_error_mm:.2f}",
                        f"{r.best.p90_error_mm:.2f}", f"{100 * r.best.within_clearance:.1f} %"]
                       for r in study.ceiling_spacing]),
            ]
        if "map" in figures:
            blocks.append(Image(figures["map"].relative_to(root).as_posix(), "The settled wrench over x-y"))
            blocks.append(Image(figures["sweeps"].relative_to(root).as_posix(), "The settled wrench along x and y"))
    return blocks


def write_study_report(study: XyStudy, out: Path, wrench_map: WrenchMap | None) -> tuple[Path, Path]:
    """``study.md`` and a self-contained ``study.html`` in ``out``, figures under ``out/figures``;
    ``wrench_map``: the study's wrench map's arrays (``pipeline.xy_study.load_wrench_map``)."""
    figures = study_figures(study, out / "figures", wrench_map)
    blocks = [Heading(f"forcealign: the paper's {_row_name(study)} row", 1), *study_blocks(study, figures, out)]
    markdown, page = out / "study.md", out / "study.html"
    markdown.write_text(render_markdown(blocks))
    page.write_text(render_html(blocks, out, f"forcealign: the {_row_name(study)} row"))
    return markdown, page
