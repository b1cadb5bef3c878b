"""The package's layers import only downward (read with ``ast``: every import, at module level
or inside a function, relative ones resolved), and the robot path loads neither the simulator
nor torch."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import forcealign

ROOT = Path(forcealign.__file__).parent
# Lowest first: a module may import its own package and anything ranked lower.
RANKS = {
    **dict.fromkeys(("errors", "overrides", "geometry", "parallel", "progress"), 0),
    "scenario": 1,
    # The arm model, the fingerprints and the recordings' framing read the scenario.
    **dict.fromkeys(("models", "provenance", "visualization"), 2),
    "control": 3,
    "robot": 4,  # the robot over LCM: below the simulation, which it never imports
    "sim": 5,  # its station speaks to the robot's config
    "analysis": 6,
    "data": 7,
    "learn": 8,
    **dict.fromkeys(("fasten", "evaluate"), 9),  # evaluate runs fastening trials; fasten never evaluates
    "pipeline": 10,
    "reports": 11,  # render what the pipelines record
    "cli": 12,
}
# Within a rank, who may import whom.
SIDEWAYS = {("evaluate", "fasten")}


def imported_packages(source: str, package: tuple[str, ...]) -> set[str]:
    """The forcealign packages ``source`` imports, written in ``package`` (e.g. ("forcealign", "pipeline"))."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            parent = ".".join(package[: len(package) - node.level + 1]) if node.level else ""
            base = ".".join(part for part in (parent, node.module) if part)
            names = [base, *(f"{base}.{alias.name}" for alias in node.names)]  # `from forcealign import x` names x
        elif isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            continue
        found |= {name.split(".")[1] for name in names if name.startswith("forcealign.")}
    return found


def test_relative_imports_are_resolved():
    source = "import math\nfrom forcealign import scenario\ndef f():\n    from ..reports import plots\n    from . import stages\n"
    assert imported_packages(source, ("forcealign", "pipeline")) == {"scenario", "reports", "pipeline"}


def test_every_import_goes_down_the_layers():
    upward = []
    for path in sorted(ROOT.rglob("*.py")):
        relative = path.relative_to(ROOT)
        own = relative.with_suffix("").parts[0]
        if own == "__init__":
            continue
        assert own in RANKS, f"{relative}: package {own!r} has no layer in RANKS"
        for other in imported_packages(path.read_text(), ("forcealign", *relative.parent.parts)) - {own}:
            assert other in RANKS, f"{relative} imports forcealign.{other}, which has no layer"
            if RANKS[other] > RANKS[own] or (RANKS[other] == RANKS[own] and (own, other) not in SIDEWAYS):
                upward.append(f"{relative} imports forcealign.{other}")
    assert upward == []


def test_the_robot_path_loads_no_simulator_and_no_torch():
    probe = (
        "import json, sys\n"
        "import forcealign.robot.lcm, forcealign.fasten.loop, forcealign.fasten.registry\n"
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith(('forcealign.sim', 'forcealign.analysis', 'torch')))))\n"
    )
    run = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    assert json.loads(run.stdout.strip().splitlines()[-1]) == []
