"""What made a file, and how files made by earlier versions are read: one place for it.

- **Formats**: the name and version each kind of folder or file carries (``FORMATS``).
- **Versions**: the packages a result depends on (``package_versions``).
- **Code fingerprints**: sha256 over the sources that decide a probe's numbers
  (``simulation_code_hash``) and, beyond those, a fastening trial's (``trial_code_hash``).
  A dataset or evaluation that is resumed must have been made by the same code.
- **Backward compatibility**: every rule that reads an older record as it was meant, each
  with its test in ``tests/test_provenance.py``:
  ``recorded_scenario`` (scenario fields added later) and ``recorded_fastening``
  (the fastening config before strategies had names).
"""

from __future__ import annotations

import hashlib
import platform
from importlib import metadata
from pathlib import Path
from typing import Any, NamedTuple

import forcealign
from forcealign.scenario import ScenarioConfig


class Format(NamedTuple):
    name: str
    version: int
    history: str  # what each version changed


FORMATS: dict[str, Format] = {
    "dataset": Format("forcealign-dataset", 2, "2: misalignment_E and scan columns"),
    "model": Format("forcealign.misalignment-model", 1, "1: the first card"),
    "evaluation": Format("forcealign-evaluation", 1, "1: the first manifest"),
}

PACKAGES = ("forcealign", "drake", "torch", "numpy", "pyarrow")


def package_version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def package_versions() -> dict[str, str]:
    found = {"python": platform.python_version(), "machine": f"{platform.machine()}, {platform.system()}"}
    return found | {package: package_version(package) for package in PACKAGES}


# What a sample's numbers depend on. The package version alone misses edits between
# releases, and a resumed dataset must not mix rows from two simulators.
SIMULATION_SOURCES = ("sim", "control", "geometry", "models", "scenario.py", "data/runner.py", "data/plan.py")
# Beyond the probe's own sources: the loop, the tasks and the inference code decide a trial too.
TRIAL_SOURCES = ("fasten", "learn")


def _digest(sources: tuple[str, ...], pattern: str) -> str:
    root = Path(forcealign.__file__).parent
    digest = hashlib.sha256()
    for name in sources:
        target = root / name
        files = sorted(target.rglob(pattern)) if target.is_dir() else [target]
        for path in files:
            if path.is_file() and "__pycache__" not in path.parts:
                digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def simulation_code_hash() -> str:
    return _digest(SIMULATION_SOURCES, "*")


def trial_code_hash() -> str:
    return _digest(TRIAL_SOURCES, "*.py")


# Scenario fields added after scenarios were first recorded, with the value that
# reproduces the behaviour from before they existed. A recorded scenario (a dataset's
# info.json, a model card) that lacks one gets this value, not today's default: a model
# is only valid for the protocol it was trained on.
SCENARIO_FIELDS_ADDED: dict[tuple[str, ...], Any] = {
    ("probe", "pickup_clearance"): None,
    ("simulation", "sap_near_rigid_threshold"): 1.0,
}


def recorded_scenario(data: dict[str, Any]) -> ScenarioConfig:
    """A scenario as recorded by an earlier (or this) version of forcealign."""
    filled = {**data}
    for path, value in SCENARIO_FIELDS_ADDED.items():
        section = filled
        for key in path[:-1]:
            section[key] = section = {**section.get(key, {})}
        section.setdefault(path[-1], value)
    return ScenarioConfig.model_validate(filled)


def recorded_fastening(data: dict[str, Any]) -> dict[str, Any]:
    """A fastening config as an evaluation manifest recorded it, in today's shape.

    Before strategies were named (``fasten.registry``), the config had ``scan_turn``:
    null for the paper's loop, or scan and turn's settings. Returns a plain mapping
    (``FasteningConfig.model_validate`` takes it)."""
    if "scan_turn" not in data:
        return data
    upgraded = {key: value for key, value in data.items() if key != "scan_turn"}
    scan_turn = data["scan_turn"]
    upgraded["strategy"] = {"name": "paper"} if scan_turn is None else {"name": "scan-turn", **scan_turn}
    return upgraded
