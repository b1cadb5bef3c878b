"""Datasets of probe episodes: typed specs and the paper's presets, a deterministic
sample plan, parallel resumable collection (process pool or Ray), and a loader.

    spec = preset("fixed-xyt-s", scale=0.5)
    collect(spec, "data/fixed-s", workers=2)
    wrench = load_dataset("data/fixed-s").arrays(["wrench"])["wrench"]  # (N, 6)
"""

from forcealign.data.collect import CollectReport, collect
from forcealign.data.cost import measure_sample_cost
from forcealign.data.dataset import Dataset, load_dataset
from forcealign.data.errors import (
    CollectionError,
    DatasetError,
    DatasetFormatError,
    DatasetWriteError,
    ResumeMismatchError,
    SpecError,
)
from forcealign.data.plan import SamplePlan, SampleRequest, plan_samples
from forcealign.data.presets import PresetSummary, list_presets, preset, preset_names
from forcealign.data.schema import DETERMINISTIC_COLUMNS, FEATURES
from forcealign.data.spec import DatasetSpec, MisalignmentSetSpec, PoseSetSpec, load_spec

__all__ = [
    "DETERMINISTIC_COLUMNS",
    "FEATURES",
    "CollectReport",
    "CollectionError",
    "Dataset",
    "DatasetError",
    "DatasetFormatError",
    "DatasetSpec",
    "DatasetWriteError",
    "MisalignmentSetSpec",
    "PoseSetSpec",
    "PresetSummary",
    "ResumeMismatchError",
    "SamplePlan",
    "SampleRequest",
    "SpecError",
    "collect",
    "list_presets",
    "load_dataset",
    "load_spec",
    "measure_sample_cost",
    "plan_samples",
    "preset",
    "preset_names",
]
