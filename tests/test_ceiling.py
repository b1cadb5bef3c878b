"""The single-wrench ceiling: what leave-one-out nearest neighbours can and cannot recover."""

from __future__ import annotations

import numpy as np
import pytest

from forcealign.learn.ceiling import knn_ceiling, thinned_ceilings

CLEARANCE = 0.00075


def _grid(step: float = 0.0005, half: float = 0.01) -> np.ndarray:
    axis = np.arange(-half, half + step / 2, step)
    x, y = np.meshgrid(axis, axis)
    return np.column_stack([x.ravel(), y.ravel(), np.zeros(x.size)])


def test_an_informative_wrench_is_recovered_to_the_sample_spacing():
    misalignment = _grid()
    wrench = np.column_stack([misalignment[:, 0] * 40, misalignment[:, 1] * -30, np.full(len(misalignment), 11.0)])
    ceiling = knn_ceiling(wrench, misalignment, CLEARANCE, ks=(1, 4))
    assert ceiling.spacing_mm == pytest.approx(0.5)
    one = ceiling.rows[0]
    assert one.k == 1 and one.median_error_mm == pytest.approx(0.5) and one.within_clearance == 1.0
    assert ceiling.best.k == 4 and ceiling.best.median_error_mm < 0.1  # four neighbours interpolate a smooth map


def test_a_wrench_that_only_knows_the_direction_cannot_tell_the_distance():
    misalignment = _grid()
    angle = np.arctan2(misalignment[:, 1], misalignment[:, 0])
    wrench = np.column_stack([np.cos(angle), np.sin(angle), np.full(len(misalignment), 11.0)])
    ceiling = knn_ceiling(wrench, misalignment, CLEARANCE, ks=(1, 8))
    assert ceiling.best.median_error_mm > 2.0 and ceiling.best.within_clearance < 0.25


def test_sensor_noise_is_seeded_and_costs_information():
    misalignment = _grid()
    wrench = np.column_stack([misalignment[:, 0] * 40, misalignment[:, 1] * -30, np.full(len(misalignment), 11.0)])
    exact = knn_ceiling(wrench, misalignment, CLEARANCE, ks=(1, 4))
    noisy = knn_ceiling(wrench, misalignment, CLEARANCE, ks=(1, 4), noise_std=(0.05, 0.05, 0.05), seed=3)
    assert noisy == knn_ceiling(wrench, misalignment, CLEARANCE, ks=(1, 4), noise_std=(0.05, 0.05, 0.05), seed=3)
    assert noisy.noise_std == (0.05, 0.05, 0.05) and exact.noise_std is None
    assert noisy.best.median_error_mm > 1.5 * exact.best.median_error_mm
    with pytest.raises(ValueError, match="noise_std has 2 values for 3 input columns"):
        knn_ceiling(wrench, misalignment, CLEARANCE, noise_std=(0.1, 0.1))
    with pytest.raises(ValueError, match="each k must be in"):
        knn_ceiling(wrench[:5], misalignment[:5], CLEARANCE, ks=(8,))


def test_a_sparser_reference_grid_loses_accuracy_in_proportion():
    misalignment = _grid()
    angle = np.arctan2(misalignment[:, 1], misalignment[:, 0])
    # Informative, but not linear: no neighbour average recovers it exactly.
    wrench = np.column_stack([np.cos(angle) * 3, np.sin(angle) * 3, np.hypot(misalignment[:, 0], misalignment[:, 1]) * 500])
    rows = thinned_ceilings(wrench, misalignment, CLEARANCE, steps=(2, 4))
    assert [r.spacing_mm for r in rows] == pytest.approx([1.0, 2.0])
    assert rows[0].references == 21**2 and rows[1].references == 11**2
    assert rows[1].best.median_error_mm > rows[0].best.median_error_mm
    with pytest.raises(ValueError, match="too few or all"):
        thinned_ceilings(wrench, misalignment, CLEARANCE, steps=(1,))
