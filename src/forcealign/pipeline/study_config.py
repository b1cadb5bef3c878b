"""The x-y study's config (``forcealign xy-study``, ``pipeline.xy_study``): what it trains and
evaluates. Apart from the study itself, so that a reproduction's scales and the CLI can
check one without loading what the study runs."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from forcealign.data.plan import ORDER_SEED
from forcealign.data.spec import StrictModel
from forcealign.fasten.config import FasteningConfig

PAPER_INPUTS = ("wrench", "q", "tip_position", "tip_quaternion")
Size = int | Literal["all"]


class XyStudyConfig(StrictModel):
    """What the study runs. Sizes are sample counts of the training set, or ``all``."""

    task: str | None = Field(
        None,
        description=(
            "the uniform task (presets/tasks.yaml), of the data's screw-pose kind; None: the task named by that kind "
            "(xy or xyt). Its grid twin is derived from the data"
        ),
    )
    sizes: tuple[Size, ...] = Field((3000, 10000, 30000, "all"), min_length=1, description="learning-curve points")
    ablation_size: Size = Field("all", description="where the input ablations are trained")
    ablations: dict[str, tuple[str, ...]] = Field(
        default_factory=lambda: {"wrench only": ("wrench",), "wrench + joint angles": ("wrench", "q")},
        description="label -> inputs; the paper's full input is the curve's own row at ablation_size",
    )
    training: str = Field("unfixed", description="training preset: the paper's 1000 epochs for unfixed screws")
    training_overrides: tuple[str, ...] = Field((), description="dotted overrides, e.g. epochs=50 for a quick look")
    ensemble: int = Field(1, ge=1, le=64, description="networks per model")
    trials: int = Field(200, ge=1, le=100_000, description="fastening trials per model and task (the paper ran 200)")
    seed: int = Field(0, ge=0, lt=2**32, description="of the trials")
    subset_seed: int = Field(ORDER_SEED, ge=0, lt=2**32, description="of the nested subsets; the default is collection's order")
    ceiling_ks: tuple[int, ...] = Field((1, 2, 4, 8, 16), min_length=1)
    ceiling_noise: tuple[float, float] | None = Field(
        (0.05, 0.002),
        description=(
            "N, N m: per-axis standard deviation of the force and torque noise the ceiling is measured "
            "again with (None: exact readings only). The order of a wrist F/T sensor's noise on an iiwa "
            "(ATI Gamma or Mini45, Robotiq FT 300: 0.05-0.1 N, a few mN m)"
        ),
    )
    fastening: FasteningConfig = Field(default_factory=FasteningConfig, description="the loop every trial runs")

    @field_validator("sizes")
    @classmethod
    def _sizes(cls, value: tuple[Size, ...]) -> tuple[Size, ...]:
        if any(isinstance(n, int) and n < 2 for n in value):
            raise ValueError(f"sizes = {list(value)}: each must be 'all' or an integer >= 2")
        return value
