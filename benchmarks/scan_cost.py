"""Core-seconds per scan probe (descent, settle and six tilts) against the paper's
protocol for a plain probe, measured in the same run, and the scan's fidelity to the
1 ms reference scan on the same misalignments.

    .venv/bin/python benchmarks/scan_cost.py [--samples N] [--batch N] [--rounds N]

Rows: the paper's protocol (a plain probe: TAMSI, 1 ms, 4 s + 2 s; the baseline of the
ratio), the reference scan (the same protocol with SAP and the scan, 1 ms) and the
`scan` preset (10 ms) in each engine, and in MuJoCo also ``--batch`` arms stepped together
(``--batch`` misalignments of the same draw, as a MuJoCo collection worker runs them). The
headline is the scan's ratio to the paper's protocol against the goal of 33x. MuJoCo's batch
headline is the median over ``--rounds`` rounds, each timing one paper-protocol probe and
then one batch, so that the machine's drift between rounds stays out of the ratio. Half the
misalignments lie within the fine scan model's 3 mm, half over the whole +-15 mm.
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import batch_core_seconds, core_seconds, interleaved_batch_costs, machine, print_report, print_rounds
from forcealign.analysis.fidelity import ScanFidelityTolerance, compare_scans, reference_scan_scenario
from forcealign.scenario import PlanarPose, apply_overrides, load_scenario

GOAL = 33.0


def scan_misalignments(count: int, seed: int) -> list[PlanarPose]:
    rng = np.random.default_rng(seed)
    samples = [PlanarPose()]
    for k in range(count - 1):
        reach = 0.003 if k % 2 == 0 else 0.015
        samples.append(PlanarPose(x=rng.uniform(-reach, reach), y=rng.uniform(-reach, reach), theta=rng.uniform(-np.pi / 6, np.pi / 6)))
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=4)
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--batch", type=int, default=16, help="MuJoCo arms stepped together")
    parser.add_argument("--rounds", type=int, default=5, help="rounds of the paper protocol and a MuJoCo batch in turn")
    args = parser.parse_args()
    if args.samples < 1 or args.batch < 1 or args.rounds < 1:
        parser.error(f"--samples {args.samples} --batch {args.batch} --rounds {args.rounds}: each must be >= 1")
    drawn = scan_misalignments(max(args.samples, args.batch), args.seed)
    misalignments = drawn[: args.samples]
    print(f"machine: {machine()}; {args.samples} misalignments")
    paper_cost, _ = core_seconds(load_scenario("paper"), misalignments)
    print(f"{'paper protocol, plain probe (TAMSI, 1 ms)':<44} {paper_cost:6.3f} core-s/sample")
    reference_cost, reference = core_seconds(reference_scan_scenario(), misalignments)
    print(f"{'reference scan (SAP, 1 ms, 4 s + 2 s + scan)':<44} {reference_cost:6.3f} core-s/sample  "
          f"{paper_cost / reference_cost:5.2f}x cheaper than the paper protocol")
    scenario = load_scenario("scan")
    tolerance = ScanFidelityTolerance()
    for engine in ("drake", "mujoco"):
        cost, scans = core_seconds(apply_overrides(scenario, [f"simulation.engine={engine}"]), misalignments)
        ratio = paper_cost / cost
        print(f"{f'{engine}: scan preset ({scenario.simulation.time_step * 1e3:.0f} ms control)':<44} {cost:6.3f} core-s/sample  "
              f"{ratio:5.1f}x cheaper than the paper protocol, {reference_cost / cost:.1f}x than the reference scan")
        print(f"headline, {engine}: a scan probe costs {100.0 / ratio:.1f} % of the paper protocol ({ratio:.1f}x; goal {GOAL:.0f}x, "
              f"{'met' if ratio >= GOAL else 'not met'})")
        # The guard is Drake's (its 10 ms preset against its 1 ms reference); MuJoCo's row is a
        # cross-engine comparison against the same reference, whose differences docs/engines.md explains.
        title = (f"scan fidelity, {engine}'s scan preset vs the reference scan (Drake, 1 ms):" if engine == "drake" else
                 f"cross-engine, {engine}'s scan preset vs Drake's reference scan (not a guard; docs/engines.md's cross-check):")
        print_report(title, compare_scans(scans, reference, tolerance), tolerance)
    cost, _ = batch_core_seconds(apply_overrides(scenario, ["simulation.engine=mujoco"]), drawn, args.batch)
    ratio = paper_cost / cost
    print(f"{f'mujoco: scan preset, {args.batch} arms in lockstep':<44} {cost:6.3f} core-s/sample  {ratio:5.1f}x cheaper than the paper protocol")
    costs = interleaved_batch_costs(load_scenario("paper"), apply_overrides(scenario, ["simulation.engine=mujoco"]), drawn[: args.batch],
                                     args.batch, args.rounds)
    median = print_rounds(f"mujoco: scan preset, {args.batch} arms in lockstep", costs)
    print(f"headline, mujoco in a batch of {args.batch}: a scan probe costs {100.0 / median:.1f} % of the paper protocol "
          f"({median:.1f}x, the median of {args.rounds} interleaved rounds; goal {GOAL:.0f}x, {'met' if median >= GOAL else 'not met'})")


if __name__ == "__main__":
    main()
