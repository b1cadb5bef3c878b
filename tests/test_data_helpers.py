"""Shared pieces of the data tests (no tests here). Runner factories live in a module,
not in a test body, because spawned workers import them by name."""

from __future__ import annotations

import math
import os
import shlex
import shutil
import subprocess
import sys

import pyarrow as pa
import pytest

from forcealign.data import DETERMINISTIC_COLUMNS, DatasetSpec, MisalignmentSetSpec, PoseSetSpec, plan_samples
from forcealign.data.runner import one_by_one, probe_runner, run_samples
from forcealign.data.writer import DatasetWriter

# A short descent and settle at the default 20 ms step: about 0.09 core-s a probe.
CHEAP = ("probe.descent_duration=1.0", "probe.settle_duration=0.5")

# Random sampling over screw x and misalignments: 3 poses x 9 misalignments = 27 samples.
SMALL_SPEC = DatasetSpec(
    name="test-small",
    sampling="random",
    seed=7,
    screw_poses=PoseSetSpec(kind="xyt", counts=(3, 1, 1)),
    misalignments=MisalignmentSetSpec(counts=(3, 3, 1)),
    overrides=CHEAP,
)

FAILING_IDS = frozenset({1, 5})


def fake_runner(scenario):
    """A pure-Python stand-in for the simulator: rows that depend on the request only."""

    def run(request):
        dx, dy, dtheta = request.misalignment
        failed = request.sample_id % 5 == 3
        return {
            "status": "failed" if failed else "ok",
            "error": "RuntimeError: fake solver failure" if failed else "",
            "screw_pose": request.screw_pose,
            "estimated_pose": tuple(p + m for p, m in zip(request.screw_pose, request.misalignment)),
            "misalignment": request.misalignment,
            "misalignment_E": request.misalignment,
            "wrench": (dx, dy, 10.0, dtheta, 0.0, float(request.sample_id)),
            "q": tuple(float(request.sample_id + k) for k in range(7)),
            "tip_position": (request.screw_pose[0] + dx, request.screw_pose[1] + dy, 0.002),
            "tip_quaternion": (0.0, 1.0, 0.0, 0.0),
            "engaged": abs(dx) < 0.001,
            "peak_force": 12.0,
            "first_contact_time": 0.5,
            "settle_time": math.nan if failed else 0.25,
            "sim_time": 1.5,
            "compute_time": 0.01,
            "series_time": [0.0, 0.01],
            "series_wrench": [[0.0] * 6, [dx, dy, 10.0, 0.0, 0.0, 0.0]],
            "scan": (0.006, *[dx, dy, 5.0] * 6),
        }

    return one_by_one(run)


def failing_runner(scenario):
    """The real simulator, except that the requests in FAILING_IDS raise as a solver crash would."""
    simulate = probe_runner(scenario)

    def run(requests):
        return [
            RuntimeError(f"injected solver failure in sample {request.sample_id}\nsecond line") if request.sample_id in FAILING_IDS
            else simulate([request])[0]
            for request in requests
        ]

    return run


def write_fake_dataset(folder, spec: DatasetSpec, shard_size: int = 4, ids=None) -> None:
    """Store fake rows in ``folder`` the way collect does, without worker processes."""
    scenario = spec.scenario_config()
    plan = plan_samples(spec, scenario)
    runner = fake_runner(scenario)
    writer = DatasetWriter.open(folder, spec, scenario, plan, shard_size=shard_size)
    for sample_id in range(len(plan)) if ids is None else ids:
        writer.add(run_samples(runner, [plan.request(sample_id)])[0])
    writer.close()


class _NanEqualTable:
    """A table whose ``equals`` counts NaN equal to NaN (an unscanned probe's scan is NaN)."""

    def __init__(self, table: pa.Table):
        self.table = table

    def filter(self, mask) -> _NanEqualTable:
        return _NanEqualTable(self.table.filter(mask))

    def equals(self, other: _NanEqualTable) -> bool:
        return self.table.schema.equals(other.table.schema) and _same(self.table.to_pylist(), other.table.to_pylist())


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


def deterministic(table: pa.Table) -> _NanEqualTable:
    return _NanEqualTable(table.select(list(DETERMINISTIC_COLUMNS)))


CRASHING_ID = 6


def crashing_runner(scenario):
    """Fake rows, but the worker process dies outright on CRASHING_ID, as a segfault would."""
    import os

    fake = fake_runner(scenario)

    def run(requests):
        if any(request.sample_id == CRASHING_ID for request in requests):
            os._exit(139)
        return fake(requests)

    return run


def run_without_network(script: str, timeout_s: float = 600.0, multicast: bool = False) -> subprocess.CompletedProcess:
    """Run a Python ``script`` in a fresh network namespace where loopback is the only
    interface (``unshare -n``, then lo up): a local Ray listens on every interface and probes
    an outside address at start-up, so nothing that starts Ray runs outside one. With
    ``multicast``, multicast routes to lo too (LCM's ``udpm://`` between processes of the
    script). Skips where the namespace cannot be made (it needs root or user namespaces)."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("needs unshare and ip (util-linux, iproute2) for a network namespace")
    probe = subprocess.run(["unshare", "-n", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot make a network namespace here: {probe.stderr.decode().strip()}")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.environ.get("PYTHONPATH", "")]),
           "RAY_USAGE_STATS_ENABLED": "0"}
    route = " && ip route add 224.0.0.0/4 dev lo" if multicast else ""
    command = f"ip link set lo up{route} && exec {shlex.quote(sys.executable)} -c {shlex.quote(script)}"
    return subprocess.run(["unshare", "-n", "sh", "-c", command], env=env, capture_output=True, text=True, timeout=timeout_s)
