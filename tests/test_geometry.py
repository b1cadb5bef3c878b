import math

import numpy as np
import pytest

from forcealign.geometry.hexagon import (
    circumradius,
    corners,
    head_fits_socket,
    rotational_tolerance,
    wrap_to_symmetry,
)
from forcealign.scenario import FastenerConfig

HEAD, SOCKET = 0.0143, 0.0158


def test_corners_lie_on_circumradius_and_flats_at_half_across_flats():
    c = corners(HEAD)
    assert np.allclose(np.linalg.norm(c, axis=1), circumradius(HEAD))
    assert np.allclose(np.max(c[:, 0]), HEAD / 2.0)  # the flat facing +x


def test_paper_geometry_tolerates_about_13_degrees_at_zero_offset():
    tolerance = rotational_tolerance(HEAD, SOCKET)
    assert math.degrees(tolerance) == pytest.approx(13.12, abs=0.05)
    assert head_fits_socket(HEAD, SOCKET, 0.0, 0.0, 0.99 * tolerance)
    assert not head_fits_socket(HEAD, SOCKET, 0.0, 0.0, 1.01 * tolerance)


def test_fit_is_symmetric_every_60_degrees():
    for dtheta in (0.05, 0.2, 0.4):
        assert head_fits_socket(HEAD, SOCKET, 0.0002, 0.0, dtheta) == head_fits_socket(
            HEAD, SOCKET, 0.0002, 0.0, dtheta + math.pi / 3.0
        )


def test_lateral_tolerance_is_half_the_clearance_along_a_flat_normal():
    half = (SOCKET - HEAD) / 2.0
    assert head_fits_socket(HEAD, SOCKET, 0.99 * half, 0.0, 0.0)
    assert not head_fits_socket(HEAD, SOCKET, 1.01 * half, 0.0, 0.0)


def test_wrap_to_symmetry_range():
    for angle in np.linspace(-4.0, 4.0, 41):
        wrapped = wrap_to_symmetry(angle)
        assert -math.pi / 6.0 <= wrapped < math.pi / 6.0
        assert math.isclose(math.remainder(angle - wrapped, math.pi / 3.0), 0.0, abs_tol=1e-12)


def test_default_fastener_is_the_papers():
    fastener = FastenerConfig()
    assert fastener.clearance == pytest.approx(0.0015)
    assert fastener.head_across_flats == pytest.approx(0.0143)
    assert fastener.shank_length == pytest.approx(0.01905)
