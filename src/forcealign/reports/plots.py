"""The paper's Figure 2 (wrench over one episode) and Figure 3 (settled wrench vs offset)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: plots are files, never windows
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from forcealign.sim.episode import ProbeResult  # noqa: E402
from forcealign.sim.wrist_sensor import WRENCH_NAMES  # noqa: E402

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


def _save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
