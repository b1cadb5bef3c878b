"""What the fastening loop asks after each failed attempt: how far, and which way, it missed.

Anything with ``estimate(features) -> forcealign.learn.Estimate`` serves: a trained
:class:`forcealign.learn.MisalignmentModel`, or the two references below that check
the loop itself without learning. ``features`` holds one attempt's settled
``wrench``, ``q``, ``tip_position``, ``tip_quaternion`` and the controller's own
``estimated_pose``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from forcealign.learn import Estimate, load_model
from forcealign.scenario import PlanarPose


def _certain(mean: np.ndarray) -> Estimate:
    return Estimate(mean=mean, std=np.zeros(3), spread=np.float64(0.0), mahalanobis=np.float64(0.0), ood=np.bool_(False))


class OraclePredictor:
    """Returns the true misalignment. A test device: it is built from the true pose,
    which the controller itself never receives."""

    def __init__(self, true_pose: PlanarPose):
        self._true = np.array(true_pose.as_tuple())

    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate:
        return _certain(np.asarray(features["estimated_pose"], dtype=float) - self._true)


class ZeroPredictor:
    """Always says 'no misalignment': success then rests on the clearance alone."""

    def estimate(self, features: Mapping[str, np.ndarray]) -> Estimate:
        return _certain(np.zeros(3))


def learned_predictor(model_dir: str) -> object:
    """A trained model folder (``forcealign train --out``), schema-checked on load."""
    return load_model(model_dir)
