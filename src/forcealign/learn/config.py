"""Typed training configuration: every modelling and training choice is a field.

The defaults are the paper's network (II-C, III-B): inputs wrench + joint angles +
end-effector pose, 3 linear layers 200-200 with tanh, Xavier-uniform init, loss
Eq. 3 with an L2 term, Adam with ReduceLROnPlateau on the validation loss.
Where the paper is silent (learning rate, batch size, plateau schedule, L2
strength, split) the choice is documented on the field. Presets
(``presets/training.yaml``) only change epochs: 200 for a fixed screw pose,
1000 for unfixed poses.

Configs are frozen and reject unknown fields, so a typo in an override is an
error, never a silently ignored setting.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, field_validator

from forcealign.learn.features import FEATURES, TARGETS, Target
from forcealign.overrides import apply_dotted, merge, read_mapping
from forcealign.scenario import EngineName

PRESET_FILE = Path(__file__).parents[1] / "presets" / "training.yaml"

Activation = Literal["tanh", "relu", "gelu"]
OrientationEncoding = Literal["quaternion", "yaw", "yaw_sincos"]
OodDetector = Literal["spread", "mahalanobis"]


class _Config(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class NetworkConfig(_Config):
    """The MLP. ``hidden_layers=2`` gives the paper's 3 linear layers (in-200-200-3)."""

    width: int = Field(200, ge=1, le=4096, description="neurons per hidden layer")
    hidden_layers: int = Field(2, ge=1, le=16, description="hidden layers; linear layers = hidden_layers + 1")
    activation: Activation = "tanh"
    normalise_targets: bool = Field(
        True,
        description=(
            "the last layer predicts standardised (dx, dy, dtheta), mapped back with the training "
            "split's statistics before the loss. Eq. 3 is still computed in m and rad; this only "
            "rescales the output layer so Adam's per-step size (about lr) is not larger than "
            "millimetre targets. The paper normalises inputs and says nothing of outputs."
        ),
    )


def layer_shapes(config: NetworkConfig, n_inputs: int, n_outputs: int = 3) -> list[tuple[int, int]]:
    """(out, in) of each linear layer, in order."""
    sizes = [n_inputs] + [config.width] * config.hidden_layers + [n_outputs]
    return list(zip(sizes[1:], sizes[:-1]))


class FeatureConfig(_Config):
    """Network inputs, by the names of the dataset's arrays (see ``features.FEATURES``)."""

    inputs: tuple[str, ...] = Field(
        ("wrench", "q", "tip_position", "tip_quaternion"),
        description="paper II-C: settled contact wrench, joint angles, end-effector pose",
    )
    target: Target = Field(
        "misalignment",
        description="misalignment (in W, the paper's) or misalignment_E (in the estimate's frame, a scan's frame)",
    )
    orientation_encoding: OrientationEncoding = Field(
        "quaternion",
        description=(
            "how tip_quaternion enters the network. quaternion: wxyz (4), sign-aligned to the "
            "training set's mean orientation, because the recorder's w >= 0 rule flips the sign "
            "of a tool pointing down (w ~ 0) between samples. yaw: heading of the tool x axis in "
            "the world plane (1, rad). yaw_sincos: (sin, cos) of that heading (2)."
        ),
    )

    @field_validator("inputs")
    @classmethod
    def _known_unique(cls, value: tuple[str, ...]) -> tuple[str, ...]:
        unknown = [name for name in value if name not in FEATURES]
        if unknown:
            raise ValueError(f"unknown input feature(s) {unknown}; known: {sorted(FEATURES)}")
        targets = [name for name in value if name in TARGETS]
        if targets:
            raise ValueError(f"{targets}: a target and cannot be an input")
        if len(set(value)) != len(value) or not value:
            raise ValueError(f"inputs must be a non-empty list without repeats, got {list(value)}")
        return value


class LossConfig(_Config):
    """Eq. 3: MSE(x) + MSE(y) + r MSE(theta), plus L2."""

    radius: float = Field(
        0.00715,
        gt=0.0,
        lt=0.1,
        description=(
            "m; r of Eq. 3, the screw radius. Read as the head's inscribed radius, across-flats / 2 "
            "= 14.3 mm / 2 (the across-corners radius would be 8.26 mm)"
        ),
    )
    l2: float = Field(
        1e-6,
        ge=0.0,
        lt=1.0,
        description=(
            "L2 term added to the loss (paper II-C): l2 * baseline * sum of squared weights (biases "
            "excluded), where baseline is the Eq. 3 loss of predicting the training mean. Scaling "
            "by the baseline keeps one value meaningful whether misalignments span 1 mm or 15 mm. "
            "Applied as Adam's (coupled) weight decay 2 l2, which is that term's exact gradient."
        ),
    )


class OptimiserConfig(_Config):
    """Adam with ReduceLROnPlateau on the validation loss (paper III-B, ref. [16])."""

    lr: float = Field(1e-3, gt=0.0, lt=1.0, description="Adam's initial learning rate (PyTorch default)")
    batch_size: int = Field(64, ge=1, le=1_000_000, description="samples per step; the paper does not say")
    plateau_factor: float = Field(0.5, gt=0.0, lt=1.0, description="lr multiplier on a plateau; the paper does not say")
    plateau_patience: int = Field(10, ge=0, le=10_000, description="epochs without improvement before lowering lr")
    min_lr: float = Field(1e-6, ge=0.0, lt=1.0, description="floor for the plateau schedule")


class OodConfig(_Config):
    """Out-of-distribution flag, calibrated on the validation split.

    A score above ``margin`` times its ``quantile`` over validation inputs flags
    the input. ``spread`` is the ensemble's disagreement (needs 2+ members);
    ``mahalanobis`` is the distance of the normalised input from the training
    inputs, which also works for a single network and does not depend on
    untrained networks happening to disagree far from the data.
    """

    detectors: tuple[OodDetector, ...] = ("spread", "mahalanobis")
    quantile: float = Field(
        1.0,
        gt=0.0,
        le=1.0,
        description=(
            "of the validation scores; 1 is their maximum. The ensemble spread is heavy-tailed: on a "
            "729-probe grid the largest validation spread was 1.8x the 99th percentile, so a percentile "
            "flags in-distribution contacts (each a needless retry for the controller)"
        ),
    )
    margin: float = Field(1.25, ge=1.0, le=100.0, description="multiplier on the quantile, for inputs a little past it")
    ridge: float = Field(
        1e-2,
        gt=0.0,
        lt=10.0,
        description="added to the normalised-input covariance: joint angles and tip pose are nearly collinear",
    )


class TrainingConfig(_Config):
    """Everything a trained model depends on besides its data. The seed is part of it."""

    seed: int = Field(0, ge=0, lt=2**31, description="split, initialisation and shuffling; member k uses seed + k")
    epochs: int = Field(200, ge=1, le=100_000, description="paper: 200 (fixed screw) or 1000 (unfixed)")
    val_fraction: float = Field(0.2, gt=0.0, lt=1.0, description="share of samples held out for validation")
    ensemble: int = Field(1, ge=1, le=64, description="networks trained from seeds seed, seed + 1, ...")
    num_threads: int = Field(
        1, ge=1, le=256, description="torch CPU threads; fixed so results do not depend on the machine's core count"
    )
    engines: tuple[EngineName, ...] = Field(
        ("drake",),
        min_length=1,
        description=(
            "the physics engines whose datasets it may be trained on; more than one trains across engines "
            "(datasets otherwise alike), e.g. engines=[drake,mujoco]"
        ),
    )
    network: NetworkConfig = NetworkConfig()
    features: FeatureConfig = FeatureConfig()
    loss: LossConfig = LossConfig()
    optimiser: OptimiserConfig = OptimiserConfig()
    ood: OodConfig = OodConfig()


def load_training_config(
    preset: str | None = None, path: str | Path | None = None, overrides: list[str] | None = None
) -> TrainingConfig:
    """A preset from ``presets/training.yaml`` (or a YAML file), then ``a.b=value`` overrides."""
    data: dict[str, Any] = {}
    if preset is not None:
        presets = yaml.safe_load(PRESET_FILE.read_text()) or {}
        if preset not in presets:
            raise ValueError(f"unknown training preset {preset!r}; known: {sorted(presets)}")
        data = merge(data, presets[preset] or {})
    if path is not None:
        data = merge(data, read_mapping(path, "training config"))
    return TrainingConfig.model_validate(apply_dotted(data, overrides or [], "optimiser.lr=0.0005"))
