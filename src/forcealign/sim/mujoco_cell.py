"""The probe cell in MuJoCo, generated from the same config as Drake's (``MjSpec``).

Nothing here is a second hand-kept model. The arm's kinematics, masses, inertias, joint
limits and damping are read from the controller's Drake model of the arm and tool
(:func:`forcealign.models.arm.build_control_plant`, itself parsed from our iiwa 7 SDF).
The socket's seven pieces, the hex head and the work surface come from the scenario's
fastener and scene fields, with the same shapes and poses as ``forcealign.sim.parts``.

Frames and names follow the Drake model: bodies ``iiwa_link_0`` ... ``iiwa_link_7`` and
``socket_bit`` (the tool, whose frame S is the sensor face), joints ``iiwa_joint_1`` ...
``iiwa_joint_7``; the wrist sensor is a force and a torque sensor at site ``wrist_ft``
(frame S), which read what the flange exerts on the tool and everything below it.

Contact: MuJoCo's soft constraints, one material for every pair (``MujocoConfig``),
its stiffness from the scenario's hydroelastic modulus; friction is the scenario's one
coefficient (the scenario refuses a dynamic one that differs); Drake's solver settings
(``scenario.DRAKE_ONLY_FIELDS``) are not read. The arm has no collision geometry, and the head and the surface do not collide with each other (the screw stands
in the surface by construction), as in Drake.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.tree import JointIndex, RevoluteJoint, SpatialInertia, WeldJoint

from forcealign.geometry.hexagon import prism_vertices
from forcealign.models.arm import ARM_JOINTS, FLANGE_OFFSET, build_control_plant, tool_inertia
from forcealign.scenario import FastenerConfig, ScenarioConfig, mujoco_timeconst
from forcealign.sim.parts import SURFACE_SIZE, socket_pieces, surface_pose
from forcealign.sim.world import ARM_LINKS

SENSOR_SITE = "wrist_ft"
TOOL_BODY = "socket_bit"
SCREW_BODY = "screw"
# Collision groups: the socket (tool) collides with the head and the surface, which
# ignore each other (contype/conaffinity bits).
_TOOL_BITS = (1, 2)  # contype, conaffinity
_WORLD_BITS = (2, 1)


@dataclass(frozen=True)
class MujocoCell:
    """A compiled cell and the indices the robot reads."""

    model: mujoco.MjModel
    qpos: np.ndarray  # the arm's qpos addresses, joint 1 first
    dof: np.ndarray  # the arm's dof addresses
    wrist_sensor: slice  # sensordata slice of the wrist force, then torque (site frame S)
    tool_body: int
    screw_body: int
    screw_foot_quat: np.ndarray  # wxyz: the screw's tilt about its foot (identity if upright)


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(R).reshape(9))
    return quat


@dataclass(frozen=True)
class _Link:
    """A body of the Drake model, as MuJoCo takes it: its pose in its parent with its joint
    at zero, its inertia about its centre of mass, and its joint (none for a weld)."""

    name: str
    parent: str
    p_PB: np.ndarray
    quat_PB: np.ndarray  # wxyz
    mass: float
    com: np.ndarray  # in the body frame
    inertia: np.ndarray  # (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) about the centre of mass
    joint: str | None = None
    joint_pos: np.ndarray | None = None
    axis: np.ndarray | None = None
    limits: tuple[float, float] = (0.0, 0.0)
    damping: float = 0.0


def _link(name: str, parent: str, X_PB: RigidTransform, inertia: SpatialInertia, joint=None) -> _Link:
    com = inertia.get_com()
    I_Bcm = inertia.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()
    fields: dict = {}
    if joint is not None:
        X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        fields = dict(
            joint=joint.name(),
            joint_pos=X_BM.translation(),
            axis=X_BM.rotation().matrix() @ joint.revolute_axis(),
            limits=(float(joint.position_lower_limits()[0]), float(joint.position_upper_limits()[0])),
            damping=float(joint.default_damping()),
        )
    return _Link(
        name=name, parent=parent, p_PB=X_PB.translation(), quat_PB=_quat_wxyz(X_PB.rotation().matrix()),
        mass=float(inertia.get_mass()), com=com, inertia=np.array([I_Bcm[0, 0], I_Bcm[1, 1], I_Bcm[2, 2], I_Bcm[0, 1], I_Bcm[0, 2], I_Bcm[1, 2]]),
        **fields,
    )


@lru_cache(maxsize=1)
def _drake_arm() -> tuple[tuple[_Link, ...], np.ndarray]:
    """The arm's links from the Drake model, parent first, and its gravity (m/s^2 in W).
    Read once per process: parsing the SDF costs ~0.1 s, and a realistic cell rebuilds
    the cell for every sample; the tool, which depends on the fastener, is left out."""
    plant, arm = build_control_plant(FastenerConfig())
    links = []
    for joint in (plant.get_joint(JointIndex(i)) for i in range(plant.num_joints())):
        child = joint.child_body()
        if child.index() == arm.tool.index():
            continue
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        X_BM = joint.frame_on_child().GetFixedPoseInBodyFrame()
        X_FM = joint.X_FM() if isinstance(joint, WeldJoint) else RigidTransform()
        X_PB = X_PF.multiply(X_FM).multiply(X_BM.inverse())
        links.append(_link(child.name(), joint.parent_body().name(), X_PB, child.default_spatial_inertia(),
                           joint if isinstance(joint, RevoluteJoint) else None))
    ordered: list[_Link] = []
    while len(ordered) < len(links):
        known = {"world", *(link.name for link in ordered)}
        ordered += [link for link in links if link not in ordered and link.parent in known]
    return tuple(ordered), plant.gravity_field().gravity_vector().copy()


def _add_arm(spec: mujoco.MjSpec, fastener: FastenerConfig, prefix: str = "") -> None:
    """The arm and the tool of ``fastener`` (welded at the sensor face below the flange),
    body by body, with the joints' axes, limits and damping, and a torque motor per joint
    (unclipped: the controller clips to the effort limits, as on the Drake plant). Every
    name starts with ``prefix`` (a model may hold several arms)."""
    links, _ = _drake_arm()
    tool = _link(TOOL_BODY, ARM_LINKS[-1], RigidTransform([0.0, 0.0, FLANGE_OFFSET]), tool_inertia(fastener))
    bodies = {"world": spec.worldbody}
    for link in (*links, tool):
        body = bodies[link.parent].add_body(
            name=prefix + link.name, pos=link.p_PB, quat=link.quat_PB, mass=link.mass, ipos=link.com, fullinertia=link.inertia,
        )
        bodies[link.name] = body
        if link.joint is not None:
            body.add_joint(
                name=prefix + link.joint, type=mujoco.mjtJoint.mjJNT_HINGE, pos=link.joint_pos, axis=link.axis,
                range=list(link.limits), limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=link.damping,
            )
            spec.add_actuator(name=prefix + link.joint, target=prefix + link.joint, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE)


def _contact(geom, config, friction: float, bits: tuple[int, int], timeconst: float) -> None:
    geom.contype, geom.conaffinity = bits
    geom.condim = 3
    geom.friction = [friction, 0.0, 0.0]
    geom.solref = [timeconst, config.solref_dampratio]
    geom.solimp = [config.solimp_dmin, config.solimp_dmax, config.solimp_width, 0.5, 2.0]
    geom.margin = 0.0


def _mesh(spec: mujoco.MjSpec, name: str, vertices: np.ndarray) -> str:
    """A convex mesh from (3, N) vertices (Drake's column-per-point layout)."""
    spec.add_mesh(name=name, uservert=np.asarray(vertices, dtype=float).T.reshape(-1).tolist())
    return name


def _arm_spec(name: str, fastener: FastenerConfig, arms: int = 1) -> mujoco.MjSpec:
    """A model named ``name`` holding ``arms`` arms with ``fastener``'s tool (:func:`_add_arm`;
    the first unprefixed, the others' names prefixed ``arm<k>/``), under Drake's gravity."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False  # joint ranges in rad, as everywhere in forcealign (MJCF's default is degrees)
    spec.option.gravity = _drake_arm()[1]
    for k in range(arms):
        _add_arm(spec, fastener, f"arm{k}/" if k else "")
    return spec


def build_cell(scenario: ScenarioConfig, screw_tilt: tuple[float, float] = (0.0, 0.0)) -> MujocoCell:
    """The cell of ``scenario`` (a drawn world's scenario for a perturbed trial): the arm
    and tool, the socket, the screw (upright, or tilted by ``screw_tilt`` about its foot,
    a rotation vector about W's x and y) and the work surface. The contact's stiffness
    follows the scenario's hydroelastic modulus (``scenario.mujoco_timeconst``)."""
    fastener, contact, config = scenario.fastener, scenario.contact, scenario.mujoco
    timeconst = mujoco_timeconst(config, contact.hydroelastic_modulus)
    spec = _arm_spec("forcealign_probe_cell", fastener)
    option = spec.option
    option.timestep = config.time_step
    option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    option.impratio = config.impratio
    # MuJoCo 4 finds several contacts per convex pair by default (multiccd), so a flat
    # face resting on a flat face is held at its corners, not at one point.
    friction = contact.static_friction

    tool = spec.body(TOOL_BODY)
    tool.add_site(name=SENSOR_SITE)
    spec.add_sensor(name="wrist_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=SENSOR_SITE)
    spec.add_sensor(name="wrist_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=mujoco.mjtObj.mjOBJ_SITE, objname=SENSOR_SITE)

    # The socket at the tool's +z end, the pieces Drake's has (forcealign.sim.parts).
    for piece in socket_pieces(fastener):
        if isinstance(piece.shape, tuple):
            geom = tool.add_geom(name=piece.name, type=mujoco.mjtGeom.mjGEOM_BOX, size=[side / 2.0 for side in piece.shape],
                                 pos=list(piece.p_TP), quat=[math.cos(piece.yaw / 2.0), 0.0, 0.0, math.sin(piece.yaw / 2.0)])
        else:
            geom = tool.add_geom(name=piece.name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=_mesh(spec, piece.name, piece.shape))
        _contact(geom, config, friction, _TOOL_BITS, timeconst)

    # The screw: its frame on the surface at the planar pose (set per episode in the
    # model's body_pos and body_quat), the head above it.
    screw = spec.worldbody.add_body(name=SCREW_BODY, pos=[0.0, 0.0, scenario.scene.surface_height])
    tilt = np.array([*screw_tilt, 0.0])
    angle = float(np.linalg.norm(tilt))
    foot_quat = np.array([1.0, 0.0, 0.0, 0.0])
    if angle > 0.0:
        mujoco.mju_axisAngle2Quat(foot_quat, tilt / angle, angle)
    head = prism_vertices(fastener.head_across_flats, 0.0, fastener.head_height)
    head_geom = screw.add_geom(name="screw_head", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=_mesh(spec, "screw_head", head))
    _contact(head_geom, config, friction, _WORLD_BITS, timeconst)

    nominal = scenario.scene.screw_pose
    X_WSurface = surface_pose((nominal.x, nominal.y), scenario.scene.surface_height)
    surface = spec.worldbody.add_geom(
        name="work_surface",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[side / 2.0 for side in SURFACE_SIZE],
        pos=X_WSurface.translation(),
    )
    _contact(surface, config, friction, _WORLD_BITS, timeconst)

    model = spec.compile()
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in ARM_JOINTS]
    force_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "wrist_force")
    torque_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "wrist_torque")
    force_at, torque_at = int(model.sensor_adr[force_id]), int(model.sensor_adr[torque_id])
    assert torque_at == force_at + 3, "the torque sensor follows the force sensor"
    return MujocoCell(
        model=model,
        qpos=np.array([model.jnt_qposadr[j] for j in joint_ids]),
        dof=np.array([model.jnt_dofadr[j] for j in joint_ids]),
        wrist_sensor=slice(force_at, force_at + 6),
        tool_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, TOOL_BODY),
        screw_body=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, SCREW_BODY),
        screw_foot_quat=foot_quat,
    )


@dataclass(frozen=True)
class ControlModel:
    """The controller's model of ``arms`` arms and their tools in MuJoCo (no world, no
    geometry; the arms stand in one place and do not touch), as Drake's control plant is:
    what the impedance law's mass matrix, Jacobian and bias come from for MuJoCo arms, so
    a drawn cell's link masses do not reach the controller. Arm k's coordinates are
    ``qpos[k * nv : (k + 1) * nv]`` (and the same in the dofs): the arms' trees are
    independent, so one arm's quantities are those a model of it alone gives."""

    model: mujoco.MjModel
    tool_bodies: np.ndarray  # arm k's tool body
    nv: int  # one arm's dofs


@lru_cache(maxsize=8)
def build_control_model(fastener: FastenerConfig, arms: int = 1) -> ControlModel:
    """``arms`` copies of the arm and ``fastener``'s tool as :func:`build_cell` builds them, nothing else."""
    model = _arm_spec("forcealign_control_model", fastener, arms).compile()
    nv = model.nv // arms
    joints = [[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, (f"arm{k}/" if k else "") + name) for name in ARM_JOINTS]
              for k in range(arms)]
    if model.nq != model.nv or [int(model.jnt_dofadr[j]) for arm in joints for j in arm] != list(range(model.nv)):
        raise RuntimeError("the control model's arms do not lie one after another in its coordinates")
    tools = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, (f"arm{k}/" if k else "") + TOOL_BODY) for k in range(arms)]
    return ControlModel(model, np.array(tools), nv)
