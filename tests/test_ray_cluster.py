"""``collect --backend ray --address`` against a real two-node Ray cluster: a head and a
worker node, each in a network namespace of its own that the test makes (``unshare -n``,
then a veth pair between them, addresses private to the pair, nothing routed out), with a
token of the test's own for Ray's authentication. The collection is driven from the head.

The worker's raylet is killed mid-collection: the collection still finishes with every
sample of the plan once, its rows those of a process-pool run of the same spec. The
driver killed mid-collection: rerunning resumes with nothing lost.
"""

from __future__ import annotations

import json
import shutil

import pytest

from forcealign.data import MisalignmentSetSpec, collect, load_dataset
from test_data_helpers import SMALL_SPEC, deterministic, run_without_network

pytest.importorskip("ray")

# SMALL_SPEC with 3 screw poses x 27 misalignments: long enough (about 10 s on two actors) to kill a node in.
CLUSTER_SPEC = SMALL_SPEC.model_copy(update={"name": "test-cluster", "seed": 3, "misalignments": MisalignmentSetSpec(counts=(3, 3, 3))})
SPECS = {"small": SMALL_SPEC, "cluster": CLUSTER_SPEC}

# In the head's namespace: the worker's namespace, the veth pair, both nodes, then the drivers.
SCRIPT = """
import json, os, secrets, subprocess, sys, time
from pathlib import Path

work = Path(sys.argv[1])
kill_node, kill_driver, spec = sys.argv[2] == "yes", sys.argv[3] == "yes", sys.argv[4]
ray = str(Path(sys.executable).parent / "ray")
token = work / "token"
token.write_text(secrets.token_hex(32))
os.environ.update(RAY_AUTH_MODE="token", RAY_AUTH_TOKEN_PATH=str(token), RAY_USAGE_STATS_ENABLED="0",
                  RAY_health_check_period_ms="500", RAY_health_check_timeout_ms="500", RAY_health_check_failure_threshold="4")
run = lambda *command: subprocess.run(command, check=True, capture_output=True, text=True, timeout=120)
# The worker node's namespace lives as long as this; it holds none of the script's output open.
holder = subprocess.Popen(["unshare", "-n", "sleep", "900"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
time.sleep(0.3)
inside = ["nsenter", "-t", str(holder.pid), "-n"]
run("ip", "link", "add", "fa-head", "type", "veth", "peer", "name", "fa-worker")
run("ip", "link", "set", "fa-worker", "netns", str(holder.pid))
run("ip", "addr", "add", "10.77.0.1/24", "dev", "fa-head")
run("ip", "link", "set", "fa-head", "up")
run(*inside, "sh", "-c", "ip link set lo up && ip addr add 10.77.0.2/24 dev fa-worker && ip link set fa-worker up")
events = {}
try:
    run(ray, "start", "--head", "--node-ip-address=10.77.0.1", "--port=6379", "--num-cpus=1", "--include-dashboard=false",
        "--disable-usage-stats")
    run(*inside, ray, "start", "--address=10.77.0.1:6379", "--node-ip-address=10.77.0.2", "--num-cpus=1", "--disable-usage-stats")
    folder = work / "ds"
    driver = [sys.executable, "-c", "import sys, test_ray_cluster as here; here.drive(*sys.argv[1:])", str(folder), spec]

    def rows():
        journal = folder / "journal.jsonl"
        return len(journal.read_text().splitlines()) if journal.exists() else 0

    if kill_driver:  # the driver killed once some rows are in: the rerun resumes
        first = subprocess.Popen(driver, stdout=subprocess.DEVNULL)
        while rows() < 10 and first.poll() is None:
            time.sleep(0.05)
        first.kill()
        first.wait()
        events["rows_when_driver_killed"] = rows()
    second = subprocess.Popen(driver, stdout=subprocess.PIPE, text=True)
    if kill_node:
        start = rows()
        while rows() < start + 10 and second.poll() is None:
            time.sleep(0.05)
        # [r]: the pattern must not match this script's own command line, which holds it.
        killed = subprocess.run(["pkill", "-9", "-f", "[r]aylet .*--node_ip_address=10[.]77[.]0[.]2"])
        events["rows_when_node_killed"], events["node_killed"] = rows(), killed.returncode == 0
    out, _ = second.communicate(timeout=600)
    events["driver_status"], events["report"] = second.returncode, out.strip().splitlines()[-1] if out.strip() else ""
finally:
    subprocess.run([ray, "stop", "--force"], capture_output=True, timeout=60)
    subprocess.run([*inside, ray, "stop", "--force"], capture_output=True, timeout=60)
    holder.kill()
print("EVENTS " + json.dumps(events))
"""


def drive(folder: str, spec: str) -> None:
    """One collection of ``SPECS[spec]`` from the head, on the cluster (the drivers above run this)."""
    report = collect(SPECS[spec], folder, workers=2, backend="ray", address="10.77.0.1:6379", progress=False)
    print(json.dumps({"complete": report.complete, "simulated": report.simulated}))


def _cluster(tmp_path, kill_node: bool, kill_driver: bool, spec: str) -> dict:
    if shutil.which("nsenter") is None or shutil.which("pkill") is None:
        pytest.skip("needs nsenter and pkill (util-linux, procps) for the worker node's namespace")
    flags = ["yes" if kill_node else "no", "yes" if kill_driver else "no", spec]
    script = f"import sys; sys.argv = ['cluster', {str(tmp_path)!r}, *{flags!r}]\n" + SCRIPT
    done = run_without_network(script, timeout_s=900)
    lines = [line for line in done.stdout.splitlines() if line.startswith("EVENTS ")]
    assert done.returncode == 0 and lines, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads(lines[-1].removeprefix("EVENTS "))


def _pool_rows(tmp_path, spec: str):
    folder = tmp_path / f"pool-{spec}"
    assert collect(SPECS[spec], folder, workers=2, progress=False).complete
    return load_dataset(folder)


def _same_rows(folder, pool_rows) -> None:
    dataset = load_dataset(folder)
    planned, ids = len(pool_rows), list(dataset.sample_ids)
    print(f"probes planned {planned}, done {len(ids)}, duplicated {len(ids) - len(set(ids))}, "
          f"identical to the process pool: {deterministic(dataset.table).equals(deterministic(pool_rows.table))}")
    assert len(ids) == len(set(ids)) == len(pool_rows)
    assert deterministic(dataset.table).equals(deterministic(pool_rows.table))


def test_a_two_node_cluster_collects_the_process_pools_rows(tmp_path):
    pool_rows = _pool_rows(tmp_path, "small")
    events = _cluster(tmp_path, kill_node=False, kill_driver=False, spec="small")
    assert events["driver_status"] == 0 and json.loads(events["report"])["complete"], events
    _same_rows(tmp_path / "ds", pool_rows)


@pytest.mark.slow
def test_a_lost_node_and_a_killed_driver_lose_nothing_and_duplicate_nothing(tmp_path):
    pool_rows = _pool_rows(tmp_path, "cluster")
    events = _cluster(tmp_path, kill_node=True, kill_driver=True, spec="cluster")
    print(f"driver killed after {events['rows_when_driver_killed']} rows; the worker node's raylet killed at "
          f"{events['rows_when_node_killed']} rows")
    assert events["node_killed"], events
    assert 0 < events["rows_when_driver_killed"] < len(pool_rows), events
    assert events["rows_when_node_killed"] < len(pool_rows), events  # the node went before the end
    assert events["driver_status"] == 0 and json.loads(events["report"])["complete"], events
    _same_rows(tmp_path / "ds", pool_rows)
