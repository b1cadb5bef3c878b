"""Loss curves (paper Fig. 4) as a PNG and as data (CSV, JSON)."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from forcealign.learn.fit import History

CURVES_CSV, CURVES_JSON, CURVES_PNG = "loss_curves.csv", "loss_curves.json", "loss_curves.png"


def write_curves(histories: Sequence[History], seeds: Sequence[int], directory: Path, title: str) -> dict[str, Path]:
    paths = {"csv": directory / CURVES_CSV, "json": directory / CURVES_JSON, "png": directory / CURVES_PNG}
    with paths["csv"].open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["member", "seed", "epoch", "train_loss", "val_loss", "lr", "seconds"])
        for member, (seed, h) in enumerate(zip(seeds, histories)):
            for epoch, row in enumerate(zip(h.train, h.val, h.lr, h.seconds), start=1):
                writer.writerow([member, seed, epoch, *(repr(v) for v in row)])
    curves = [
        {"member": m, "seed": s, "train": h.train, "val": h.val, "lr": h.lr, "seconds": h.seconds}
        for m, (s, h) in enumerate(zip(seeds, histories))
    ]
    paths["json"].write_text(json.dumps({"loss": "Eq. 3, m^2 + r rad^2", "members": curves}))
    _plot(histories, paths["png"], title)
    return paths


def _plot(histories: Sequence[History], path: Path, title: str) -> None:
    # A bare Figure, not pyplot: no global figure state, no GUI backend needed.
    figure = Figure(figsize=(6.4, 4.0), layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    for member, history in enumerate(histories):
        epochs = range(1, len(history.train) + 1)
        colour = f"C{member % 10}"
        suffix = f" (member {member})" if len(histories) > 1 else ""
        axes.plot(epochs, history.train, color=colour, label=f"train{suffix}")
        axes.plot(epochs, history.val, color=colour, linestyle="--", label=f"validation{suffix}")
    axes.set_yscale("log")
    axes.set_xlabel("epoch")
    axes.set_ylabel("loss, Eq. 3 (m$^2$ + r rad$^2$)")
    axes.set_title(title)
    axes.grid(True, which="both", alpha=0.3)
    axes.legend(fontsize="small", ncol=2 if len(histories) > 1 else 1)
    figure.savefig(path, dpi=120)
