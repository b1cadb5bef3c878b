"""The paper's Figure 4 for a reproduction, drawn from the training's loss curves."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def loss_figure(curves: Mapping[str, Sequence[Mapping[str, Any]]], path: Path) -> Path:
    """Figure 4: one panel per task, every ensemble member's training and validation loss.
    ``curves``: task -> its members as ``learn.plots`` writes them ({"member", "train", "val"})."""
    figure = Figure(figsize=(4.2 * len(curves), 3.6), layout="constrained")
    FigureCanvasAgg(figure)  # a bare Figure, not pyplot: no global state
    for index, (task, members) in enumerate(curves.items(), start=1):
        axes = figure.add_subplot(1, len(curves), index)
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
