"""Does a refactor leave behaviour as it was? Records probes and fastening trials, compares two records.

    .venv/bin/python benchmarks/behaviour_check.py --models out/demo/models --out after.json
    .venv/bin/python benchmarks/behaviour_check.py --models out/demo/models --out after.json --compare before.json

Records, each as the full record minus its compute time, so "the same" means bit for bit:
- probes on a fixed set of misalignments (PROBE_SETS: the default protocol, a moved screw,
  the scan preset, the paper's TAMSI protocol, and both protocols in a cell with every
  realistic imperfection of presets/perturbations.yaml at once);
- fastening trials 0 .. N-1 (seed 0) of each strategy with the models of a reproduction
  (``--models``: the paper's fixed and x-y models, scan and turn's coarse and fine models),
  nominal and in the perturbed cell, touch-off and tare included, and a force-limit abort;
- two trials through LCM against the simulated station (paper and scan and turn, oracle).
With ``--compare`` it prints, per case, whether every record is identical and, where one is
not, the first field that differs. Run the recording before and after a change on the same
models (the record of the code before it has to come from that code).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from forcealign.scenario import PlanarPose

BIAS = (0.8, -0.4, 1.5, 0.02, -0.01, 0.005)  # an untared sensor's offset at the station, N and N m


def canonical(record: dict) -> str:
    return json.dumps({k: v for k, v in record.items() if k != "compute_time"}, sort_keys=True, allow_nan=True)


def all_realistic() -> list[str]:
    """Every perturbation's realistic scenario overrides at once (the task's tails are left out)."""
    from forcealign.pipeline.perturbations import load_perturbation

    return list(load_perturbation("realistic-cell").realistic.scenario)


def mm_deg(x: float, y: float, t: float) -> PlanarPose:
    return PlanarPose(x=x * 1e-3, y=y * 1e-3, theta=math.radians(t))


# name -> (scenario preset, overrides or "REALISTIC", misalignments in mm, mm, deg)
PROBE_SETS = {
    "default": ("default", [], [(0, 0, 0), (3, 0, 0), (0, -3, 0), (0.5, -0.5, 3), (6, 2, 8), (0, 0, 20), (14.5, -14.5, 10), (-9, 7, -25)]),
    "default, screw moved": ("default", [], [(2, 1, 5)]),
    "scan": ("scan", [], [(3, 0, 0), (0, 0, 20), (-2, -6, -10)]),
    "paper": ("paper", [], [(3, 0, 0)]),
    "default, every realistic imperfection": ("default", "REALISTIC", [(3, 0, 0), (0, 0, 20), (1, -1, 5)]),
    "scan, every realistic imperfection": ("scan", "REALISTIC", [(3, 0, 0), (-2, 4, 12)]),
}
# name -> (strategy, model, fine model, task, trials, scenario overrides or "REALISTIC", strategy overrides, reference)
TRIAL_SETS = {
    "paper, xy model, xy task": ("paper", "xy", None, "xy", 30, [], [], None),
    "paper, fixed model, fixed task": ("paper", "fixed", None, "fixed", 30, [], [], None),
    "scan-turn, xyt task": ("scan-turn", "scan-coarse", "scan-fine", "xyt", 30, [], [], None),
    "scan-turn, xyt task, every realistic imperfection": ("scan-turn", "scan-coarse", "scan-fine", "xyt", 30, "REALISTIC", [], None),
    "scan-turn, without the touch-off, every realistic imperfection": (
        "scan-turn", "scan-coarse", "scan-fine", "xyt", 10, "REALISTIC", ["touch_off=false"], None),
    "paper, xyt model, every realistic imperfection": ("paper", "xyt", None, "xyt", 10, "REALISTIC", [], None),
    "paper, zero predictor, force limit 3 N": ("paper", None, None, "fixed", 5, [], [], "zero"),
}
LCM_CASES = ("lcm, paper, oracle", "lcm, scan-turn, oracle")


def run_probes(name: str, _models: Path) -> list[str]:
    from forcealign.data.plan import SampleRequest
    from forcealign.data.runner import probe_runner
    from forcealign.scenario import load_scenario

    preset, overrides, misalignments = PROBE_SETS[name]
    scenario = load_scenario(preset, all_realistic() if overrides == "REALISTIC" else list(overrides))
    runner = probe_runner(scenario)
    screw = scenario.scene.screw_pose + (mm_deg(30, -20, 10) if name == "default, screw moved" else PlanarPose())
    rows = []
    for i, m in enumerate(misalignments):
        rows.append(canonical(runner([SampleRequest(sample_id=i, screw_pose=screw.as_tuple(), misalignment=mm_deg(*m).as_tuple())])[0]))
    return rows


def run_trials(name: str, models: Path) -> list[str]:
    from forcealign.fasten import registry
    from forcealign.fasten.config import FasteningConfig
    from forcealign.fasten.simulation import FasteningSimulator
    from forcealign.fasten.tasks import load_task, make_trials

    strategy, model, fine, task, count, overrides, strategy_overrides, reference = TRIAL_SETS[name]
    method = registry.method(
        strategy, None if model is None else models / model, None if fine is None else models / fine, reference=reference,
        strategy_overrides=strategy_overrides, scenario_overrides=all_realistic() if overrides == "REALISTIC" else overrides,
        fastening=FasteningConfig(force_limit=3.0, max_attempts=2) if reference == "zero" else None,
    )
    simulator = FasteningSimulator(method.scenario, method.fastening, method.predictor())
    return [canonical(simulator.run(trial).to_dict()) for trial in make_trials(load_task(task), count, 0, method.scenario)]


def run_lcm(name: str, _models: Path) -> list[str]:
    from pydrake.lcm import DrakeLcm

    from forcealign.fasten.config import FasteningConfig, ScanTurnConfig
    from forcealign.fasten.loop import FasteningLoop
    from forcealign.fasten.predictors import OraclePredictor
    from forcealign.fasten.records import FasteningTrial
    from forcealign.robot.config import RobotConfig
    from forcealign.robot.lcm import LcmRobot
    from forcealign.scenario import ScenarioConfig, load_scenario
    from forcealign.sim.station import SimulatedStation, StationBus

    if name == "lcm, paper, oracle":
        scenario, fastening, target = ScenarioConfig(), FasteningConfig(), "misalignment"
        true = scenario.scene.screw_pose + mm_deg(3, -2, 5)
        trial = FasteningTrial(1, true, true + mm_deg(6, 2, 8))
    else:
        scenario = load_scenario("scan")
        fastening, target = FasteningConfig(strategy=ScanTurnConfig()), "misalignment_E"
        true = scenario.scene.screw_pose + mm_deg(-4, 3, 0)
        trial = FasteningTrial(2, true, true + mm_deg(3, -2, 20))
    config = RobotConfig()
    station = SimulatedStation(scenario, config, DrakeLcm("memq://"), bias=np.array(BIAS))
    station.place_screw(true)
    with LcmRobot(scenario, config, StationBus(station)) as robot:
        robot.connect()
        result = FasteningLoop(robot, scenario, fastening, OraclePredictor(true, target)).run(trial)
    return [canonical(result.to_dict())]


JOBS = [(run_probes, n) for n in PROBE_SETS] + [(run_trials, n) for n in TRIAL_SETS] + [(run_lcm, n) for n in LCM_CASES]


def _job(job: tuple, models: Path) -> tuple[str, list[str]]:
    function, name = job
    return name, function(name, models)


def first_difference(a: object, b: object, path: str = "") -> str:
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b)):
            found = first_difference(a.get(key), b.get(key), f"{path}.{key}")
            if found:
                return found
        return ""
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return next((d for i, (x, y) in enumerate(zip(a, b)) if (d := first_difference(x, y, f"{path}[{i}]"))), "")
    same = a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))
    return "" if same else f"{path}: {a!r} before, {b!r} after"


def compare(before: dict[str, list[str]], after: dict[str, list[str]]) -> bool:
    identical = True
    for name, records in after.items():
        old = before.get(name)
        if old is None:
            print(f"{name}: not in the earlier record")
            identical = False
            continue
        same = sum(a == b for a, b in zip(old, records))
        outcomes = [json.loads(r).get("success") for r in records]
        told = "" if outcomes[0] is None else f"; successes {sum(bool(o) for o in outcomes)}/{len(outcomes)}"
        print(f"{name}: {same}/{len(records)} records identical{told}")
        for i, (a, b) in enumerate(zip(old, records)):
            if a != b:
                print(f"  record {i}: {first_difference(json.loads(a), json.loads(b))}")
        identical = identical and same == len(records) == len(old)
    return identical


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", type=Path, required=True, help="a reproduction's models folder (e.g. out/demo/models)")
    parser.add_argument("--out", type=Path, required=True, help="where to write this run's record (JSON)")
    parser.add_argument("--compare", type=Path, help="an earlier record to compare with")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    results: dict[str, list[str]] = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for name, records in pool.map(_job, JOBS, [args.models] * len(JOBS)):
            results[name] = records
            print(f"{name}: {len(records)} records, sha256 {hashlib.sha256(chr(10).join(records).encode()).hexdigest()[:16]}", flush=True)
    args.out.write_text(json.dumps(results, indent=0))
    if args.compare is None:
        return 0
    print(f"\ncompared with {args.compare}:")
    identical = compare(json.loads(args.compare.read_text()), results)
    print("every record identical" if identical else "SOME RECORDS DIFFER")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
