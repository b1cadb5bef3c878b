"""Learning the misalignment from contact (paper II-C, III-B).

Train with :func:`forcealign.learn.train.train`, load with :func:`load_model`, and call
``model.predict(features) -> (dx, dy, dtheta, spread)`` in the control loop.
``features`` maps the dataset's array names (``wrench``, ``q``,
``tip_position``, ``tip_quaternion``) to one sample's 1-D arrays or a batch.

Loading and running a trained model needs numpy alone: torch loads only with the
training modules (``train``, ``fit``, ``model``), which this package does not import,
so a controller on a robot, an evaluation worker or a CLI that refuses a bad option
never waits for it.
"""

from __future__ import annotations

from forcealign.learn.config import TrainingConfig, load_training_config
from forcealign.learn.ensemble import Estimate, MisalignmentModel, Prediction
from forcealign.learn.errors import LearnError, ModelFileError, SchemaMismatchError
from forcealign.learn.features import FEATURES, FeatureSpec
from forcealign.learn.io import load_model, save_model, training_scenario
from forcealign.learn.report import TrainingReport

__all__ = [
    "FEATURES",
    "Estimate",
    "FeatureSpec",
    "LearnError",
    "MisalignmentModel",
    "ModelFileError",
    "Prediction",
    "SchemaMismatchError",
    "TrainingConfig",
    "TrainingReport",
    "load_model",
    "load_training_config",
    "save_model",
    "training_scenario",
]
