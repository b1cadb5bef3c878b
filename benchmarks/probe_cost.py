"""Core-seconds per probe episode: the paper's protocol beside ours, and the ratio between
them measured in the same run (the figure that travels between machines).

    .venv/bin/python benchmarks/probe_cost.py [--samples N] [--batch N] [--rounds N]

Rows, each with its engine: the paper's protocol (Drake, TAMSI, 1 ms, 4 s descent + 2 s
settle), the reference (the same protocol with SAP), the default probe (SAP, 20 ms,
contact phase only), the same probe at the scan preset's 10 ms step, and the default
probe in MuJoCo (MuJoCo steps 2 ms between the controller's 20 ms updates), one arm and
``--batch`` arms stepped together (``--batch`` misalignments of the same draw; how a MuJoCo
collection worker runs them). The headlines are the default's ratio to the paper's
protocol in each engine against the goal of 100x; MuJoCo's batch headline is the median over
``--rounds`` rounds, each timing one paper-protocol probe and then one batch, so that the
machine's drift between rounds stays out of the ratio. benchmarks/scan_cost.py is the tilt
scan's counterpart.
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import PAPER_CORE_SECONDS_PER_SAMPLE, batch_core_seconds, core_seconds, interleaved_batch_costs, machine, print_rounds
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario

GOAL = 100.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--batch", type=int, default=16, help="MuJoCo arms stepped together")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of the paper protocol and a MuJoCo batch in turn")
    args = parser.parse_args()
    if args.samples < 1 or args.batch < 1 or args.rounds < 1:
        parser.error(f"--samples {args.samples} --batch {args.batch} --rounds {args.rounds}: each must be >= 1")
    rng = np.random.default_rng(args.seed)
    count = max(args.samples, args.batch)
    drawn = [
        PlanarPose(x=x, y=y, theta=t)
        for x, y, t in zip(rng.uniform(-0.015, 0.015, count), rng.uniform(-0.015, 0.015, count), rng.uniform(-0.5, 0.5, count))
    ]
    misalignments = drawn[: args.samples]
    print(f"machine: {machine()}; {args.samples} misalignments; the paper: {PAPER_CORE_SECONDS_PER_SAMPLE:.1f} core-s/sample")
    default = ScenarioConfig()
    mujoco = apply_overrides(default, ["simulation.engine=mujoco"])
    rows = [
        ("paper protocol (TAMSI, 1 ms, 4 s + 2 s)", load_scenario("paper")),
        ("reference (SAP, 1 ms, 4 s + 2 s)", load_scenario("reference")),
        (f"default (SAP, {default.simulation.time_step * 1e3:.0f} ms, contact phase only)", default),
        ("default at the scan preset's 10 ms", apply_overrides(default, ["simulation.time_step=0.01"])),
        (f"default (MuJoCo {mujoco.mujoco.time_step * 1e3:.0f} ms steps, one arm)", mujoco),
    ]
    costs = []
    for name, scenario in [*rows, (f"default (MuJoCo, {args.batch} arms in lockstep)", mujoco)]:
        if len(costs) < len(rows):
            cost, results = core_seconds(scenario, misalignments)
        else:
            cost, results = batch_core_seconds(scenario, drawn, args.batch)
        costs.append(cost)
        baseline = costs[0]  # the paper protocol, the first row
        print(
            f"{scenario.simulation.engine:<7} {name:<44} {cost:6.3f} core-s/sample  {baseline / cost:6.1f}x cheaper than the paper protocol here  "
            f"{PAPER_CORE_SECONDS_PER_SAMPLE / cost:6.1f}x cheaper than the paper's  failed {sum(not r.ok for r in results)}"
        )
    for engine, row in (("Drake", 2), ("MuJoCo, one arm", 4)):
        ratio = costs[0] / costs[row]  # the paper protocol over the default
        print(f"headline, {engine}: the default probe costs {100.0 / ratio:.1f} % of the paper protocol ({ratio:.1f}x; goal {GOAL:.0f}x, "
              f"{'met' if ratio >= GOAL else 'not met'})")
    costs = interleaved_batch_costs(load_scenario("paper"), mujoco, drawn[: args.batch], args.batch, args.rounds)
    median = print_rounds(f"MuJoCo, {args.batch} arms in lockstep", costs)
    print(f"headline, MuJoCo, batch of {args.batch}: the default probe costs {100.0 / median:.1f} % of the paper protocol ({median:.1f}x, "
          f"the median of {args.rounds} interleaved rounds; goal {GOAL:.0f}x, {'met' if median >= GOAL else 'not met'})")


if __name__ == "__main__":
    main()
