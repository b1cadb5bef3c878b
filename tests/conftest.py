"""Suite-wide test settings: the order test files are handed to the xdist workers."""

from __future__ import annotations

# The costliest files first (core-seconds on 2 cores, `pytest --durations=0`): with a test file
# per worker (`--dist loadfile`) the long ones then overlap instead of one running alone at the end.
HEAVY_FIRST = (
    "test_data_collect.py",
    "test_perturbation.py",
    "test_learn_real.py",
    "test_evaluate_run.py",
    "test_cli.py",
    "test_robot_lcm.py",
    "test_scan_turn.py",
    "test_engines.py",
)


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(HEAVY_FIRST)))  # stable: the rest keep their order
