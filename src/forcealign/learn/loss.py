"""Paper Eq. 3: L = MSE(x) + MSE(y) + r MSE(theta), in m and rad.

The value is m^2 + r rad^2 (the paper's Table II labels it "m"); it is what
Table II reports, without the L2 term (that one lives in the optimiser, see
``fit.fit_network``). Here in numpy, for reports and inference; the training loss on
tensors is ``fit.misalignment_loss``.
"""

from __future__ import annotations

import numpy as np


def axis_weights(radius: float) -> np.ndarray:
    return np.array([1.0, 1.0, radius])


def misalignment_loss_np(prediction: np.ndarray, target: np.ndarray, radius: float) -> float:
    """Eq. 3 in float64, for reports."""
    return float(((prediction - target) ** 2).mean(axis=0) @ axis_weights(radius))


def baseline_loss(target: np.ndarray, radius: float) -> float:
    """Eq. 3 of always predicting the mean of ``target``: the loss a model must beat."""
    return float(target.var(axis=0) @ axis_weights(radius))

