"""Confidence intervals for Table III: Wilson for the success rate, a bootstrap for mean attempts."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.special import ndtri

BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP_SEED = 0


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion.

    Chosen over the normal (Wald) interval because Table III's rates sit at 0 % and
    near 100 %, where Wald collapses to a zero-width interval.
    """
    if trials <= 0:
        raise ValueError(f"trials = {trials} must be > 0")
    if not 0 <= successes <= trials:
        raise ValueError(f"successes = {successes} must be in [0, {trials}]")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence} must be in (0, 1)")
    z = float(ndtri(0.5 + confidence / 2.0))  # the standard normal quantile, as scipy.stats.norm.ppf computes it
    p = successes / trials
    denominator = 1.0 + z * z / trials
    centre = (p + z * z / (2.0 * trials)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / trials + z * z / (4.0 * trials * trials)) / denominator
    # Clamp the rounding only: the exact interval always lies in [0, 1].
    return (max(0.0, centre - half), min(1.0, centre + half))


def bootstrap_mean_interval(
    values: Sequence[float],
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float] | None:
    """Percentile bootstrap interval of the mean; None for no values.

    A bootstrap rather than a t-interval: attempt counts are small integers piled
    up at 1 and bounded by the attempt limit, far from normal. The fixed seed makes
    the interval a pure function of the values, so a resumed evaluation reports the
    same one.
    """
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return None
    rng = np.random.default_rng(seed)
    means = data[rng.integers(0, data.size, size=(resamples, data.size))].mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    return (float(low), float(high))
