"""The sample plan: a deterministic, ordered list of probe requests with stable ids.

Sample id = pose_index * misalignment_count + misalignment_index, so the plan is
screw-pose major and an id means the same request for the same spec whatever the
worker count, backend or resume history. Random sampling draws from one PCG64
stream seeded by the spec, in a fixed order (all poses, then all misalignments).

Collection visits the ids in ``random_order`` rather than plan order, so a partly
collected dataset is a uniform random subset of the plan (a 21^3 grid stopped halfway
covers all of it, not half the screw poses), and the first n ids of that order are the
nested random subsets a learning curve trains on.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from forcealign.data.spec import DatasetSpec, Range
from forcealign.scenario import ScenarioConfig

Triple = tuple[float, float, float]


@dataclass(frozen=True)
class SampleRequest:
    """One probe: the true screw pose in W and the estimate's error (dx, dy, dtheta) in W."""

    sample_id: int
    screw_pose: Triple
    misalignment: Triple


@dataclass(frozen=True)
class SamplePlan:
    screw_poses: np.ndarray  # (N, 3): x, y (m), theta (rad) in W
    misalignments: np.ndarray  # (N, 3): dx, dy (m), dtheta (rad) in W

    def __len__(self) -> int:
        return len(self.screw_poses)

    def request(self, sample_id: int) -> SampleRequest:
        return SampleRequest(
            sample_id=sample_id,
            screw_pose=tuple(float(v) for v in self.screw_poses[sample_id]),  # type: ignore[arg-type]
            misalignment=tuple(float(v) for v in self.misalignments[sample_id]),  # type: ignore[arg-type]
        )


# The order collection visits a plan in, and the default of learning-curve subsets.
ORDER_SEED = 0


def random_order(count: int, seed: int = ORDER_SEED) -> np.ndarray:
    """A seeded permutation of ``range(count)``: its prefixes are nested uniform random subsets."""
    return np.random.default_rng(seed).permutation(count)


def _grid_axis(count: int, bounds: Range) -> np.ndarray:
    low, high = bounds
    # One point means "this axis does not vary": take the middle, not np.linspace's low end.
    return np.array([(low + high) / 2]) if count == 1 else np.linspace(low, high, count)


def _grid(counts: tuple[int, int, int], ranges: tuple[Range, Range, Range]) -> np.ndarray:
    axes = [_grid_axis(n, r) for n, r in zip(counts, ranges)]
    return np.array(list(itertools.product(*axes)), dtype=float).reshape(-1, 3)


def _uniform(rng: np.random.Generator, shape: tuple[int, ...], ranges: tuple[Range, Range, Range]) -> np.ndarray:
    low = np.array([r[0] for r in ranges])
    high = np.array([r[1] for r in ranges])
    return low + (high - low) * rng.random((*shape, 3))


def plan_samples(spec: DatasetSpec, scenario: ScenarioConfig) -> SamplePlan:
    poses_spec, mis_spec = spec.screw_poses, spec.misalignments
    varied = np.array(poses_spec.varied_axes)
    n_poses, n_mis = spec.pose_count, spec.misalignment_count
    if spec.sampling == "grid":
        offsets = _grid(poses_spec.counts, poses_spec.ranges)
        misalignments = np.tile(_grid(mis_spec.counts, mis_spec.ranges), (n_poses, 1))
    else:
        rng = np.random.default_rng(spec.seed)
        offsets = _uniform(rng, (n_poses,), poses_spec.ranges)
        misalignments = _uniform(rng, (n_poses, n_mis), mis_spec.ranges).reshape(-1, 3)
    # A fixed axis is the nominal pose exactly, even when the others are drawn at random.
    offsets = np.where(varied, offsets, 0.0)
    nominal = np.array(scenario.scene.screw_pose.as_tuple())
    screw_poses = np.repeat(nominal + offsets, n_mis, axis=0)
    return SamplePlan(screw_poses=screw_poses, misalignments=misalignments)
