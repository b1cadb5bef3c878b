"""Fastening tasks (paper III-C, Table III): where the screw stands, and how wrong its estimate is.

A task draws, for trial i, a true screw pose (offsets from the scenario's
``scene.screw_pose`` in W, uniform over the axes its ``kind`` varies) and the
estimate's error (estimate = true + noise, as a dataset's misalignment). Trial i
depends only on ``(seed, i)``, so a resumed, partial or re-ordered run draws the
same trials, whatever the worker count.

Presets live in ``presets/tasks.yaml``; ranges a preset leaves out come from its
training dataset preset, so by default the screw envelope and the noise are the
ranges the model was trained on (dx, dy in [-15, 15] mm, dtheta in [-30, 30] deg).
"""

from __future__ import annotations

import math
from functools import cache
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from pydantic import Field, field_validator

from forcealign.data.presets import preset
from forcealign.data.spec import MAX_COUNT, Counts, DatasetSpec, MisalignmentSetSpec, PoseSetSpec, RangedModel, StrictModel
from forcealign.fasten.records import FasteningTrial
from forcealign.overrides import merge, read_mapping
from forcealign.scenario import PlanarPose, ScenarioConfig

TASKS_FILE = Path(__file__).parents[1] / "presets" / "tasks.yaml"

Range = tuple[float, float]
TaskKind = Literal["fixed", "xy", "xyt"]

# The data layer's defaults are the paper's ranges; a task starts from the same ones.
_POSES, _MISALIGNMENTS = PoseSetSpec(), MisalignmentSetSpec()


class ScrewPoseDistribution(RangedModel):
    """True screw poses: offsets from ``scene.screw_pose`` in W (m, m, rad) per varied axis,
    uniform over the ranges, or, with ``grid``, one of a grid's points, each equally likely."""

    _section = PoseSetSpec._section
    _range_limits = PoseSetSpec._range_limits

    kind: TaskKind = "fixed"
    x_range: Range = _POSES.x_range
    y_range: Range = _POSES.y_range
    theta_range: Range = _POSES.theta_range
    grid: Counts | None = Field(
        None,
        description=(
            "points per axis (x, y, theta) of a grid over the ranges, spaced as a grid dataset's screw "
            "poses (the ends included; one point is the middle): the trial's screw stands on one of them. "
            "None: uniform over the ranges. A task on a training set's own grid asks whether a model "
            "has learned the contact or only where the training screws stood."
        ),
    )

    @field_validator("grid")
    @classmethod
    def _grid(cls, value: Counts | None) -> Counts | None:
        if value is not None and any(n < 1 or n > MAX_COUNT for n in value):
            raise ValueError(f"screw_poses.grid = {value}: each count must be an integer in [1, {MAX_COUNT}]")
        return value

    @property
    def varied(self) -> tuple[bool, bool, bool]:
        return {"fixed": (False,) * 3, "xy": (True, True, False), "xyt": (True,) * 3}[self.kind]

    def offset(self, unit: np.ndarray) -> list[float]:
        """The offset for three uniform [0, 1) draws: the same draws give the uniform and the grid pose."""
        ranges = (self.x_range, self.y_range, self.theta_range)
        counts = self.grid or (0, 0, 0)
        offset = []
        for u, varied, (low, high), n in zip(unit, self.varied, ranges, counts):
            if not varied:
                offset.append(0.0)
            elif self.grid is None:
                offset.append(low + u * (high - low))
            else:
                step = min(int(u * n), n - 1)
                offset.append((low + high) / 2 if n == 1 else low + step * (high - low) / (n - 1))
        return offset


class NoiseDistribution(RangedModel):
    """The pose estimate's error in W: ``uniform`` over the ranges, or zero-mean ``normal`` with ``std``."""

    _section = "noise"
    _range_limits = MisalignmentSetSpec._range_limits

    distribution: Literal["uniform", "normal"] = "uniform"
    dx_range: Range = _MISALIGNMENTS.dx_range
    dy_range: Range = _MISALIGNMENTS.dy_range
    dtheta_range: Range = _MISALIGNMENTS.dtheta_range
    std: tuple[float, float, float] = Field(
        (0.005, 0.005, math.radians(10.0)), description="m, m, rad; the normal distribution only"
    )

    tail_fraction: float = Field(
        0.0, ge=0.0, le=0.5, description="share of trials whose x-y error lies beyond the ranges instead (a heavy tail)"
    )
    tail_range: Range = Field(
        (0.015, 0.025), description="m: a tail trial's x-y error has a magnitude uniform in this, in a uniform direction"
    )

    @field_validator("std")
    @classmethod
    def _std(cls, value: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(not math.isfinite(s) or s < 0.0 for s in value):
            raise ValueError(f"noise.std = {value}: each must be finite and >= 0")
        return value

    @field_validator("tail_range")
    @classmethod
    def _tail(cls, value: Range) -> Range:
        if not 0.0 <= value[0] <= value[1] <= 0.1:
            raise ValueError(f"noise.tail_range = {value}: need 0 <= low <= high <= 0.1 m")
        return value


class TaskDatasets(StrictModel):
    """Dataset presets a reproduction trains on and reports the unseen loss of (Table II)."""

    train: str
    unseen: str


class PaperResult(StrictModel):
    """The paper's Table III row."""

    row: str = Field(min_length=1, description="Table III's 'Screw Pose' label")
    success_rate: float = Field(ge=0.0, le=1.0)
    mean_attempts: float | None = Field(None, ge=1.0, description="None: no trial succeeded (N/A)")
    trials: int = Field(ge=1)


class TaskSpec(StrictModel):
    name: str = Field(min_length=1, max_length=100)
    description: str = ""
    screw_poses: ScrewPoseDistribution = ScrewPoseDistribution()
    noise: NoiseDistribution = NoiseDistribution()
    datasets: TaskDatasets | None = None
    training: str | None = Field(None, description="training preset name (presets/training.yaml)")
    paper: PaperResult | None = None

    def reproduced(self) -> tuple[TaskDatasets, str]:
        """The datasets ``forcealign reproduce`` collects for the task and its training preset."""
        if self.datasets is None or self.training is None:
            raise ValueError(f"task {self.name!r} names no datasets and training preset: a reproduction cannot train for it")
        return self.datasets, self.training

    def trial_fields(self) -> dict[str, Any]:
        """What the trials depend on (not the name, prose or the paper's numbers): a resume compares these."""
        return self.model_dump(mode="json", include={"screw_poses", "noise"})


@cache
def _entries(path: Path = TASKS_FILE) -> dict[str, dict]:
    return dict(yaml.safe_load(path.read_text())["tasks"])


def task_names() -> list[str]:
    return list(_entries())


def load_task(name_or_path: str | Path) -> TaskSpec:
    """A preset of ``presets/tasks.yaml`` by name, or a task YAML file."""
    entries = _entries()
    if str(name_or_path) in entries:
        name, entry = str(name_or_path), entries[str(name_or_path)]
    elif Path(name_or_path).is_file():
        name, entry = Path(name_or_path).stem, read_mapping(name_or_path, "task")
    else:
        raise ValueError(f"unknown task {str(name_or_path)!r}: not a file; the presets are {', '.join(entries)}")
    return TaskSpec.model_validate(merge(_training_ranges(entry), {"name": name, **entry}))


def _training_ranges(entry: dict) -> dict:
    """Ranges of the task's training dataset, the defaults its own entry may override."""
    train = (entry.get("datasets") or {}).get("train")
    if train is None:
        return {}
    spec = preset(train)
    poses, misalignments = spec.screw_poses, spec.misalignments
    return {
        "screw_poses": {"x_range": poses.x_range, "y_range": poses.y_range, "theta_range": poses.theta_range},
        "noise": {
            "dx_range": misalignments.dx_range,
            "dy_range": misalignments.dy_range,
            "dtheta_range": misalignments.dtheta_range,
        },
    }


def on_training_grid(task: TaskSpec, spec: DatasetSpec) -> TaskSpec:
    """``task`` with its screws standing on the grid dataset ``spec``'s screw poses (its ranges and
    counts), the same noise: trial i then differs from ``task``'s trial i in the screw pose only."""
    if spec.sampling != "grid":
        raise ValueError(f"dataset {spec.name!r} samples its screw poses at random; only a grid has poses to stand on")
    poses = spec.screw_poses
    grid = {"kind": task.screw_poses.kind, "x_range": poses.x_range, "y_range": poses.y_range,
            "theta_range": poses.theta_range, "grid": poses.counts}
    return TaskSpec.model_validate({
        **task.model_dump(), "name": f"{task.name}-grid", "screw_poses": grid,
        "description": f"the screw on one of the {math.prod(poses.counts)} screw poses of {spec.name}'s grid, the noise of {task.name}",
    })


def make_trial(task: TaskSpec, trial_id: int, seed: int, nominal: PlanarPose) -> FasteningTrial:
    """Trial ``trial_id``: its own random stream, seeded by ``(seed, trial_id)`` alone."""
    rng = np.random.default_rng([seed, trial_id])
    # Every axis is drawn whether varied or not, so the noise stream is the same for every kind.
    offset = task.screw_poses.offset(rng.random(3))
    noise = task.noise
    if noise.distribution == "uniform":
        bounds = (noise.dx_range, noise.dy_range, noise.dtheta_range)
        error = [low + u * (high - low) for u, (low, high) in zip(rng.random(3), bounds)]
    else:
        error = list(rng.standard_normal(3) * np.asarray(noise.std))
    if noise.tail_fraction > 0.0:  # drawn after the rest, so the trials without a tail are unchanged
        tail, magnitude, direction = rng.random(3)
        if tail < noise.tail_fraction:
            r = noise.tail_range[0] + magnitude * (noise.tail_range[1] - noise.tail_range[0])
            error[:2] = [r * math.cos(2.0 * math.pi * direction), r * math.sin(2.0 * math.pi * direction)]
    true_pose = nominal + PlanarPose(x=float(offset[0]), y=float(offset[1]), theta=float(offset[2]))
    estimate = true_pose + PlanarPose(x=float(error[0]), y=float(error[1]), theta=float(error[2]))
    return FasteningTrial(trial_id=trial_id, true_pose=true_pose, estimate=estimate)


def make_trials(
    task: TaskSpec | str, count: int, seed: int, scenario: ScenarioConfig | None = None
) -> list[FasteningTrial]:
    """Trials 0 .. count - 1 of ``task`` around ``scenario.scene.screw_pose`` (default scenario if None)."""
    if count < 0:
        raise ValueError(f"count = {count} must be >= 0")
    if not 0 <= seed < 2**32:
        raise ValueError(f"seed = {seed} must be in [0, 2**32)")
    spec = load_task(task) if isinstance(task, str) else task
    nominal = (scenario or ScenarioConfig()).scene.screw_pose
    return [make_trial(spec, i, seed, nominal) for i in range(count)]
