"""Fastening tasks: presets, ranges, and trials that depend on (seed, trial id) alone."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from forcealign.data import preset
from forcealign.fasten.tasks import NoiseDistribution, ScrewPoseDistribution, TaskSpec, load_task, make_trials, task_names
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides


def _arrays(trials):
    true = np.array([t.true_pose.as_tuple() for t in trials])
    noise = np.array([t.estimate.as_tuple() for t in trials]) - true
    return true, noise


def test_the_presets_are_the_papers_three_cases_with_their_training_ranges():
    assert task_names() == ["fixed", "xy", "xyt", "xy-grid", "xyt-grid"]
    for name in ("fixed", "xy", "xyt"):
        task = load_task(name)
        train = preset(task.datasets.train)
        assert task.screw_poses.kind == train.screw_poses.kind == name
        assert (task.noise.dx_range, task.noise.dy_range, task.noise.dtheta_range) == train.misalignments.ranges
        assert task.noise.dx_range == (-0.015, 0.015) and task.noise.dtheta_range == pytest.approx((-math.pi / 6, math.pi / 6))
        assert task.screw_poses.x_range == (-0.05, 0.05)  # the 10 cm x 10 cm envelope
    assert load_task("fixed").paper.success_rate == 0.975 and load_task("xyt").paper.mean_attempts is None


_SIXTH = round(math.pi / 6, 9)


@pytest.mark.parametrize("name, poses", [
    ("xy-grid", {(x, y, 0.0) for x in (-0.05, 0.0, 0.05) for y in (-0.05, 0.0, 0.05)}),  # unfixed-xy-xyt-l9's 9
    ("xyt-grid", {(x, y, t) for x in (-0.05, 0.05) for y in (-0.05, 0.05) for t in (-_SIXTH, 0.0, _SIXTH)}),  # l12's 12
])
def test_a_grid_task_stands_every_screw_on_its_training_grid_with_the_uniform_tasks_noise(name, poses):
    grid, uniform = load_task(name), load_task(name.removesuffix("-grid"))
    assert grid.screw_poses.grid == preset(grid.datasets.train).screw_poses.counts
    nominal = np.array(ScenarioConfig().scene.screw_pose.as_tuple())
    true, noise = _arrays(make_trials(grid, 300, seed=4))
    offsets = {tuple(np.round(o, 9)) for o in true - nominal}
    assert offsets == poses
    _, uniform_noise = _arrays(make_trials(uniform, 300, seed=4))
    np.testing.assert_allclose(noise, uniform_noise)  # the same trials but for where the screw stands


def test_a_grid_needs_a_positive_count_on_every_axis():
    with pytest.raises(ValidationError, match="screw_poses.grid"):
        ScrewPoseDistribution(kind="xy", grid=(0, 3, 1))


@pytest.mark.parametrize("name", ["fixed", "xy", "xyt"])
def test_trials_stay_in_the_task_ranges(name):
    nominal = ScenarioConfig().scene.screw_pose
    true, noise = _arrays(make_trials(name, 400, seed=3))
    offset = true - np.array(nominal.as_tuple())
    varied = {"fixed": (False,) * 3, "xy": (True, True, False), "xyt": (True,) * 3}[name]
    for axis, (is_varied, limit) in enumerate(zip(varied, (0.05, 0.05, math.pi / 6))):
        if is_varied:
            assert np.all(np.abs(offset[:, axis]) <= limit) and np.ptp(offset[:, axis]) > 1.6 * limit
        else:
            assert np.all(offset[:, axis] == 0.0)
    assert np.all(np.abs(noise[:, :2]) <= 0.015 + 1e-12) and np.all(np.abs(noise[:, 2]) <= math.pi / 6 + 1e-12)
    assert np.ptp(noise[:, 0]) > 0.025  # spread over the range, not a point


def test_trial_i_depends_only_on_seed_and_i():
    ten = make_trials("xyt", 10, seed=5)
    assert make_trials("xyt", 10, seed=5) == ten
    assert make_trials("xyt", 4, seed=5) == ten[:4]  # a partial run draws the same trials
    assert [t.trial_id for t in ten] == list(range(10))
    assert make_trials("xyt", 10, seed=6) != ten
    assert len({t.estimate.x for t in ten}) == 10


def test_trials_are_placed_around_the_scenarios_screw_pose():
    scenario = apply_overrides(ScenarioConfig(), ["scene.screw_pose.x=0.6", "scene.screw_pose.y=0.1"])
    trial = make_trials("fixed", 1, seed=0, scenario=scenario)[0]
    assert trial.true_pose == PlanarPose(x=0.6, y=0.1)


def test_normal_noise_and_a_zero_width_range():
    task = TaskSpec(name="t", noise=NoiseDistribution(distribution="normal", std=(0.001, 0.002, 0.0)))
    _, noise = _arrays(make_trials(task, 2000, seed=0))
    np.testing.assert_allclose(noise[:, :2].std(axis=0), [0.001, 0.002], rtol=0.1)
    assert np.all(noise[:, 2] == 0.0)
    exact = TaskSpec(name="t", noise=NoiseDistribution(dx_range=(0.002, 0.002), dy_range=(0, 0), dtheta_range=(0, 0)))
    _, noise = _arrays(make_trials(exact, 3, seed=0))
    np.testing.assert_allclose(noise, [[0.002, 0.0, 0.0]] * 3)


def test_bad_tasks_are_refused():
    with pytest.raises(ValidationError, match="screw_poses.x_range"):
        ScrewPoseDistribution(x_range=(-0.2, 0.0))
    with pytest.raises(ValidationError, match="noise.std"):
        NoiseDistribution(std=(-1.0, 0.0, 0.0))
    with pytest.raises(ValidationError, match="extra"):
        TaskSpec.model_validate({"name": "t", "bogus": 1})
    with pytest.raises(ValueError, match="unknown task 'nope'.*fixed, xy, xyt"):
        load_task("nope")
    with pytest.raises(ValueError, match="count"):
        make_trials("fixed", -1, seed=0)


def test_a_task_file(tmp_path):
    path = tmp_path / "narrow.yaml"
    path.write_text("screw_poses: {kind: xy, x_range: [0.0, 0.01]}\nnoise: {dx_range: [-0.001, 0.001]}\n")
    task = load_task(path)
    assert task.name == "narrow" and task.screw_poses.x_range == (0.0, 0.01) and task.noise.dx_range == (-0.001, 0.001)
    assert task.noise.dy_range == (-0.015, 0.015)  # the defaults are the data layer's ranges
