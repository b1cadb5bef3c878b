"""Learning the misalignment from contact (paper II-C, III-B).

Train with :func:`train`, load with :func:`load_model`, and call
``model.predict(features) -> (dx, dy, dtheta, spread)`` in the control loop.
``features`` maps the dataset's array names (``wrench``, ``q``,
``tip_position``, ``tip_quaternion``) to one sample's 1-D arrays or a batch.
"""

from forcealign.learn.config import TrainingConfig, load_training_config
from forcealign.learn.ensemble import Estimate, MisalignmentModel, Prediction
from forcealign.learn.errors import LearnError, ModelFileError, SchemaMismatchError
from forcealign.learn.features import FEATURES, FeatureSpec
from forcealign.learn.io import load_model, save_model
from forcealign.learn.report import TrainingReport
from forcealign.learn.train import train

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
    "train",
]
