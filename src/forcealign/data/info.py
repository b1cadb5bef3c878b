"""``info.json``: what a dataset folder holds and what made it, checked on every load."""

from __future__ import annotations

import json
import platform
import subprocess
from dataclasses import asdict
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError

import forcealign
from forcealign.data.errors import DatasetFormatError
from forcealign.data.schema import FEATURES
from forcealign.data.spec import DatasetSpec, StrictModel
from forcealign.provenance import FORMATS, package_version, simulation_code_hash
from forcealign.scenario import EngineName, ScenarioConfig

# Bump the version (provenance.FORMATS) when a reader of the old layout would misread the new one.
FORMAT, FORMAT_VERSION = FORMATS["dataset"].name, FORMATS["dataset"].version
INFO_FILE = "info.json"


class FeatureInfo(StrictModel):
    dtype: str
    shape: tuple[int, ...]
    unit: str
    frame: str
    description: str


class Versions(StrictModel):
    forcealign: str
    drake: str
    python: str
    numpy: str
    pyarrow: str
    mujoco: str = Field("", description="mujoco-core's version; empty in datasets made before the MuJoCo engine")
    simulation_code: str = Field(
        description="sha256 of the code a row depends on: the probe role in the dataset's engine, "
        "forcealign.provenance.role_files('probe', engine)"
    )


class Counts(StrictModel):
    planned: int = Field(ge=0)
    written: int = Field(0, ge=0, description="rows in shards")
    ok: int = Field(0, ge=0)
    failed: int = Field(0, ge=0)


class DatasetInfo(StrictModel):
    format: str
    format_version: int
    spec: DatasetSpec
    seed: int
    # A plain mapping, not a ScenarioConfig: a dataset must stay readable after the
    # scenario model gains or renames a field. Resuming compares it with the current one.
    scenario: dict[str, Any] = Field(description="the resolved scenario every sample ran in")
    features: dict[str, FeatureInfo]
    versions: Versions
    git_commit: str | None
    counts: Counts


def current_versions(engine: EngineName) -> Versions:
    """The versions a dataset simulated in ``engine`` records."""
    return Versions(
        forcealign=forcealign.__version__,
        drake=package_version("drake"),
        python=platform.python_version(),
        numpy=package_version("numpy"),
        pyarrow=package_version("pyarrow"),
        mujoco=package_version("mujoco-core"),
        simulation_code=simulation_code_hash(engine),
    )


def git_commit() -> str | None:
    """The source checkout's commit, or None outside a git checkout (e.g. an installed wheel)."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            cwd=Path(forcealign.__file__).parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def new_info(spec: DatasetSpec, scenario: ScenarioConfig) -> DatasetInfo:
    return DatasetInfo(
        format=FORMAT,
        format_version=FORMAT_VERSION,
        spec=spec,
        seed=spec.seed,
        scenario=scenario.model_dump(mode="json"),
        features={name: FeatureInfo(**asdict(f)) for name, f in FEATURES.items()},
        versions=current_versions(scenario.simulation.engine),
        git_commit=git_commit(),
        counts=Counts(planned=spec.sample_count),
    )


def read_info(folder: Path) -> DatasetInfo:
    path = folder / INFO_FILE
    if not path.is_file():
        raise DatasetFormatError(f"{path}: missing; {folder} is not a forcealign dataset folder")
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetFormatError(f"{path}: corrupted, not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise DatasetFormatError(f"{path}: not a forcealign dataset (expected \"format\": \"{FORMAT}\", found {found!r})")
    version = data.get("format_version")
    if version != FORMAT_VERSION:
        raise DatasetFormatError(
            f"{path}: dataset format version {version!r}, but forcealign {forcealign.__version__} reads "
            f"version {FORMAT_VERSION} only; use the forcealign version that wrote it "
            f"({data.get('versions', {}).get('forcealign', 'unknown')}) or collect it again"
        )
    try:
        info = DatasetInfo.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()[:5])
        writer = data.get("versions", {}).get("forcealign", "unknown") if isinstance(data.get("versions"), dict) else "?"
        raise DatasetFormatError(
            f"{path}: corrupted, edited, or written by an incompatible forcealign (it names {writer}, "
            f"git {data.get('git_commit')}; this is {forcealign.__version__}): {problems}"
        ) from exc
    expected = {name: FeatureInfo(**asdict(f)) for name, f in FEATURES.items()}
    if info.features != expected:
        raise DatasetFormatError(f"{path}: its feature list differs from format version {FORMAT_VERSION}'s")
    return info


def info_json(info: DatasetInfo) -> str:
    return info.model_dump_json(indent=2) + "\n"
