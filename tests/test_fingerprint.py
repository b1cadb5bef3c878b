"""The code fingerprint by role (forcealign.provenance): a dataset's fingerprint covers
exactly what its rows depend on, so an edit outside it (a report, a tolerance, a
docstring) never blocks a resume, and an edit to the physics always does."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import typing
from pathlib import Path

import pytest

from forcealign.data import DatasetSpec, MisalignmentSetSpec, PoseSetSpec, load_dataset
from forcealign.provenance import (
    ENGINE_MODULES,
    PROBE_ROOTS,
    TRIAL_ROOTS,
    normalised_source,
    package_root,
    role_files,
    role_modules,
    simulation_code_hash,
    trial_code_hash,
)
from forcealign.scenario import EngineName

MODULE = '''\
"""A module's docstring."""

from pydantic import BaseModel, Field

GAIN = 0.15  # K_a, 1/N


class Config(BaseModel):
    """A config."""

    gain: float = Field(0.15, ge=0.0, description="K_a, 1/N")
    rate: float = Field(100.0, description=("Hz of the " "recorded series"))


def step(x):
    """One step."""
    return GAIN * x
'''

DOCUMENTATION_EDITS = {
    "module docstring": ('"""A module\'s docstring."""', '"""Another docstring,\n\nover three lines."""'),
    "class docstring": ('"""A config."""', "'''The config, reworded.'''"),
    "function docstring": ('"""One step."""', '"""One step of the law."""'),
    "comment": ("# K_a, 1/N", "# the accommodation gain"),
    "Field description": ('description="K_a, 1/N"', 'description="the gain K_a (1/N)"'),
    "concatenated description": ('("Hz of the " "recorded series")', '(\n        "Hz of the recorded wrench series"\n    )'),
    "f-string description": ('description="K_a, 1/N"', 'description=f"K_a in {1}/N"'),
    "whitespace": ("    return GAIN * x", "\n    return GAIN*x"),
}

CODE_EDITS = {
    "module constant": ("GAIN = 0.15", "GAIN = 0.16"),
    "Field default": ("Field(0.15, ge=0.0", "Field(0.2, ge=0.0"),
    "Field bound": ("ge=0.0", "gt=0.0"),
    "expression": ("GAIN * x", "GAIN * x * x"),
    "description from a variable": ('description="K_a, 1/N"', "description=GAIN"),
}


def _edited(edit: tuple[str, str]) -> str:
    old, new = edit
    assert old in MODULE
    return MODULE.replace(old, new)


@pytest.mark.parametrize("name", DOCUMENTATION_EDITS)
def test_documentation_edits_leave_the_normalised_source_alone(name):
    assert normalised_source(_edited(DOCUMENTATION_EDITS[name])) == normalised_source(MODULE)


@pytest.mark.parametrize("name", CODE_EDITS)
def test_code_edits_change_the_normalised_source(name):
    assert normalised_source(_edited(CODE_EDITS[name])) != normalised_source(MODULE)


def test_only_the_first_statement_of_a_body_is_a_docstring():
    code = "x = 1\n'not a docstring'\n"
    assert normalised_source(code) != normalised_source("x = 1\n")


# ---- what each role holds -------------------------------------------------------------

PHYSICS = {
    "forcealign.data.runner",
    "forcealign.data.plan",
    "forcealign.scenario",
    "forcealign.sim.episode",
    "forcealign.sim.scene",
    "forcealign.control.accommodation",
    "forcealign.control.impedance",
}
# Packages no probe depends on: reports, the CLI, the robot over LCM, evaluation,
# pipelines, learning; and the package-level __init__s that import all of a layer.
NOT_PROBE_PACKAGES = (
    "forcealign.reports",
    "forcealign.cli",
    "forcealign.robot",
    "forcealign.pipeline",
    "forcealign.learn",
    "forcealign.evaluate",
    "forcealign.fasten",
    "forcealign.analysis",
)


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def test_the_probe_role_holds_the_physics_and_its_data_files():
    modules = role_modules("probe", "drake")
    assert PHYSICS <= set(modules)
    files = role_files("probe", "drake")
    assert {"models/iiwa7/iiwa7.sdf", "models/package.xml", "scenario.py", "control/accommodation.py"} <= set(files)
    assert all(not name.endswith((".pyc", ".yaml")) and "__pycache__" not in name for name in files)


def test_the_probe_role_holds_no_report_cli_robot_evaluation_pipeline_learning_or_fidelity_code():
    modules = role_modules("probe", "drake")
    outside = [m for m in modules if any(_in(m, p) for p in NOT_PROBE_PACKAGES)]
    outside += [m for m in modules if "fidelity" in m or "inspect" in m]
    # A package's __init__ only when the package itself is imported: forcealign.data's
    # would pull in collection, storage and the presets.
    outside += [m for m in modules if m in ("forcealign", "forcealign.data", "forcealign.data.collect", "forcealign.provenance")]
    assert outside == []


def _defines(path: Path, name: str) -> bool:
    return any(
        isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and node.name == name
        for node in ast.walk(ast.parse(path.read_bytes()))
    )


def test_the_probe_role_holds_no_robot_only_touch_off():
    """The touch-off (fastening finds the surface by touching it) is no part of a probe."""
    root = package_root()
    touching = [name for name in role_files("probe", "drake") if name.endswith(".py") and _defines(root / name, "touch_surface")]
    touching += [m for m in role_modules("probe", "drake") if "touch" in m]
    assert touching == []


def test_the_trial_role_holds_the_probe_role_and_the_fastening_trial():
    probe, trial = set(role_modules("probe", "drake")), set(role_modules("trial", "drake"))
    assert set(PROBE_ROOTS) <= probe and set(TRIAL_ROOTS) <= trial
    assert probe < trial
    assert {"forcealign.evaluate.workers", "forcealign.fasten.tasks", "forcealign.fasten.strategies"} <= trial
    assert not [m for m in trial if any(_in(m, p) for p in ("forcealign.reports", "forcealign.cli", "forcealign.pipeline"))]
    assert set(role_files("probe", "drake")) < set(role_files("trial", "drake"))


def test_an_engines_own_modules_count_for_its_results_only():
    drake, mujoco = set(role_modules("probe", "drake")), set(role_modules("probe", "mujoco"))
    own = {"forcealign.sim.mujoco_cell", "forcealign.sim.mujoco_robot"}
    assert own <= mujoco and not own & drake
    assert drake < mujoco  # MuJoCo's robot runs Drake's controller systems
    assert set(role_modules("trial", "drake")) == set(role_modules("trial", "mujoco")) - own
    assert set(role_modules("probe", None)) == mujoco  # every engine's, as fingerprints were
    assert set(ENGINE_MODULES) == set(typing.get_args(EngineName))


def test_the_fingerprinting_module_is_in_no_role():
    """Models and trials read old records through forcealign.provenance; what that gives a
    trial is its scenario, which the manifest compares, so a new rule blocks no resume."""
    assert "forcealign.provenance" not in role_modules("trial", "drake") + role_modules("trial", "mujoco")


# ---- hashes over a copy of the package -----------------------------------------------


def _copy_package(into: Path) -> Path:
    copy = into / "forcealign"
    shutil.copytree(package_root(), copy, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return copy


def _edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{path}: {old!r} not found"
    path.write_text(text.replace(old, new, 1))


def _append(path: Path, code: str) -> None:
    path.write_text(path.read_text() + code)


def _tolerance_module(copy: Path) -> Path:
    """The fidelity tolerances (sim/fidelity.py, or analysis/fidelity.py after the move)."""
    [path] = [p for p in copy.rglob("fidelity.py")]
    return path


def _edit_outside_the_probe_role(copy: Path) -> None:
    """A report, a fidelity tolerance, and the documentation of physics modules."""
    _append(copy / "reports" / "report.py", "\nEDITED_BY_A_TEST = 1  # a code change in a report\n")
    _edit(_tolerance_module(copy), "tip_position: float = 0.2e-3", "tip_position: float = 0.3e-3")
    _edit(copy / "control" / "accommodation.py", '"""Generalized accommodation control', '"""Accommodation control, generalised')
    _edit(copy / "control" / "accommodation.py", "\n\nclass ", "\n\n# A comment added by a test.\nclass ")
    _edit(copy / "scenario.py", 'description="K_a, 1/N"', 'description="the accommodation gain K_a, 1/N"')


def _edit_physics(copy: Path) -> None:
    """A change to the accommodation law's gain: every probe in contact changes."""
    _edit(copy / "control" / "accommodation.py", "self._gain = gain", "self._gain = 1.01 * gain")


def test_the_copy_hashes_like_the_package(tmp_path):
    copy = _copy_package(tmp_path)
    assert simulation_code_hash("drake", copy) == simulation_code_hash("drake")
    assert trial_code_hash("drake", copy) == trial_code_hash("drake")
    assert role_modules("probe", "drake", copy) == role_modules("probe", "drake")


def test_edits_outside_a_role_leave_its_hash_and_edits_inside_change_it(tmp_path):
    copy = _copy_package(tmp_path)
    probe, trial = simulation_code_hash("drake", copy), trial_code_hash("drake", copy)
    _edit_outside_the_probe_role(copy)
    assert simulation_code_hash("drake", copy) == probe
    _append(copy / "fasten" / "tasks.py", "\nEDITED_BY_A_TEST = 1\n")  # a trial's, not a probe's
    assert simulation_code_hash("drake", copy) == probe and trial_code_hash("drake", copy) != trial
    (copy / "models" / "package.xml").write_bytes((copy / "models" / "package.xml").read_bytes() + b"\n")
    assert simulation_code_hash("drake", copy) != probe  # the physics' data files are hashed by bytes
    models = simulation_code_hash("drake", copy)
    _edit_physics(copy)
    assert simulation_code_hash("drake", copy) != models


def test_an_edit_to_one_engines_cell_changes_that_engines_fingerprints_only(tmp_path):
    copy = _copy_package(tmp_path)
    drake, mujoco = simulation_code_hash("drake", copy), simulation_code_hash("mujoco", copy)
    trial = trial_code_hash("drake", copy)
    _append(copy / "sim" / "mujoco_robot.py", "\nEDITED_BY_A_TEST = 1  # a change to MuJoCo's robot\n")
    assert (simulation_code_hash("drake", copy), trial_code_hash("drake", copy)) == (drake, trial)
    assert simulation_code_hash("mujoco", copy) != mujoco
    _append(copy / "provenance.py", "\nEDITED_BY_A_TEST = 1  # a new rule for old records\n")
    assert trial_code_hash("drake", copy) == trial


# ---- resuming a dataset collected by a copy of the package ---------------------------

# 4 probes of the default scenario at the nominal screw pose.
SPEC = DatasetSpec(
    name="test-fingerprint",
    sampling="random",
    seed=11,
    screw_poses=PoseSetSpec(kind="fixed"),
    misalignments=MisalignmentSetSpec(counts=(2, 2, 1)),
)
DONE_BEFORE_INTERRUPT = 2

# Run as a script (not -c), so that spawned workers import interrupting_runner by name.
COLLECT = textwrap.dedent(
    f"""
    import json, sys
    from pathlib import Path

    import forcealign

    COPY = Path(sys.argv[1]).resolve()


    def check_copy():
        here = Path(forcealign.__file__).resolve().parent
        assert here == COPY, f"forcealign from {{here}}, not from the copy {{COPY}}"


    def interrupting_runner(scenario):
        from forcealign.data.runner import probe_runner

        check_copy()  # in the worker too
        simulate, calls = probe_runner(scenario), []

        def run(requests):
            calls.extend(request.sample_id for request in requests)
            if len(calls) > {DONE_BEFORE_INTERRUPT}:
                raise KeyboardInterrupt
            return simulate(requests)

        return run


    if __name__ == "__main__":
        check_copy()
        from forcealign.data import DatasetSpec, ResumeMismatchError, collect
        from forcealign.data.runner import probe_runner

        folder, spec, mode = Path(sys.argv[2]), DatasetSpec.model_validate_json(sys.argv[3]), sys.argv[4]
        factory = interrupting_runner if mode == "interrupt" else probe_runner
        try:
            report = collect(spec, folder, workers=1, progress=False, shard_size=1, runner_factory=factory)
        except KeyboardInterrupt:
            sys.exit(3)
        except ResumeMismatchError as exc:
            print(exc)
            sys.exit(4)
        print(json.dumps({{"skipped": report.skipped, "simulated": report.simulated, "complete": report.complete}}))
    """
)


def _collect(tmp_path: Path, copy: Path, folder: Path, mode: str) -> subprocess.CompletedProcess:
    script = tmp_path / "collect_with_copy.py"
    script.write_text(COLLECT)
    env = {**os.environ, "PYTHONPATH": str(copy.parent)}
    args = [sys.executable, str(script), str(copy), str(folder), SPEC.model_dump_json(), mode]
    return subprocess.run(args, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    """A copy of the package, and a dataset it began: interrupted after two probes."""
    base = tmp_path_factory.mktemp("interrupted")
    copy = _copy_package(base / "code")
    folder = base / "dataset"
    run = _collect(base, copy, folder, "interrupt")
    assert run.returncode == 3, run.stdout + run.stderr
    info = json.loads((folder / "info.json").read_text())
    assert info["versions"]["simulation_code"] == simulation_code_hash("drake", copy)
    return copy, folder


def _resume_setup(interrupted, tmp_path: Path) -> tuple[Path, Path]:
    copy, folder = interrupted
    mine = tmp_path / "code" / "forcealign"
    shutil.copytree(copy, mine)
    dataset = tmp_path / "dataset"
    shutil.copytree(folder, dataset)
    return mine, dataset


def test_a_resume_after_edits_outside_the_fingerprint_completes(interrupted, tmp_path):
    copy, dataset = _resume_setup(interrupted, tmp_path)
    _edit_outside_the_probe_role(copy)
    run = _collect(tmp_path, copy, dataset, "resume")
    assert run.returncode == 0, run.stdout + run.stderr
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report == {"skipped": DONE_BEFORE_INTERRUPT, "simulated": SPEC.sample_count - DONE_BEFORE_INTERRUPT, "complete": True}
    dataset = load_dataset(dataset)
    assert sorted(dataset.table.column("sample_id").to_pylist()) == list(range(SPEC.sample_count))
    assert dataset.info.counts.ok == SPEC.sample_count  # real probes, by the copy's code


def test_a_resume_after_a_physics_edit_is_refused(interrupted, tmp_path):
    copy, dataset = _resume_setup(interrupted, tmp_path)
    _edit_physics(copy)
    run = _collect(tmp_path, copy, dataset, "resume")
    assert run.returncode == 4, run.stdout + run.stderr
    assert re.search(r"versions\.simulation_code: [0-9a-f]{64} in the folder, [0-9a-f]{64} now", run.stdout), run.stdout
    assert "cannot be resumed" in run.stdout
    assert json.loads((dataset / "info.json").read_text())["counts"]["written"] == DONE_BEFORE_INTERRUPT
