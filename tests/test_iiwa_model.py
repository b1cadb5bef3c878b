"""Tests for forcealign's own KUKA LBR iiwa 7 R800 model (models/iiwa7/iiwa7.sdf).

The SDF is located relative to this file so that the test does not need the
``forcealign`` package to be importable.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.framework import DiagramBuilder

MODELS_DIR = Path(__file__).parents[1] / "src/forcealign/models"
SDF_PATH = MODELS_DIR / "iiwa7" / "iiwa7.sdf"
PACKAGE_URL = "package://forcealign_models/iiwa7/iiwa7.sdf"

JOINT_NAMES = [f"iiwa_joint_{i}" for i in range(1, 8)]
LINK_NAMES = [f"iiwa_link_{i}" for i in range(0, 8)]

POS_LIMIT_DEG = [170, 120, 170, 120, 170, 120, 175]
VEL_LIMIT_DEG_S = [98, 98, 100, 130, 140, 180, 180]
EFFORT_LIMIT_NM = [176, 176, 110, 110, 110, 40, 40]
DAMPING = 0.5

# Public per-link masses (Drake's iiwa7 model), links 0..7 [kg].
LINK_MASSES = [3.863, 2.7025, 2.7258, 3.175, 2.73, 1.69, 1.8, 0.4]
TOTAL_MASS = 19.0863

# Kinematics of the iiwa 7 R800 [m].
BASE_TO_J2 = 0.340
J2_TO_J4 = 0.400
J4_TO_J6 = 0.400
J6_TO_FLANGE = 0.126
FLANGE_IN_LINK7_Z = 0.045
LINK7_HEIGHT = BASE_TO_J2 + J2_TO_J4 + J4_TO_J6 + J6_TO_FLANGE - FLANGE_IN_LINK7_Z


def _build(weld: bool = True, scene_graph: bool = True):
    """Parse the model via the forcealign_models package and finalize."""
    if scene_graph:
        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    else:
        plant, sg = MultibodyPlant(time_step=0.0), None
    parser = Parser(plant)
    parser.package_map().Add("forcealign_models", str(MODELS_DIR))
    (model,) = parser.AddModels(url=PACKAGE_URL)
    if weld:
        plant.WeldFrames(
            plant.world_frame(), plant.GetFrameByName("iiwa_link_0", model)
        )
    plant.Finalize()
    return plant, sg, model


@pytest.fixture(scope="module")
def welded():
    plant, sg, model = _build()
    return plant, sg, model


def _fk(plant, model, q, body="iiwa_link_7"):
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, model, np.asarray(q, dtype=float))
    X_WB = plant.EvalBodyPoseInWorld(ctx, plant.GetBodyByName(body, model))
    return X_WB


def test_package_xml_names_the_package():
    pm = PackageMap.MakeEmpty()
    pm.PopulateFromFolder(str(MODELS_DIR))
    assert pm.Contains("forcealign_models")
    assert Path(pm.GetPath("forcealign_models")).resolve() == MODELS_DIR.resolve()
    root = ET.parse(MODELS_DIR / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "2"
    assert root.findtext("name") == "forcealign_models"


def test_file_is_self_contained():
    text = SDF_PATH.read_text()
    assert "package://drake_models" not in text
    assert "package://" not in text  # no external resources at all
    root = ET.parse(SDF_PATH).getroot()
    assert root.get("version") == "1.7"
    (model,) = root.findall("model")
    assert model.get("name") == "iiwa7"
    assert root.findall(".//collision") == []
    assert root.findall(".//mesh") == []
    assert root.findall(".//uri") == []
    # Not welded to the world inside the SDF.
    for joint in model.findall("joint"):
        assert joint.findtext("parent") != "world"
        assert joint.get("type") == "revolute"


def test_parses_by_file_path_too():
    plant = MultibodyPlant(time_step=0.0)
    (model,) = Parser(plant).AddModels(str(SDF_PATH))
    assert plant.GetModelInstanceName(model) == "iiwa7"


def test_links_and_revolute_joints(welded):
    plant, _, model = welded
    for name in LINK_NAMES:
        assert plant.HasBodyNamed(name, model)
    joints = [plant.get_joint(j) for j in plant.GetJointIndices(model)]
    revolute = [j for j in joints if isinstance(j, RevoluteJoint)]
    assert [j.name() for j in revolute] == JOINT_NAMES
    assert plant.num_positions(model) == 7
    assert plant.num_velocities(model) == 7
    for i, j in enumerate(revolute):
        assert j.parent_body().name() == f"iiwa_link_{i}"
        assert j.child_body().name() == f"iiwa_link_{i + 1}"
        # Axis is +z of the child link frame (joint frame == child frame).
        np.testing.assert_allclose(j.revolute_axis(), [0, 0, 1], atol=1e-12)
        X_CJ = j.frame_on_child().GetFixedPoseInBodyFrame()
        np.testing.assert_allclose(X_CJ.GetAsMatrix4(), np.eye(4), atol=1e-12)


def test_joint_limits_and_damping(welded):
    plant, _, model = welded
    for i, name in enumerate(JOINT_NAMES):
        j = plant.GetJointByName(name, model)
        p = math.radians(POS_LIMIT_DEG[i])
        v = math.radians(VEL_LIMIT_DEG_S[i])
        np.testing.assert_allclose(j.position_lower_limits(), [-p], rtol=1e-9)
        np.testing.assert_allclose(j.position_upper_limits(), [p], rtol=1e-9)
        np.testing.assert_allclose(j.velocity_lower_limits(), [-v], rtol=1e-9)
        np.testing.assert_allclose(j.velocity_upper_limits(), [v], rtol=1e-9)
        assert j.default_damping() == pytest.approx(DAMPING)
        act = plant.GetJointActuatorByName(name, model)
        assert act.joint().name() == name
        assert act.effort_limit() == pytest.approx(EFFORT_LIMIT_NM[i])
    assert plant.num_actuators(model) == 7


def test_masses(welded):
    plant, _, model = welded
    ctx = plant.CreateDefaultContext()
    for name, m in zip(LINK_NAMES, LINK_MASSES):
        assert plant.GetBodyByName(name, model).default_mass() == pytest.approx(m)
    total = plant.CalcTotalMass(ctx, [model])
    assert total == pytest.approx(TOTAL_MASS, rel=0.01)
    assert total == pytest.approx(sum(LINK_MASSES), rel=1e-9)


def test_spatial_inertias_physically_valid(welded):
    plant, _, model = welded
    ctx = plant.CreateDefaultContext()
    for name in LINK_NAMES:
        M = plant.GetBodyByName(name, model).CalcSpatialInertiaInBodyFrame(ctx)
        assert M.IsPhysicallyValid(), name
    # Spot-check a COM: link 3 COM (0, 0.0296, 0.1265) in its own frame.
    com3 = plant.GetBodyByName("iiwa_link_3", model).default_com()
    np.testing.assert_allclose(com3, [0, 0.0296, 0.1265], atol=1e-12)


def test_fk_straight_up_at_zero(welded):
    plant, _, model = welded
    X = _fk(plant, model, np.zeros(7))
    np.testing.assert_allclose(X.translation(), [0, 0, LINK7_HEIGHT], atol=1e-9)
    assert LINK7_HEIGHT == pytest.approx(1.221)
    np.testing.assert_allclose(X.rotation().matrix(), np.eye(3), atol=1e-9)
    flange = X.multiply(np.array([0, 0, FLANGE_IN_LINK7_Z]))
    np.testing.assert_allclose(flange, [0, 0, 1.266], atol=1e-9)
    # Joint-axis heights: links 2, 4, 6 sit on the A2, A4, A6 axes.
    for body, z in [
        ("iiwa_link_2", BASE_TO_J2),
        ("iiwa_link_4", BASE_TO_J2 + J2_TO_J4),
        ("iiwa_link_6", BASE_TO_J2 + J2_TO_J4 + J4_TO_J6),
    ]:
        p = _fk(plant, model, np.zeros(7), body).translation()
        np.testing.assert_allclose(p, [0, 0, z], atol=1e-9)


def test_joint_axes_in_world_at_zero(welded):
    # Drake's convention: A1,3,5,7 vertical (+z), A2,A6 along +y, A4 along -y.
    plant, _, model = welded
    expected = {1: [0, 0, 1], 2: [0, 1, 0], 3: [0, 0, 1], 4: [0, -1, 0],
                5: [0, 0, 1], 6: [0, 1, 0], 7: [0, 0, 1]}
    for i, axis in expected.items():
        R = _fk(plant, model, np.zeros(7), f"iiwa_link_{i}").rotation()
        np.testing.assert_allclose(R.col(2), axis, atol=1e-9)


def test_q2_plus_90deg_points_arm_along_plus_x(welded):
    plant, _, model = welded
    q = np.array([0, math.pi / 2, 0, 0, 0, 0, 0])
    X = _fk(plant, model, q)
    reach = LINK7_HEIGHT - BASE_TO_J2  # 0.881 m from the A2 axis
    np.testing.assert_allclose(X.translation(), [reach, 0, BASE_TO_J2], atol=1e-9)
    # Link-7 z (the flange normal) now points horizontally along world +x.
    np.testing.assert_allclose(X.rotation().col(2), [1, 0, 0], atol=1e-9)
    flange = X.multiply(np.array([0, 0, FLANGE_IN_LINK7_Z]))
    np.testing.assert_allclose(flange, [1.266 - BASE_TO_J2, 0, BASE_TO_J2], atol=1e-9)
    # Elbow bend: q4 = +90 deg with the rest straight folds the forearm to -x.
    X4 = _fk(plant, model, [0, 0, 0, math.pi / 2, 0, 0, 0])
    np.testing.assert_allclose(
        X4.translation(), [-(LINK7_HEIGHT - 0.74), 0, 0.74], atol=1e-9
    )


def test_no_collision_geometry_but_has_visuals(welded):
    plant, sg, model = welded
    inspector = sg.model_inspector()
    assert inspector.NumGeometriesWithRole(Role.kProximity) == 0
    assert plant.num_collision_geometries() == 0
    n_visual = 0
    for name in LINK_NAMES:
        body = plant.GetBodyByName(name, model)
        fid = plant.GetBodyFrameIdOrThrow(body.index())
        ids = inspector.GetGeometries(fid, Role.kIllustration)
        assert ids, f"{name} has no visual geometry"
        n_visual += len(ids)
        assert inspector.GetGeometries(fid, Role.kProximity) == []
    assert n_visual >= 8


def test_not_welded_in_sdf():
    plant, _, model = _build(weld=False, scene_graph=False)
    base = plant.GetBodyByName("iiwa_link_0", model)
    assert base.is_floating_base_body()
    assert plant.num_positions(model) == 7 + 7  # quaternion floating base + arm
