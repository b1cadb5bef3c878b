"""Core-seconds per probe episode: the paper's protocol and our default, against the paper's cost.

    .venv/bin/python benchmarks/probe_cost.py [--samples N]
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import PAPER_CORE_SECONDS_PER_SAMPLE, core_seconds, machine
from forcealign.scenario import PlanarPose, ScenarioConfig, load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=4)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    misalignments = [
        PlanarPose(x=x, y=y, theta=t)
        for x, y, t in zip(rng.uniform(-0.015, 0.015, args.samples), rng.uniform(-0.015, 0.015, args.samples), rng.uniform(-0.5, 0.5, args.samples))
    ]
    print(f"machine: {machine()}; {args.samples} misalignments; paper: {PAPER_CORE_SECONDS_PER_SAMPLE:.1f} core-s/sample")
    rows = [
        ("paper protocol (TAMSI, 1 ms, 4 s + 2 s)", load_scenario("paper")),
        ("reference (SAP, 1 ms, 4 s + 2 s)", load_scenario("reference")),
        ("default (SAP, 10 ms, contact phase only)", ScenarioConfig()),
    ]
    baseline = None
    for name, scenario in rows:
        cost, results = core_seconds(scenario, misalignments)
        failed = sum(not r.ok for r in results)
        baseline = baseline or cost
        print(
            f"{name:<42} {cost:6.2f} core-s/sample  x{cost / baseline:5.2f} of paper protocol here  "
            f"x{cost / PAPER_CORE_SECONDS_PER_SAMPLE:6.3f} of the paper's cost  failed {failed}"
        )


if __name__ == "__main__":
    main()
