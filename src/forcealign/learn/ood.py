"""Out-of-distribution scores and their calibration on validation inputs.

Two scores, each thresholded at ``margin * quantile`` of its validation values:

- spread: disagreement of the ensemble members, sqrt(sd_x^2 + sd_y^2 + r sd_theta^2),
  Eq. 3's metric applied to the members' deviations from their mean (the paper's
  use of ensembles);
- mahalanobis: distance of the normalised input from the training inputs under
  their (ridge-regularised) covariance.
"""

from __future__ import annotations

import numpy as np

WHITENER = "ood.whitener"


def fit_whitener(normalised_train_inputs: np.ndarray, ridge: float) -> np.ndarray:
    """L with L L^T = (cov + ridge I)^-1, so that |z L| is the Mahalanobis distance.

    Inputs are normalised on the training split, so their mean is zero and the
    distance is measured from it.
    """
    z = normalised_train_inputs
    covariance = z.T @ z / len(z) + ridge * np.eye(z.shape[1])
    return np.linalg.cholesky(np.linalg.inv(covariance))


def threshold(validation_scores: np.ndarray, quantile: float, margin: float) -> float:
    return float(margin * np.quantile(validation_scores, quantile))
