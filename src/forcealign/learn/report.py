"""The outcome of a training run: the Table II row and what it rests on."""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict

from forcealign.learn.loss import misalignment_loss_np

# Paper Table II: (train, validation, unseen) Eq. 3 losses, labelled "m" in the paper.
PAPER_TABLE_II = {
    "fixed screw pose": (2.64e-6, 4.84e-6, 2.00e-8),
    "unfixed (x-y) screw pose": (0.0051, 0.0048, 1.85e-5),
    "unfixed (x-y-theta) screw pose": (0.0034, 0.0035, 0.0071),
}


class _Record(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SplitMetrics(_Record):
    """One split's errors: Eq. 3 loss of the model and of predicting the training mean, per-axis RMSE."""

    n: int
    loss: float
    mean_predictor_loss: float
    rmse_dx_mm: float
    rmse_dy_mm: float
    rmse_dtheta_deg: float
    ood_fraction: float

    @classmethod
    def measure(
        cls, prediction: np.ndarray, target: np.ndarray, train_mean: np.ndarray, radius: float, ood: np.ndarray
    ) -> SplitMetrics:
        rmse = np.sqrt(((prediction - target) ** 2).mean(axis=0))
        return cls(
            n=len(target),
            loss=misalignment_loss_np(prediction, target, radius),
            mean_predictor_loss=misalignment_loss_np(np.broadcast_to(train_mean, target.shape), target, radius),
            rmse_dx_mm=float(rmse[0] * 1e3),
            rmse_dy_mm=float(rmse[1] * 1e3),
            rmse_dtheta_deg=float(math.degrees(rmse[2])),
            ood_fraction=float(ood.mean()),
        )


class MemberMetrics(_Record):
    seed: int
    train_loss: float
    val_loss: float


REPORT_FILE = "report.json"  # a model folder's TrainingReport


class TrainingReport(_Record):
    task: str
    model_dir: str
    ensemble: int
    epochs: int
    train: SplitMetrics
    validation: SplitMetrics
    unseen: SplitMetrics | None
    unseen_dropped: int | None
    members: tuple[MemberMetrics, ...]
    ood_thresholds: dict[str, float | None]
    seconds_per_epoch: float  # one member, mean over epochs
    training_seconds: float
    files: dict[str, str]

    def table_row(self) -> str:
        """The Table II row: Eq. 3 losses of the ensemble mean (a single network for K = 1)."""
        unseen = f"{self.unseen.loss:.3g}" if self.unseen is not None else "-"
        return f"| {self.task} | {self.train.loss:.3g} | {self.validation.loss:.3g} | {unseen} |"

    def table_markdown(self) -> str:
        header = [
            "Table II: Eq. 3 loss, m^2 + r rad^2 (the paper labels it m)",
            "",
            "| Task | Train loss | Validation loss | Unseen data loss |",
            "|---|---|---|---|",
            self.table_row(),
        ]
        paper = [f"| paper: {task} | {a:.3g} | {b:.3g} | {c:.3g} |" for task, (a, b, c) in PAPER_TABLE_II.items()]
        rows = [("train", self.train), ("validation", self.validation), ("unseen", self.unseen)]
        detail = [
            "",
            "| Split | n | loss | mean-predictor loss | RMSE dx (mm) | RMSE dy (mm) | RMSE dtheta (deg) "
            "| OOD flagged |",
            "|---|---|---|---|---|---|---|---|",
        ] + [
            f"| {name} | {m.n} | {m.loss:.3g} | {m.mean_predictor_loss:.3g} | {m.rmse_dx_mm:.3g} | "
            f"{m.rmse_dy_mm:.3g} | {m.rmse_dtheta_deg:.3g} | {m.ood_fraction:.1%} |"
            for name, m in rows
            if m is not None
        ]
        timing = [
            "",
            f"{self.ensemble} member(s) x {self.epochs} epochs; {self.seconds_per_epoch * 1e3:.1f} ms per epoch per "
            f"member, {self.training_seconds:.1f} s in all",
        ]
        return "\n".join(header + paper + detail + timing) + "\n"

