"""The hex head, the hex socket bit and the work surface, generated from the config.

Contact pairs: socket vs head and socket vs surface. Drake's strict hydroelastic
model needs one compliant side per pair; all three are compliant with the Table IV
modulus (see :func:`register_surface` for why the surface is too). The arm has no
collision geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    Box,
    Convex,
    Cylinder,
    GeometryId,
    ProximityProperties,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import Body

from forcealign.geometry.hexagon import prism_vertices
from forcealign.scenario import ContactConfig, FastenerConfig

STEEL = np.array([0.62, 0.64, 0.68, 1.0])
DARK_STEEL = np.array([0.35, 0.36, 0.38, 1.0])
SURFACE = np.array([0.55, 0.45, 0.35, 1.0])
SHAFT_RADIUS = 0.008
FLOOR_THICKNESS = 0.003
SURFACE_SIZE = (0.3, 0.3, 0.04)  # m: the work surface's slab, centred under the nominal screw


def compliant_properties(contact: ContactConfig) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=contact.hunt_crossley_dissipation,
        friction=CoulombFriction(contact.static_friction, contact.dynamic_friction),
        properties=props,
    )
    AddCompliantHydroelasticProperties(contact.resolution_hint, contact.hydroelastic_modulus, props)
    props.AddProperty("hydroelastic", "margin", contact.margin)
    return props


@dataclass(frozen=True)
class SocketGeometry:
    geometry_ids: tuple[GeometryId, ...]


@dataclass(frozen=True)
class SocketPiece:
    """One of the socket's seven collision pieces, in the tool frame: a box (``shape`` its
    full size, centred at ``p_TP`` and turned by ``yaw`` about tool z) or a convex prism
    (``shape`` its (3, N) vertices, in the tool frame)."""

    name: str
    shape: tuple[float, float, float] | np.ndarray
    p_TP: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw: float = 0.0  # rad

    @property
    def X_TP(self) -> RigidTransform:
        return RigidTransform(RotationMatrix.MakeZRotation(self.yaw), list(self.p_TP))


def socket_pieces(fastener: FastenerConfig) -> list[SocketPiece]:
    """The socket at the +z end of the tool: six walls and a hexagonal floor, the same in
    every engine. The tool frame's origin is the sensor face and the socket tip is at
    z = bit_length; the socket's flats face 0, 60, ... 300 degrees about tool z.
    Without a chamfer each wall is a box; with one (``fastener.socket_chamfer``) each
    is a convex prism mitred at 30 degrees to meet its neighbours, its inner edge at
    the tip bevelled at 45 degrees."""
    tip = fastener.bit_length
    apothem = fastener.socket_across_flats / 2.0
    wall = fastener.socket_wall_thickness
    wall_height = fastener.socket_depth + FLOOR_THICKNESS
    # A box wall is long enough to close the outer corners; the overlap lies inside the next wall.
    wall_length = 2.0 * (apothem + wall) * math.tan(math.radians(30.0))
    pieces = []
    for k in range(6):
        angle = math.radians(60.0 * k)
        if fastener.socket_chamfer > 0.0:
            vertices = chamfered_wall_vertices(apothem, wall, tip, wall_height, fastener.socket_chamfer, angle)
            pieces.append(SocketPiece(f"socket_wall_{k}", vertices))
        else:
            p_TP = ((apothem + wall / 2.0) * math.cos(angle), (apothem + wall / 2.0) * math.sin(angle), tip - wall_height / 2.0)
            pieces.append(SocketPiece(f"socket_wall_{k}", (wall, wall_length, wall_height), p_TP, angle))
    floor_top = tip - fastener.socket_depth
    floor = prism_vertices(2.0 * (apothem + wall), floor_top - FLOOR_THICKNESS, floor_top)
    return [*pieces, SocketPiece("socket_floor", floor)]


def surface_pose(center_xy: tuple[float, float], height: float) -> RigidTransform:
    """X_W of the work surface's slab (``SURFACE_SIZE``), its top face at ``height``."""
    return RigidTransform(RollPitchYaw(0, 0, 0), [center_xy[0], center_xy[1], height - SURFACE_SIZE[2] / 2.0])


def register_socket(
    plant: MultibodyPlant, tool: Body, fastener: FastenerConfig, contact: ContactConfig
) -> SocketGeometry:
    """A hex socket at the +z end of ``tool``: :func:`socket_pieces`, and a visual shaft."""
    props = compliant_properties(contact)
    ids: list[GeometryId] = []
    for piece in socket_pieces(fastener):
        shape = Box(*piece.shape) if isinstance(piece.shape, tuple) else Convex(piece.shape, piece.name)
        ids.append(plant.RegisterCollisionGeometry(tool, piece.X_TP, shape, piece.name, props))
        plant.RegisterVisualGeometry(tool, piece.X_TP, shape, piece.name, DARK_STEEL)
    shaft_length = fastener.bit_length - fastener.socket_depth - FLOOR_THICKNESS
    plant.RegisterVisualGeometry(
        tool,
        RigidTransform([0.0, 0.0, shaft_length / 2.0]),
        Cylinder(SHAFT_RADIUS, shaft_length),
        "shaft",
        STEEL,
    )
    return SocketGeometry(tuple(ids))


def chamfered_wall_vertices(apothem: float, wall: float, tip: float, height: float, chamfer: float, angle: float) -> np.ndarray:
    """(3, 10) vertices, in the tool frame, of the wall whose inner face is the flat at
    ``angle``: its cross-section (radius r, height z) swept along the flat between the
    30-degree mitres, so at radius r the wall spans r tan(30 deg) either side."""
    section = [
        (apothem, tip - height),
        (apothem + wall, tip - height),
        (apothem + wall, tip),
        (apothem + chamfer, tip),
        (apothem, tip - chamfer),
    ]
    half = math.tan(math.radians(30.0))
    c, s = math.cos(angle), math.sin(angle)
    points = [
        (r * c - side * r * half * s, r * s + side * r * half * c, z) for r, z in section for side in (-1.0, 1.0)
    ]
    return np.array(points).T


def register_screw(
    plant: MultibodyPlant, screw: Body, fastener: FastenerConfig, contact: ContactConfig
) -> tuple[GeometryId, ...]:
    """The hex head above the screw frame origin (on the surface), the shank below it."""
    head = Convex(prism_vertices(fastener.head_across_flats, 0.0, fastener.head_height), "screw_head")
    head_id = plant.RegisterCollisionGeometry(
        screw, RigidTransform(), head, "screw_head", compliant_properties(contact)
    )
    plant.RegisterVisualGeometry(screw, RigidTransform(), head, "screw_head", STEEL)
    plant.RegisterVisualGeometry(
        screw,
        RigidTransform([0.0, 0.0, -fastener.shank_length / 2.0]),
        Cylinder(fastener.shank_diameter / 2.0, fastener.shank_length),
        "screw_shank",
        STEEL,
    )
    return (head_id,)


def register_surface(
    plant: MultibodyPlant, center_xy: tuple[float, float], height: float, contact: ContactConfig
) -> tuple[GeometryId, ...]:
    """A slab whose top face is the work surface the screw stands in.

    Compliant like the head: a socket that misses the head lands here, and a rigid
    slab against the thin-walled socket made a contact so stiff that at a 10 ms step
    the landing bounced and spiked past 100 N (1 ms: under 20 N).
    """
    X_WS = surface_pose(center_xy, height)
    shape = Box(*SURFACE_SIZE)
    world = plant.world_body()
    surface_id = plant.RegisterCollisionGeometry(world, X_WS, shape, "work_surface", compliant_properties(contact))
    plant.RegisterVisualGeometry(world, X_WS, shape, "work_surface", SURFACE)
    return (surface_id,)
