"""Fitting one network: Adam, ReduceLROnPlateau on the validation loss, Eq. 3 + L2."""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import torch

from forcealign.learn.config import TrainingConfig
from forcealign.learn.loss import axis_weights, baseline_loss
from forcealign.learn.model import MisalignmentMLP
from forcealign.progress import progress_bar


def misalignment_loss(prediction: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Eq. 3 on (N, 3) tensors of (dx, dy, dtheta) (``loss`` has it in numpy)."""
    return ((prediction - target).square().mean(dim=0) * weights).sum()


@dataclass
class History:
    """Per-epoch Eq. 3 losses (m and rad, no L2 term). ``train`` is the mean over
    the epoch's batches, as a training loop sees it; ``val`` is one pass after the epoch."""

    train: list[float] = field(default_factory=list)
    val: list[float] = field(default_factory=list)
    lr: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class Split:
    """Normalised inputs and physical targets (m, rad) of one train/validation split."""

    x_train: np.ndarray
    y_train: np.ndarray
    x_val: np.ndarray
    y_val: np.ndarray
    target_mean: np.ndarray
    target_std: np.ndarray


@contextmanager
def deterministic_torch(threads: int) -> Iterator[None]:
    """Deterministic kernels and a fixed thread count, restored afterwards."""
    previous_threads, previous_deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    torch.set_num_threads(threads)
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(previous_threads)
        torch.use_deterministic_algorithms(previous_deterministic)


def fit_network(
    split: Split, config: TrainingConfig, seed: int, progress: bool = False, label: str = ""
) -> tuple[MisalignmentMLP, History]:
    """Train one member. Everything random draws from ``seed``: the same seed gives the same weights."""
    torch.manual_seed(seed)  # xavier_uniform_ draws from the global generator
    shuffle = torch.Generator().manual_seed(seed)
    model = MisalignmentMLP(config.network, split.x_train.shape[1], split.y_train.shape[1])
    # The objective is Eq. 3 / baseline + l2 |W|^2: the same minimiser as Eq. 3 plus an L2
    # term, but O(1) whatever the data's scale, which Adam's eps assumes. Adam's coupled
    # weight_decay adds exactly the gradient of that term (2 l2 W); on the weights only.
    baseline = baseline_loss(split.y_train, config.loss.radius)
    decayed, biases = ([p for n, p in model.named_parameters() if n.endswith(kind)] for kind in ("weight", "bias"))
    optimiser = torch.optim.Adam(
        [{"params": decayed, "weight_decay": 2.0 * config.loss.l2}, {"params": biases, "weight_decay": 0.0}],
        lr=config.optimiser.lr,
        fused=True,  # one kernel for all parameters: a third faster per step than the default on CPU
    )
    scheduler = torch.optim.lr_scheduler.ReduceLROnPlateau(
        optimiser,
        mode="min",
        factor=config.optimiser.plateau_factor,
        patience=config.optimiser.plateau_patience,
        min_lr=config.optimiser.min_lr,
    )
    as_tensor = lambda a: torch.as_tensor(a, dtype=torch.float32)  # noqa: E731
    x_train, y_train, x_val, y_val = map(as_tensor, (split.x_train, split.y_train, split.x_val, split.y_val))
    mean, std = as_tensor(split.target_mean), as_tensor(split.target_std)
    weights = as_tensor(axis_weights(config.loss.radius))
    batch_size, n = config.optimiser.batch_size, len(x_train)
    history = History()
    bar = progress_bar(range(config.epochs), desc=label or "training", unit="epoch", enabled=progress, leave=False)
    for _ in bar:
        start, lr = time.perf_counter(), optimiser.param_groups[0]["lr"]
        total = 0.0
        for batch in torch.randperm(n, generator=shuffle).split(batch_size):
            prediction = model(x_train[batch]) * std + mean
            data_loss = misalignment_loss(prediction, y_train[batch], weights)
            optimiser.zero_grad(set_to_none=True)
            (data_loss / baseline).backward()
            optimiser.step()
            total += data_loss.item() * len(batch)
        with torch.no_grad():
            val_loss = misalignment_loss(model(x_val) * std + mean, y_val, weights).item()
        scheduler.step(val_loss)
        history.train.append(total / n)
        history.val.append(val_loss)
        history.lr.append(lr)
        history.seconds.append(time.perf_counter() - start)
        bar.set_postfix(train=f"{history.train[-1]:.3g}", val=f"{val_loss:.3g}", refresh=False)
    return model, history
