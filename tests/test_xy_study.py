"""The x-y study end to end on a tiny grid set: nested subsets, the grid task, resume, the ceiling."""

from __future__ import annotations

import json

import numpy as np
import pytest

from forcealign.data import DatasetSpec, MisalignmentSetSpec, PoseSetSpec, collect, load_dataset
from forcealign.data.plan import random_order
from forcealign.evaluate import read_results
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.tasks import load_task, make_trials, on_training_grid
from forcealign.pipeline.xy_study import STAGES_FILE, XyStudyConfig, read_study, run
from forcealign.reports.xy_study import write_study_report
from forcealign.scenario import ScenarioConfig

QUICK = ["simulation.time_step=0.005", "probe.descent_duration=1.0", "probe.settle_duration=0.5"]
GRID = DatasetSpec(
    name="tiny-xy-grid", sampling="grid", overrides=QUICK,
    screw_poses=PoseSetSpec(kind="xy", counts=(2, 2, 1)),
    misalignments=MisalignmentSetSpec(counts=(3, 3, 2)),
)
MAP = DatasetSpec(
    name="tiny-map", sampling="grid", overrides=QUICK,
    misalignments=MisalignmentSetSpec(counts=(5, 5, 1), dtheta_range=(0.0, 0.0)),
)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("xy")
    assert collect(GRID, root / "grid", workers=2, progress=False).complete
    assert collect(MAP, root / "map", workers=2, progress=False).complete
    return root


def test_subsets_are_nested_and_follow_the_collection_order(folders):
    dataset = load_dataset(folders / "grid")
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


def test_study_runs_resumes_and_reports(folders, tmp_path):
    config = XyStudyConfig(
        sizes=(12, "all", 400), ablation_size="all", ablations={"wrench only": ("wrench",)},
        training_overrides=("epochs=3",), trials=2, ceiling_ks=(1, 2),
        fastening=FasteningConfig(max_attempts=2),
    )
    messages: list[str] = []
    study = run(data=folders / "grid", out=tmp_path, study=config, unseen=folders / "map",
                wrench_map=folders / "map", progress=False, log=messages.append)
    assert [r.samples for r in study.curve] == [12, 72]
    assert any("400 skipped" in m for m in messages)  # more than the set holds
    assert [r.inputs for r in study.ablations] == [("wrench",)]
    assert study.ablations[0].training.train.n + study.ablations[0].training.validation.n == 72
    for row in (*study.curve, *study.ablations):
        assert row.uniform.trials == row.grid.trials == 2
        assert row.uniform.task == "xy" and row.grid.task == "xy-grid"
    # The grid evaluation's screws stand on the training set's poses.
    results = read_results(tmp_path / "models" / "n72" / "eval-xy-grid")
    trained_on = {tuple(np.round(p[:2], 9)) for p in load_dataset(folders / "grid").arrays(["screw_pose"])["screw_pose"]}
    assert {(round(r.true_pose[0], 9), round(r.true_pose[1], 9)) for r in results.values()} <= trained_on
    assert study.ceiling is not None and study.ceiling.samples == 25 and len(study.ceiling.rows) == 2
    assert read_study(tmp_path) == study

    again = run(data=folders / "grid", out=tmp_path, study=config, unseen=folders / "map",
                wrench_map=folders / "map", progress=False, log=None)
    stages = json.loads((tmp_path / STAGES_FILE).read_text())["stages"]
    assert all(stage["reused"] for stage in stages.values())
    assert again.curve == study.curve
    markdown, page = write_study_report(study, tmp_path)
    text = markdown.read_text()
    assert "Learning curve" in text and "Input ablation" in text
    assert "single-wrench" in text.lower() or "one settled wrench" in text
    assert (tmp_path / "figures" / "learning_curve.png").stat().st_size > 1000
    assert (tmp_path / "figures" / "wrench_map.png").stat().st_size > 1000
    assert (tmp_path / "figures" / "wrench_sweeps.png").stat().st_size > 1000
    assert "data:image/png;base64" in page.read_text()
