"""The fastening loop through LCM against the simulated station, beside the direct simulation.

For each trial (seeded draws from a task) it prints both outcomes, and the robot
side's loop figures against the driver's period: the latency from a status's arrival
to the command that answers it, and the computing between two commands (which
includes everything the loop does between cycles). Both must stay under the period
for a real driver to be answered every cycle. Prints figures; never fails.

    .venv/bin/python benchmarks/lcm_loop.py --trials 5 --strategy paper
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from pydrake.lcm import DrakeLcm

from _common import machine
from forcealign.fasten.config import FasteningConfig, ScanTurnConfig
from forcealign.fasten.loop import FasteningLoop
from forcealign.fasten.predictors import OraclePredictor
from forcealign.fasten.simulation import FasteningSimulator
from forcealign.fasten.tasks import make_trials
from forcealign.robot.config import RobotConfig
from forcealign.robot.lcm import LcmRobot
from forcealign.scenario import ScenarioConfig, load_scenario
from forcealign.sim.station import SimulatedStation, StationBus


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--strategy", choices=("paper", "scan-turn"), default="paper")
    parser.add_argument("--task", default="xyt", help="a task preset (fasten/tasks.yaml) to draw the trials from")
    args = parser.parse_args()

    if args.strategy == "paper":
        scenario, fastening, target = ScenarioConfig(), FasteningConfig(), "misalignment"
    else:
        scenario = load_scenario("scan")
        fastening, target = FasteningConfig(strategy=ScanTurnConfig()), "misalignment_E"
    config = RobotConfig()
    print(f"machine: {machine()}; driver period {config.status_period * 1e3:g} ms; oracle predictor, {args.strategy}")
    print("trial | direct: success, descents, peak N, wall s | LCM: success, descents, peak N, wall s | "
          "latency ms median/p99/max | computing between commands ms p99/max")
    latencies, between = [], []
    for trial in make_trials(args.task, args.trials, args.seed, scenario):
        direct = FasteningSimulator(scenario, fastening, OraclePredictor(trial.true_pose, target)).run(trial)
        station = SimulatedStation(scenario, config, DrakeLcm("memq://"))
        station.place_screw(trial.true_pose)
        robot = LcmRobot(scenario, config, StationBus(station))
        robot.connect()
        start = time.perf_counter()
        through = FasteningLoop(robot, scenario, fastening, OraclePredictor(trial.true_pose, target)).run(trial)
        wall = time.perf_counter() - start
        s = robot.stats.summary()
        latencies += robot.stats.latencies
        between += robot.stats.gaps
        print(
            f"{trial.trial_id:5d} | {direct.success!s:5} {direct.attempts:2d} {direct.peak_force:6.2f} {direct.compute_time:6.1f} | "
            f"{through.success!s:5} {through.attempts:2d} {through.peak_force:6.2f} {wall:6.1f} | "
            f"{s['latency_median_s'] * 1e3:.2f}/{s['latency_p99_s'] * 1e3:.2f}/{s['latency_max_s'] * 1e3:.2f} | "
            f"{s['compute_between_p99_s'] * 1e3:.2f}/{s['compute_between_max_s'] * 1e3:.2f}"
        )
    latencies, between = np.array(latencies), np.array(between)
    period = config.status_period
    print(
        f"all cycles: latency median {np.median(latencies) * 1e3:.2f} ms ({np.median(latencies) / period:.2f} of the period), "
        f"p99 {np.percentile(latencies, 99) * 1e3:.2f} ms; computing between commands p99 "
        f"{np.percentile(between, 99) * 1e3:.2f} ms, max {between.max() * 1e3:.2f} ms; "
        f"{np.mean(between > period) * 100:.2f} % of gaps over the period"
    )


if __name__ == "__main__":
    main()
