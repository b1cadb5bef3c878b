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


def register_socket(
    plant: MultibodyPlant, tool: Body, fastener: FastenerConfig, contact: ContactConfig
) -> SocketGeometry:
    """A hex socket at the +z end of ``tool``: six walls and a hexagonal floor.

    The tool frame's origin is the sensor face and the socket tip is at
    z = bit_length; the socket's flats face 0, 60, ... 300 degrees about tool z.
    Without a chamfer each wall is a box; with one (``fastener.socket_chamfer``) each
    is a convex prism mitred at 30 degrees to meet its neighbours, its inner edge at
    the tip bevelled at 45 degrees.
    """
    props = compliant_properties(contact)
    tip = fastener.bit_length
    apothem = fastener.socket_across_flats / 2.0
    wall = fastener.socket_wall_thickness
    wall_height = fastener.socket_depth + FLOOR_THICKNESS
    # A box wall is long enough to close the outer corners; the overlap lies inside the next wall.
    wall_length = 2.0 * (apothem + wall) * math.tan(math.radians(30.0))
    ids: list[GeometryId] = []
    for k in range(6):
        angle = math.radians(60.0 * k)
        shape: Box | Convex
        if fastener.socket_chamfer > 0.0:
            # Its vertices are in the tool frame already.
            X_TW = RigidTransform()
            shape = Convex(chamfered_wall_vertices(apothem, wall, tip, wall_height, fastener.socket_chamfer, angle), f"socket_wall_{k}")
        else:
            X_TW = RigidTransform(
                RotationMatrix.MakeZRotation(angle),
                [
                    (apothem + wall / 2.0) * math.cos(angle),
                    (apothem + wall / 2.0) * math.sin(angle),
                    tip - wall_height / 2.0,
                ],
            )
            shape = Box(wall, wall_length, wall_height)
        ids.append(plant.RegisterCollisionGeometry(tool, X_TW, shape, f"socket_wall_{k}", props))
        plant.RegisterVisualGeometry(tool, X_TW, shape, f"socket_wall_{k}", DARK_STEEL)
    floor_top = tip - fastener.socket_depth
    floor = Convex(prism_vertices(2.0 * (apothem + wall), floor_top - FLOOR_THICKNESS, floor_top), "socket_floor")
    ids.append(plant.RegisterCollisionGeometry(tool, RigidTransform(), floor, "socket_floor", props))
    plant.RegisterVisualGeometry(tool, RigidTransform(), floor, "socket_floor", DARK_STEEL)
    shaft_length = floor_top - FLOOR_THICKNESS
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
    thickness = 0.04
    X_WS = RigidTransform(RollPitchYaw(0, 0, 0), [center_xy[0], center_xy[1], height - thickness / 2.0])
    shape = Box(0.3, 0.3, thickness)
    world = plant.world_body()
    surface_id = plant.RegisterCollisionGeometry(world, X_WS, shape, "work_surface", compliant_properties(contact))
    plant.RegisterVisualGeometry(world, X_WS, shape, "work_surface", SURFACE)
    return (surface_id,)
