"""The paper's Figure 2 (wrench over one episode) and Figure 3 (settled wrench vs offset), and
the scan over the head's outline: drawn from finished probes, never simulated here."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: plots are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from forcealign.control.record import WRENCH_NAMES, ProbeResult  # noqa: E402
from forcealign.geometry.hexagon import corners  # noqa: E402
from forcealign.scenario import SCAN_DIRECTIONS, FastenerConfig  # noqa: E402

_AXIS_UNITS = {"x": ("dx", 1e3, "mm"), "y": ("dy", 1e3, "mm"), "theta": ("dtheta", 180.0 / np.pi, "deg")}


def plot_wrench_series(result: ProbeResult, path: str | Path) -> Path:
    t = np.asarray(result.series_time)
    w = np.asarray(result.series_wrench).reshape(-1, 6)
    fig, (ax_f, ax_t) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i in range(3):
        ax_f.plot(t, w[:, i], label=WRENCH_NAMES[i])
        ax_t.plot(t, w[:, 3 + i], label=WRENCH_NAMES[3 + i])
    dx, dy, dth = result.misalignment
    ax_f.set_title(f"Contact wrench F_So_W, dx={dx * 1e3:.1f} mm dy={dy * 1e3:.1f} mm dtheta={np.degrees(dth):.1f} deg", fontsize=10)
    ax_f.set_ylabel("force (N)")
    ax_t.set_ylabel("torque (N m)")
    ax_t.set_xlabel("time (s)")
    for ax in (ax_f, ax_t):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", ncol=3, fontsize=8)
    return _save(fig, path)


def plot_sweep(results: list[ProbeResult], axis: str, path: str | Path) -> Path:
    name, factor, unit = _AXIS_UNITS[axis]
    index = ("x", "y", "theta").index(axis)
    ok = [r for r in results if r.ok]
    offsets = np.array([r.misalignment[index] for r in ok]) * factor
    w = np.array([r.wrench for r in ok]).reshape(-1, 6)
    fig, (ax_f, ax_t) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for i in range(3):
        ax_f.plot(offsets, w[:, i], "o-", label=WRENCH_NAMES[i])
        ax_t.plot(offsets, w[:, 3 + i], "o-", label=WRENCH_NAMES[3 + i])
    ax_f.set_title(f"Settled contact wrench vs {name} ({len(ok)}/{len(results)} episodes ok)")
    ax_f.set_ylabel("force (N)")
    ax_t.set_ylabel("torque (N m)")
    ax_t.set_xlabel(f"{name} ({unit})")
    for ax in (ax_f, ax_t):
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", ncol=3, fontsize=8)
    return _save(fig, path)


def _outline(across_flats: float, centre: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    ring = corners(across_flats) @ np.array([[c, s], [-s, c]]) + centre
    return np.vstack([ring, ring[:1]]) * 1e3


def plot_scans(results: list[ProbeResult], fastener: FastenerConfig, path: str | Path) -> Path:
    """One panel per probe with a tilt scan, in the estimate's frame E centred on the bit
    axis: the socket's opening, the head's outline where it really is (at minus the
    misalignment, turned by minus dtheta), and where each of the six tilts found the
    contact (numbered by tilt direction, k x 60 degrees from E's x axis)."""
    fig, axes = plt.subplots(1, len(results), figsize=(3.6 * len(results), 3.8), squeeze=False)
    for ax, result in zip(axes[0], results):
        dx, dy = result.misalignment_E[:2]
        dtheta = result.misalignment[2]
        ax.plot(*_outline(fastener.socket_across_flats, np.zeros(2), 0.0).T, color="0.5", lw=1.5, label="socket opening")
        ax.plot(*_outline(fastener.head_across_flats, -np.array([dx, dy]), -dtheta).T, color="C0", lw=2, label="head")
        tilts = np.asarray(result.scan[1:]).reshape(SCAN_DIRECTIONS, 3)
        found = np.isfinite(tilts[:, :2]).all(axis=1)
        ax.scatter(tilts[found, 0] * 1e3, tilts[found, 1] * 1e3, color="C3", zorder=3, label="contact per tilt")
        for k in np.flatnonzero(found):
            ax.annotate(str(k), tilts[k, :2] * 1e3, textcoords="offset points", xytext=(4, 4), fontsize=8, color="C3")
        ax.plot(0, 0, "k+", ms=10)
        ax.set_title(f"d_E ({dx * 1e3:+.0f}, {dy * 1e3:+.0f}) mm, {np.degrees(dtheta):+.0f} deg", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlabel("x_E (mm)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("y_E (mm)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8)
    fig.suptitle("Tilt scan: where the contact sits under each tilt, over the head's outline", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return _save(fig, path, tight=False)


def plot_offsets_by_descents(results: dict[str, dict[str, list]], path: str | Path, max_attempts: int = 10) -> Path:
    """Each trial's initial x-y estimate error (in W), coloured by the descents it took; a
    failure is a black cross. ``results`` is method -> task -> TrialResults: one row of
    panels per method, one column per task."""
    methods = list(results)
    tasks = list(next(iter(results.values())))
    fig, axes = plt.subplots(len(methods), len(tasks), figsize=(3.6 * len(tasks) + 1.0, 3.4 * len(methods)), squeeze=False,
                             layout="constrained")
    scale = None
    for i, method in enumerate(methods):
        for j, task in enumerate(tasks):
            ax, trials = axes[i][j], results[method].get(task, [])
            error = np.array([np.subtract(r.initial_estimate, r.true_pose)[:2] for r in trials]).reshape(-1, 2) * 1e3
            ok = np.array([r.success for r in trials], dtype=bool)
            descents = np.array([r.attempts for r in trials])
            if ok.any():
                scale = ax.scatter(error[ok, 0], error[ok, 1], c=descents[ok], cmap="viridis", vmin=1, vmax=max_attempts, s=14)
            if (~ok).any():
                ax.scatter(error[~ok, 0], error[~ok, 1], marker="x", color="k", s=14, label="failed")
                ax.legend(loc="lower left", fontsize=7)
            ax.set_title(f"{method}, {task}: {int(ok.sum())}/{len(trials)} fastened", fontsize=9)
            reach = max(16.0, float(np.abs(error).max()) + 1.0) if len(error) else 16.0
            ax.set_xlim(-reach, reach)
            ax.set_ylim(-reach, reach)
            ax.set_aspect("equal")
            ax.grid(alpha=0.3)
            ax.set_xlabel("estimate error x (mm)")
            if j == 0:
                ax.set_ylabel("estimate error y (mm)")
    if scale is not None:
        fig.colorbar(scale, ax=axes, shrink=0.8, label="descents to engage")
    return _save(fig, path, tight=False)


def plot_descent_histogram(results: dict[str, dict[str, list]], path: str | Path, max_attempts: int = 10) -> Path:
    """Trials by the descent that engaged, per method and task; failures in the last bin."""
    methods = list(results)
    tasks = list(next(iter(results.values())))
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.8 * len(tasks), 3.2), squeeze=False, sharey=True)
    bins = np.arange(1, max_attempts + 3)
    width = 0.8 / len(methods)
    for j, task in enumerate(tasks):
        ax = axes[0][j]
        for i, method in enumerate(methods):
            trials = results[method].get(task, [])
            counts = np.zeros(len(bins) - 1)
            for r in trials:
                counts[(r.attempts if r.success else max_attempts + 1) - 1] += 1
            ax.bar(bins[:-1] + (i - (len(methods) - 1) / 2) * width, counts, width=width, label=method)
        ax.set_xticks(bins[:-1], [*map(str, bins[:-2]), "failed"], fontsize=7)
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("descents to engage")
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("trials")
    axes[0][0].legend(fontsize=7)
    return _save(fig, path)


def _save(fig, path: str | Path, tight: bool = True) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if tight:
        fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_robustness(points: Sequence[tuple[str, int, str, float, float, float]], path: str | Path) -> Path:
    """Success against perturbation level, one panel per perturbation, a line per method.
    ``points``: (perturbation, level 1 = realistic or 2 = twice, method, success, low, high)."""
    names = list(dict.fromkeys(p[0] for p in points))
    columns = min(4, max(1, len(names)))
    rows = (len(names) + columns - 1) // columns
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 2.6 * rows), squeeze=False, sharey=True)
    for ax, name in zip(axes.ravel(), names):
        for method in dict.fromkeys(p[2] for p in points):
            mine = sorted((p for p in points if p[0] == name and p[2] == method), key=lambda p: p[1])
            if not mine:
                continue
            levels = [p[1] for p in mine]
            success = np.array([p[3] for p in mine]) * 100
            errors = np.maximum(np.array([[p[3] - p[4], p[5] - p[3]] for p in mine]).T * 100, 0.0)  # rounding at 0 and 100 %
            ax.errorbar(levels, success, yerr=errors, marker="o", capsize=3, label=method)
        ax.set_title(name, fontsize=9)
        ax.set_xticks([1, 2], ["realistic", "twice"])
        ax.set_xlim(0.5, 2.5)
        ax.set_ylim(-5, 105)
        ax.axhline(99, color="grey", lw=0.6, ls="--")
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    axes[0, 0].set_ylabel("success (%)")
    axes[0, 0].legend(fontsize=7)
    return _save(fig, path)
