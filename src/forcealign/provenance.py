"""What made a file, and how files made by earlier versions are read: one place for it.

- **Formats**: the name and version each kind of folder or file carries (``FORMATS``).
- **Versions**: the packages a result depends on (``package_versions``).
- **Code fingerprints**: sha256 over what a role's results depend on, by role, not by
  folder (``role_files``): the static import closure of the role's root modules, each
  hashed as its normalised syntax tree (comments, docstrings and pydantic ``description=``
  texts do not count), and the non-Python files the physics reads. ``simulation_code_hash``
  is the probe role (a dataset's rows), ``trial_code_hash`` the trial role (a fastening
  trial's), each for the engine the results were simulated in: an engine's own modules
  (``ENGINE_MODULES``) count only for it, so an edit to MuJoCo's cell never blocks a Drake
  dataset's resume. A dataset or evaluation that is resumed must have been made by the same code.
  History: fingerprints first hashed whole folders byte for byte; an incomplete dataset or
  evaluation fingerprinted so is refused once on resume (a complete one still opens). Then
  they covered every engine's modules and this module (``every_engine_code_hash`` is that,
  less this module, which no probe imports): a dataset so fingerprinted resumes by
  ``recorded_code``; an incomplete evaluation is refused once (this module changed with
  the split), a complete one still opens.
- **Backward compatibility**: every rule that reads an older record as it was meant, each
  with its test in ``tests/test_provenance.py``:
  ``recorded_scenario`` (scenario fields added later), ``recorded_fastening``
  (the fastening config before strategies had names), ``recorded_summary`` (an
  evaluation summary written before a failure cause existed) and ``recorded_code`` (a
  fingerprint over every engine's modules).
"""

from __future__ import annotations

import ast
import hashlib
import platform
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any, Literal, NamedTuple

import forcealign
from forcealign.scenario import EngineName, ScenarioConfig


class Format(NamedTuple):
    name: str
    version: int
    history: str  # what each version changed


FORMATS: dict[str, Format] = {
    "dataset": Format("forcealign-dataset", 2, "2: misalignment_E and scan columns"),
    "model": Format("forcealign.misalignment-model", 1, "1: the first card"),
    "evaluation": Format("forcealign-evaluation", 1, "1: the first manifest"),
}

PACKAGES = ("forcealign", "drake", "mujoco-core", "torch", "numpy", "pyarrow")


def package_version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


def package_versions() -> dict[str, str]:
    found = {"python": platform.python_version(), "machine": f"{platform.machine()}, {platform.system()}"}
    return found | {package: package_version(package) for package in PACKAGES}


# What a result depends on, by role, not by folder. A role's fingerprint covers the
# static import closure of its root modules (followed with ``ast``: nothing is imported)
# and the non-Python files its physics reads. The package version alone misses edits
# between releases, and a resumed dataset must not mix rows from two simulators; an edit
# outside the closure (a report, a CLI, a fidelity tolerance, the robot) changes no row.
PACKAGE = "forcealign"

PROBE_ROOTS = (
    # The worker function that turns a sample request into a dataset row: the simulator,
    # the controllers, the scene and the world draw all come in through its imports.
    "forcealign.data.runner",
    # Decides which screw poses and misalignments become rows, and each row's id.
    "forcealign.data.plan",
)
# Folders whose non-Python files the physics loads (the iiwa 7 SDF and its package.xml),
# hashed by bytes. The scenario presets are not here: a dataset stores its resolved
# scenario, and a resume compares it field by field.
PROBE_DATA = ("models",)
TRIAL_ROOTS = PROBE_ROOTS + (
    # Runs one fastening trial in a worker: the fastening loop, its strategies, the predictor.
    "forcealign.evaluate.workers",
    # Draws a task's trials (the screw poses and the initial estimates).
    "forcealign.fasten.tasks",
)

# Modules that only one engine's simulation runs (imported when that engine is asked for);
# another engine's results do not depend on them. MuJoCo's robot runs Drake's controller
# systems, so every module of a Drake result is also in a MuJoCo result's closure.
ENGINE_MODULES: dict[EngineName, tuple[str, ...]] = {
    "drake": (),
    "mujoco": ("forcealign.sim.mujoco_cell", "forcealign.sim.mujoco_robot"),
}

Role = Literal["probe", "trial"]
ROLES: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "probe": (PROBE_ROOTS, PROBE_DATA),
    "trial": (TRIAL_ROOTS, PROBE_DATA),
}


def package_root() -> Path:
    """The folder of the installed ``forcealign`` package (the default root of every fingerprint)."""
    return Path(forcealign.__file__).parent


def _module_path(module: str, root: Path) -> Path | None:
    """The file of ``module`` (``forcealign.a.b``) under ``root`` (the package folder), or None."""
    parts = module.split(".")[1:]
    base = root.joinpath(*parts)
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return base.with_suffix(".py") if parts and base.with_suffix(".py").is_file() else None


_Imports = tuple[tuple[int, str, tuple[str, ...]], ...]  # (level, module, names); names () for ``import module``


class _Documentation(ast.NodeTransformer):
    """Removes what documents code without running: docstrings and ``description=`` texts."""

    def _undocumented(self, node: ast.AST) -> ast.AST:
        body = node.body  # type: ignore[attr-defined]
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:]  # type: ignore[attr-defined]
        return self.generic_visit(node)

    visit_Module = visit_ClassDef = visit_FunctionDef = visit_AsyncFunctionDef = _undocumented

    def visit_Call(self, node: ast.Call) -> ast.AST:
        node.keywords = [k for k in node.keywords if not (k.arg == "description" and _is_text(k.value))]
        return self.generic_visit(node)


def _is_text(node: ast.expr) -> bool:
    return (isinstance(node, ast.Constant) and isinstance(node.value, str)) or isinstance(node, ast.JoinedStr)


@lru_cache(maxsize=512)
def _parsed(source: bytes) -> tuple[_Imports, str]:
    """A module's imports (anywhere in it: module level, in functions, under ``if
    TYPE_CHECKING``) and its normalised syntax tree. Keyed by content, so an edit is
    always seen."""
    tree = ast.parse(source)
    imports: list[tuple[int, str, tuple[str, ...]]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imports += [(0, alias.name, ()) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            imports.append((node.level, node.module or "", tuple(alias.name for alias in node.names)))
    return tuple(imports), ast.dump(_Documentation().visit(tree), include_attributes=False)


def normalised_source(source: str | bytes) -> str:
    """What a module's fingerprint hashes: its syntax tree without comments, docstrings or
    ``description=`` texts (pydantic Field descriptions are documentation), so that only
    code edits change it. Depends on the Python version's ast (forcealign pins 3.11)."""
    return _parsed(source.encode() if isinstance(source, str) else source)[1]


def _imported(module: str, path: Path, root: Path) -> set[str]:
    """The forcealign modules ``module`` imports: ``import a.b`` names ``a.b``; ``from a
    import b`` names ``a.b`` when that is a module, else ``a`` itself (its ``__init__``)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    try:
        imports = _parsed(path.read_bytes())[0]
    except SyntaxError as exc:
        raise SyntaxError(f"{path}: {exc}") from exc
    for level, name, names in imports:
        if level:
            parent = package.split(".")[: len(package.split(".")) - level + 1]
            name = ".".join(parent + ([name] if name else []))
        if name.split(".")[0] != PACKAGE:
            continue
        if not names:
            found.add(name)
        for alias in names:
            found.add(f"{name}.{alias}" if alias != "*" and _module_path(f"{name}.{alias}", root) else name)
    return found


# This module: models and trials read old records through it (a model card's format, its
# training scenario), and what that reading gives a trial is its scenario, which a manifest
# stores and a resume compares field by field. Left out, an edit to how fingerprints are
# taken or a new rule for old records does not block every evaluation's resume.
NOT_FINGERPRINTED = frozenset({f"{PACKAGE}.provenance"})


def _not_run_by(engine: EngineName | None) -> frozenset[str]:
    """The modules a result of ``engine`` does not depend on: other engines' own (None: every
    engine's count), and this one."""
    others = () if engine is None else [m for other, modules in ENGINE_MODULES.items() if other != engine for m in modules]
    return NOT_FINGERPRINTED.union(others)


def role_modules(role: Role, engine: EngineName | None, root: Path | None = None) -> list[str]:
    """The modules of ``role``'s fingerprint for results simulated in ``engine``: the import
    closure of its root modules, not followed into another engine's own modules, sorted.
    ``engine`` None: every engine's (the closure fingerprints covered before they were per
    engine). ``root``: the package folder to read (default: the installed package)."""
    root = package_root() if root is None else Path(root)
    skipped = _not_run_by(engine)
    todo, seen = list(ROLES[role][0]), dict[str, set[str]]()
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        path = _module_path(module, root)
        if path is None:
            importer = next((m for m, imports in seen.items() if module in imports), "a root of the role")
            raise FileNotFoundError(f"{module} (imported by {importer}) is not in {root}")
        seen[module] = imports = _imported(module, path, root) - skipped
        todo += sorted(imports - seen.keys())
    return sorted(seen)


def role_files(role: Role, engine: EngineName | None, root: Path | None = None) -> list[str]:
    """Every file ``role``'s fingerprint for ``engine`` covers, relative to the package folder,
    sorted: the sources of its modules and the data files of its folders."""
    root = package_root() if root is None else Path(root)
    files = {_module_path(m, root).relative_to(root).as_posix() for m in role_modules(role, engine, root)}  # type: ignore[union-attr]
    for folder in ROLES[role][1]:
        files |= {
            path.relative_to(root).as_posix()
            for path in (root / folder).rglob("*")
            if path.is_file() and path.suffix not in (".py", ".pyc") and "__pycache__" not in path.parts
        }
    return sorted(files)


def code_hash(role: Role, engine: EngineName | None, root: Path | None = None) -> str:
    """sha256 over ``role_files(role, engine, root)``: each file's path relative to the package
    folder, then a module's normalised syntax tree or a data file's bytes."""
    root = package_root() if root is None else Path(root)
    digest = hashlib.sha256()
    for name in role_files(role, engine, root):
        content = (root / name).read_bytes()
        if name.endswith(".py"):
            content = normalised_source(content).encode()
        digest.update(b"%s\0%d\0" % (name.encode(), len(content)) + content)
    return digest.hexdigest()


def simulation_code_hash(engine: EngineName, root: Path | None = None) -> str:
    """The probe role's fingerprint in ``engine``: what a dataset's rows depend on (``versions.simulation_code``)."""
    return code_hash("probe", engine, root)


def trial_code_hash(engine: EngineName, root: Path | None = None) -> str:
    """The trial role's fingerprint in ``engine``: what a fastening trial depends on (``code.trial_code``)."""
    return code_hash("trial", engine, root)


def every_engine_code_hash(role: Role, root: Path | None = None) -> str:
    """The fingerprint over every engine's modules, as datasets made before fingerprints
    were per engine hold it (the probe role never held this module)."""
    return code_hash(role, None, root)


def recorded_code(stored: str, role: Role, engine: EngineName, root: Path | None = None) -> str:
    """A stored fingerprint of ``role`` for a result simulated in ``engine``, in today's terms.
    One taken over every engine's modules that matches today's code of every engine names
    code unchanged since, for ``engine`` too: it reads as today's fingerprint of ``engine``
    (and the dataset is stamped so). Any other stays as it is."""
    if stored == every_engine_code_hash(role, root):
        return code_hash(role, engine, root)
    return stored


# Scenario fields added after scenarios were first recorded, with the value that
# reproduces the behaviour from before they existed. A recorded scenario (a dataset's
# info.json, a model card) that lacks one gets this value, not today's default: a model
# is only valid for the protocol it was trained on.
SCENARIO_FIELDS_ADDED: dict[tuple[str, ...], Any] = {
    ("probe", "pickup_clearance"): None,
    ("simulation", "sap_near_rigid_threshold"): 1.0,
    # Every record from before the MuJoCo engine was made in Drake; its mujoco section
    # (read only by that engine) takes today's defaults.
    ("simulation", "engine"): "drake",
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


def recorded_summary(data: dict[str, Any], causes: tuple[str, ...]) -> dict[str, Any]:
    """An evaluation summary as ``summary.json`` recorded it, in today's shape: a failure
    cause added since (``surface_not_found``, after ``false_engagement``) was not counted
    then, because no trial could end that way, so it is 0. ``causes``: today's, in order."""
    recorded = data.get("failure_causes")
    if not isinstance(recorded, dict) or set(recorded) == set(causes):
        return data
    return {**data, "failure_causes": {**dict.fromkeys(causes, 0), **recorded}}
