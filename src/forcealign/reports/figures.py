"""The paper's Figures 2-4 for a reproduction, drawn from a probe, a sweep and the training output."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from forcealign.learn.plots import CURVES_JSON
from forcealign.reports.plots import plot_sweep, plot_wrench_series
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.sim.episode import ProbeRequest, ProbeSimulator
from forcealign.sim.sweep import sweep

# Figure 2 shows "a misaligned screw"; 3 mm in x is a miss by twice the per-side clearance.
FIGURE2_MISALIGNMENT = PlanarPose(x=0.003)
# Figure 3's sweep: the training range in x, 11 points as the small sets' grids.
FIGURE3_RANGE, FIGURE3_STEPS = (-0.015, 0.015), 11


def probe_figures(scenario: ScenarioConfig, figure2: Path, figure3: Path) -> None:
    simulator = ProbeSimulator(scenario)  # built once for both figures
    plot_wrench_series(simulator.run(ProbeRequest(FIGURE2_MISALIGNMENT)), figure2)
    plot_sweep(sweep(simulator, "x", *FIGURE3_RANGE, FIGURE3_STEPS), "x", figure3)


def loss_figure(model_dirs: Mapping[str, Path], path: Path) -> Path:
    """Figure 4: one panel per task, every ensemble member's training and validation loss."""
    figure = Figure(figsize=(4.2 * len(model_dirs), 3.6), layout="constrained")
    FigureCanvasAgg(figure)  # a bare Figure, not pyplot: no global state
    for index, (task, directory) in enumerate(model_dirs.items(), start=1):
        axes = figure.add_subplot(1, len(model_dirs), index)
        members = json.loads((directory / CURVES_JSON).read_text())["members"]
        for member in members:
            colour = f"C{member['member'] % 10}"
            epochs = range(1, len(member["train"]) + 1)
            axes.plot(epochs, member["train"], color=colour, label=f"train {member['member']}")
            axes.plot(epochs, member["val"], color=colour, linestyle="--", label=f"validation {member['member']}")
        axes.set_yscale("log")
        axes.set_xlabel("epoch")
        axes.set_ylabel("loss, Eq. 3")
        axes.set_title(task)
        axes.grid(True, which="both", alpha=0.3)
        axes.legend(fontsize="x-small", ncol=2)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=110)
    return path
