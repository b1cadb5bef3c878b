"""Regular-hexagon facts used to build the head and socket and to reason about fit.

A hexagon of across-flats size ``s`` has apothem ``s/2`` and circumradius
``s / sqrt(3)``. Its frame has the flats' normals at 0, 60, ..., 300 degrees,
so corners lie at 30, 90, ..., 330 degrees.
"""

from __future__ import annotations

import math

import numpy as np

HEX_SYMMETRY = math.pi / 3.0


def circumradius(across_flats: float) -> float:
    return across_flats / math.sqrt(3.0)


def corners(across_flats: float) -> np.ndarray:
    """(6, 2) corner coordinates in the hexagon frame."""
    angles = np.deg2rad(30.0 + 60.0 * np.arange(6))
    return circumradius(across_flats) * np.column_stack([np.cos(angles), np.sin(angles)])


def prism_vertices(across_flats: float, z_bottom: float, z_top: float) -> np.ndarray:
    """(3, 12) vertices of a hexagonal prism, Drake's column-per-point layout."""
    xy = corners(across_flats)
    bottom = np.column_stack([xy, np.full(6, z_bottom)])
    top = np.column_stack([xy, np.full(6, z_top)])
    return np.vstack([bottom, top]).T


def wrap_to_symmetry(angle: float) -> float:
    """Angle reduced to [-30, 30) degrees: a hexagon looks the same every 60 degrees."""
    return (angle + HEX_SYMMETRY / 2.0) % HEX_SYMMETRY - HEX_SYMMETRY / 2.0


def head_fits_socket(
    head_across_flats: float, socket_across_flats: float, dx: float, dy: float, dtheta: float
) -> bool:
    """Whether the head's hexagon lies inside the socket's for a planar misalignment.

    ``(dx, dy, dtheta)`` is the socket relative to the head, in the head frame.
    Both are convex, so containment of the head's six corners decides it.
    """
    c, s = math.cos(dtheta), math.sin(dtheta)
    head_in_socket = (corners(head_across_flats) - np.array([dx, dy])) @ np.array([[c, -s], [s, c]])
    normals_angles = np.deg2rad(60.0 * np.arange(6))
    normals = np.column_stack([np.cos(normals_angles), np.sin(normals_angles)])
    return bool(np.all(head_in_socket @ normals.T <= socket_across_flats / 2.0))


def rotational_tolerance(head_across_flats: float, socket_across_flats: float) -> float:
    """Largest |dtheta| (rad) at zero offset for which the head still fits the socket."""
    ratio = (socket_across_flats / 2.0) / circumradius(head_across_flats)
    if ratio >= 1.0:
        return HEX_SYMMETRY / 2.0
    return math.radians(30.0) - math.acos(ratio)
