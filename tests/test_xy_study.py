"""The x-y study end to end on a tiny grid set: nested subsets, the grid task, resume, the ceiling."""

from __future__ import annotations

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest

from figure_checks import assert_figure
from forcealign.data import DatasetSpec, MisalignmentSetSpec, PoseSetSpec, collect, load_dataset
from forcealign.data.plan import random_order
from forcealign.evaluate import read_results
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.tasks import load_task, make_trials, on_training_grid
from forcealign.pipeline.xy_study import STAGES_FILE, STUDY_FILE, XyStudy, XyStudyConfig, load_wrench_map, run
from forcealign.reports.xy_study import _size_axis, write_study_report
from forcealign.scenario import ScenarioConfig
from test_data_helpers import write_fake_dataset

QUICK = ["probe.descent_duration=1.0", "probe.settle_duration=0.5"]
GRID = DatasetSpec(
    name="tiny-xy-grid", sampling="grid", overrides=QUICK,
    screw_poses=PoseSetSpec(kind="xy", counts=(2, 2, 1)),
    misalignments=MisalignmentSetSpec(counts=(3, 3, 2)),
)
MAP = DatasetSpec(
    name="tiny-map", sampling="grid", overrides=QUICK,
    misalignments=MisalignmentSetSpec(counts=(5, 5, 1), dtheta_range=(0.0, 0.0)),
)


def test_subsets_are_nested_and_follow_the_collection_order(tmp_path):
    write_fake_dataset(tmp_path / "grid", GRID)  # the subsets depend on the plan's order, not on the physics
    dataset = load_dataset(tmp_path / "grid")
    small, large = dataset.subset_of(10), dataset.subset_of(25)
    assert len(small) == 10 and len(large) == 25
    assert set(small.sample_ids) <= set(large.sample_ids)
    assert set(small.sample_ids) == set(random_order(len(dataset))[:10])
    assert "10 of seed-0 order" in small.label
    other = dataset.subset_of(10, seed=5)
    assert set(other.sample_ids) != set(small.sample_ids)
    with pytest.raises(Exception, match="holds 72"):
        dataset.subset_of(73)


def test_grid_task_puts_each_screw_on_a_training_pose_with_the_same_noise():
    uniform = load_task("xy")
    grid = on_training_grid(uniform, GRID)
    poses = {(round(x, 9), round(y, 9)) for x in (-0.05, 0.05) for y in (-0.05, 0.05)}
    a, b = make_trials(uniform, 40, 3), make_trials(grid, 40, 3)
    x0 = ScenarioConfig().scene.screw_pose
    seen = set()
    for u, g in zip(a, b):
        offset = (round(g.true_pose.x - x0.x, 9), round(g.true_pose.y - x0.y, 9))
        assert offset in poses
        seen.add(offset)
        assert g.estimate.x - g.true_pose.x == pytest.approx(u.estimate.x - u.true_pose.x)
        assert g.estimate.theta - g.true_pose.theta == pytest.approx(u.estimate.theta - u.true_pose.theta)
    assert seen == poses
    with pytest.raises(ValueError, match="at random"):
        on_training_grid(uniform, GRID.model_copy(update={"sampling": "random"}))


@pytest.mark.parametrize("row, data, grid_task", [("xy", "unfixed-xy-xyt-l9", "xy-grid"), ("xyt", "unfixed-xyt-xyt-l12", "xyt-grid")])
def test_each_rows_grid_task_is_the_studys_twin_of_its_study_set(row, data, grid_task):
    from forcealign.data.presets import preset

    spec = preset(data)
    assert spec.sampling == "grid" and spec.screw_poses.kind == row
    # The set the study of the x-y-theta row reads holds at least 30,000 probes.
    assert spec.sample_count >= (30_000 if row == "xyt" else 83_349)
    # The named grid task is the one the study derives from the set (tests/test_tasks.py checks its poses).
    derived = on_training_grid(load_task(row), spec)
    assert derived.name == grid_task and load_task(grid_task).trial_fields() == derived.trial_fields()


def test_the_study_reads_the_row_from_the_data_and_refuses_a_task_of_another_kind(tmp_path):
    from forcealign.pipeline.xy_study import _uniform_task

    xyt = GRID.model_copy(update={"name": "tiny-xyt-grid", "screw_poses": PoseSetSpec(kind="xyt", counts=(2, 1, 2))})
    assert _uniform_task(None, GRID, tmp_path).name == "xy" and _uniform_task(None, xyt, tmp_path).name == "xyt"
    write_fake_dataset(tmp_path / "xyt", xyt)
    with pytest.raises(ValueError, match="task 'xy' varies the screw in xy, the data .* in xyt"):
        run(data=tmp_path / "xyt", out=tmp_path / "study", study=XyStudyConfig(task="xy"), progress=False, log=None)
    with pytest.raises(ValueError, match="task 'xyt-grid' stands its screws on a grid"):
        run(data=tmp_path / "xyt", out=tmp_path / "study", study=XyStudyConfig(task="xyt-grid"), progress=False, log=None)
    fixed = GRID.model_copy(update={"name": "tiny-fixed", "screw_poses": PoseSetSpec(kind="fixed", counts=(1, 1, 1))})
    write_fake_dataset(tmp_path / "fixed", fixed)
    with pytest.raises(ValueError, match="its screw pose is fixed"):
        run(data=tmp_path / "fixed", out=tmp_path / "study", study=XyStudyConfig(), progress=False, log=None)
    assert not (tmp_path / "study").exists()  # refused before anything was written


# One model, two evaluations on a tiny x-y-theta grid (about 15 s): make test-slow runs it.
@pytest.mark.slow
def test_the_study_of_the_x_y_theta_row_stands_its_grid_screws_on_the_training_rotations(tmp_path):
    spec = GRID.model_copy(update={"name": "tiny-xyt-grid", "screw_poses": PoseSetSpec(kind="xyt", counts=(2, 1, 2))})
    assert collect(spec, tmp_path / "grid", workers=2, progress=False).complete
    config = XyStudyConfig(sizes=("all",), ablations={}, training_overrides=("epochs=3",), trials=3,
                           fastening=FasteningConfig(max_attempts=2))
    study = run(data=tmp_path / "grid", out=tmp_path, study=config, progress=False, log=None)
    assert study.uniform_task == "xyt" and study.grid_task == "xyt-grid" and [r.samples for r in study.curve] == [72]
    results = read_results(tmp_path / "models" / "n72" / "eval-xyt-grid")
    assert len(results) == 3
    trained_on = {tuple(np.round(p, 9)) for p in load_dataset(tmp_path / "grid").arrays(["screw_pose"])["screw_pose"]}
    assert {tuple(np.round(r.true_pose, 9)) for r in results.values()} <= trained_on
    markdown, _ = write_study_report(study, tmp_path, None)
    text = markdown.read_text()
    assert "The x-y-theta row, taken apart" in text and "The paper: 0 % success, no successful trial." in text


# Three models trained and six evaluations (about 40 s on 2 cores): make test-slow runs it.
@pytest.mark.slow
def test_study_runs_resumes_and_reports(tmp_path):
    grid = tmp_path / "grid"
    assert collect(GRID, grid, workers=2, progress=False).complete
    assert collect(MAP, tmp_path / "map", workers=2, progress=False).complete
    config = XyStudyConfig(
        sizes=(12, "all", 400), ablation_size="all", ablations={"wrench only": ("wrench",)},
        training_overrides=("epochs=3",), trials=2, ceiling_ks=(1, 2),
        fastening=FasteningConfig(max_attempts=2),
    )
    messages: list[str] = []
    study = run(data=grid, out=tmp_path, study=config, unseen=tmp_path / "map",
                wrench_map=tmp_path / "map", progress=False, log=messages.append)
    assert [r.samples for r in study.curve] == [12, 72]
    assert any("400 skipped" in m for m in messages)  # more than the set holds
    assert [r.inputs for r in study.ablations] == [("wrench",)]
    assert study.ablations[0].training.train.n + study.ablations[0].training.validation.n == 72
    for row in (*study.curve, *study.ablations):
        assert row.uniform.trials == row.grid.trials == 2
        assert row.uniform.task == "xy" and row.grid.task == "xy-grid"
    # The grid evaluation's screws stand on the training set's poses.
    results = read_results(tmp_path / "models" / "n72" / "eval-xy-grid")
    trained_on = {tuple(np.round(p[:2], 9)) for p in load_dataset(grid).arrays(["screw_pose"])["screw_pose"]}
    assert {(round(r.true_pose[0], 9), round(r.true_pose[1], 9)) for r in results.values()} <= trained_on
    assert study.ceiling is not None and study.ceiling.samples == 25 and len(study.ceiling.rows) == 2
    assert XyStudy.model_validate_json((tmp_path / STUDY_FILE).read_text()) == study

    again = run(data=grid, out=tmp_path, study=config, unseen=tmp_path / "map",
                wrench_map=tmp_path / "map", progress=False, log=None)
    stages = json.loads((tmp_path / STAGES_FILE).read_text())["stages"]
    assert all(stage["reused"] for stage in stages.values())
    assert again.curve == study.curve
    wrench_map = load_wrench_map(study)
    assert wrench_map.wrench.shape == (25, 6) and wrench_map.misalignment.shape == (25, 3)
    with pytest.raises(ValueError, match="load_wrench_map"):  # the report reads no dataset: it is given the map
        write_study_report(study, tmp_path, None)
    markdown, page = write_study_report(study, tmp_path, wrench_map)
    text = markdown.read_text()
    assert "Learning curve" in text and "Input ablation" in text
    assert "single-wrench" in text.lower() or "one settled wrench" in text
    for name in ("learning_curve", "wrench_map", "wrench_sweeps"):
        assert_figure(tmp_path / "figures" / f"{name}.png")
    assert page.read_text().count("data:image/png;base64") == 3


def test_the_learning_curves_size_axis_is_labelled_at_the_studys_sizes_only():
    sizes = np.array([3000, 10000, 30000, 83349])
    fig, ax = plt.subplots()
    ax.plot(sizes, [1.0, 2.0, 3.0, 4.0])
    _size_axis(ax, sizes)
    fig.canvas.draw()
    try:
        assert ax.get_xscale() == "log"
        assert [t.get_text() for t in ax.get_xticklabels()] == ["3,000", "10,000", "30,000", "83,349"]
        assert list(ax.get_xticks(minor=True)) == []  # no 4x10^3, 5x10^3, ... crowding the points
    finally:
        plt.close(fig)
