"""Sample plans: deterministic, id-stable, inside the spec's bounds."""

from __future__ import annotations

import numpy as np

from forcealign.data import DatasetSpec, MisalignmentSetSpec, PoseSetSpec, plan_samples, preset
from forcealign.scenario import ScenarioConfig

SCENARIO = ScenarioConfig()
NOMINAL = np.array(SCENARIO.scene.screw_pose.as_tuple())


def test_grid_is_screw_pose_major_linspace_products():
    spec = DatasetSpec(
        screw_poses=PoseSetSpec(kind="xy", counts=(2, 1, 1)),
        misalignments=MisalignmentSetSpec(counts=(3, 1, 2)),
    )
    plan = plan_samples(spec, SCENARIO)
    assert len(plan) == 12
    # One point on an axis is its middle; more are linspace between the bounds.
    np.testing.assert_array_equal(plan.misalignments[:6, 0], [-0.015, -0.015, 0.0, 0.0, 0.015, 0.015])
    np.testing.assert_array_equal(plan.misalignments[:6, 1], 0.0)
    np.testing.assert_allclose(plan.misalignments[:2, 2], [-np.pi / 6, np.pi / 6])
    np.testing.assert_array_equal(plan.misalignments[6:], plan.misalignments[:6])
    np.testing.assert_array_equal(plan.screw_poses[:6], np.tile(NOMINAL + [-0.05, 0.0, 0.0], (6, 1)))
    np.testing.assert_array_equal(plan.screw_poses[6:], np.tile(NOMINAL + [0.05, 0.0, 0.0], (6, 1)))
    request = plan.request(7)
    assert request.sample_id == 7
    assert request.screw_pose == tuple(plan.screw_poses[7]) and request.misalignment == tuple(plan.misalignments[7])


def test_random_plan_is_seeded_and_inside_the_bounds():
    spec = preset("unfixed-xy-xyt-s")
    first, again = plan_samples(spec, SCENARIO), plan_samples(spec, SCENARIO)
    np.testing.assert_array_equal(first.misalignments, again.misalignments)
    np.testing.assert_array_equal(first.screw_poses, again.screw_poses)
    other = plan_samples(spec.model_copy(update={"seed": spec.seed + 1}), SCENARIO)
    assert not np.array_equal(first.misalignments, other.misalignments)

    offsets = first.screw_poses - NOMINAL
    assert np.all(np.abs(offsets[:, :2]) <= 0.05)
    assert np.all(offsets[:, 2] == 0.0)  # kind xy: the angle stays exactly nominal
    assert len(np.unique(first.screw_poses, axis=0)) == 16
    assert np.all(np.abs(first.misalignments[:, :2]) <= 0.015)
    assert np.all(np.abs(first.misalignments[:, 2]) <= np.pi / 6)
    # Each pose gets its own misalignments, not one shared set.
    assert not np.array_equal(first.misalignments[:125], first.misalignments[125:250])


def test_fixed_pose_stays_nominal_under_random_sampling():
    plan = plan_samples(preset("fixed-xyt-s"), SCENARIO)
    assert len(plan) == 1331
    np.testing.assert_array_equal(plan.screw_poses, np.tile(NOMINAL, (1331, 1)))


def test_large_grid_plan_is_cheap_and_complete():
    plan = plan_samples(preset("unfixed-xyt-xyt-l"), SCENARIO)
    assert len(plan) == 270_000
    assert len(np.unique(plan.screw_poses, axis=0)) == 80
    assert len(np.unique(plan.misalignments, axis=0)) == 15**3


def test_random_order_prefixes_are_nested_uniform_subsets_of_a_grid():
    from forcealign.data.plan import random_order

    spec = preset("unfixed-xy-xyt-l9")
    plan = plan_samples(spec, SCENARIO)
    order = random_order(len(plan))
    assert np.array_equal(np.sort(order), np.arange(len(plan)))  # a permutation
    assert np.array_equal(order, random_order(len(plan)))  # seeded
    assert not np.array_equal(order, random_order(len(plan), seed=1))
    # A collection stopped after 1 % already has every screw pose, in near-equal shares
    # (plan order would have only the first pose).
    first = plan.screw_poses[order[: len(plan) // 100]]
    poses, counts = np.unique(first, axis=0, return_counts=True)
    assert len(poses) == 9 and counts.min() > 0.7 * counts.mean()
