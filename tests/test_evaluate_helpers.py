"""Shared pieces of the evaluation tests (no tests here). Predictor factories live in a
module, not a test body, because spawned workers import them by name."""

from __future__ import annotations

from dataclasses import dataclass

from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.predictors import ZeroPredictor
from forcealign.fasten.tasks import NoiseDistribution, TaskSpec
from forcealign.scenario import ScenarioConfig, apply_overrides

# About 0.09 core-s per attempt instead of 0.14: the default 20 ms step, a short descent and settle.
CHEAP = apply_overrides(ScenarioConfig(), ["probe.descent_duration=1.0", "probe.settle_duration=0.5"])
NOMINAL_X = CHEAP.scene.screw_pose.x
# Errors of +-2 mm: with no correction some trials engage at once (0.75 mm play per side) and the
# rest never do, so a run has both outcomes.
NEAR = TaskSpec(name="near", noise=NoiseDistribution(dx_range=(-0.002, 0.002), dy_range=(-0.002, 0.002),
                                                     dtheta_range=(-0.1, 0.1)))
SHORT = FasteningConfig(max_attempts=3)


@dataclass(frozen=True)
class ZeroFactory:
    def fingerprint(self) -> dict:
        return {"kind": "zero"}

    def __call__(self):
        return ZeroPredictor()


class _Raising:
    def estimate(self, features):
        # Decided by the features alone, so the same trials fail in any worker, in any order.
        if float(features["estimated_pose"][0]) > NOMINAL_X:
            raise RuntimeError("injected solver failure\nsecond line")
        return ZeroPredictor().estimate(features)


@dataclass(frozen=True)
class RaisingFactory:
    def fingerprint(self) -> dict:
        return {"kind": "raising"}

    def __call__(self):
        return _Raising()
