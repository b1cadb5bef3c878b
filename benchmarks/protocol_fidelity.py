"""The default probe protocol against the reference (the paper's, SAP 1 ms, 4 s + 2 s):
core-seconds per sample for both, their ratio, the ratio against the paper's ~14
core-seconds, and the per-feature deviation on the same misalignments.

    .venv/bin/python benchmarks/protocol_fidelity.py [--samples 24] [--set simulation.time_step=0.0125 ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import PAPER_CORE_SECONDS_PER_SAMPLE, core_seconds, machine, print_report
from forcealign.analysis.fidelity import FidelityTolerance, compare
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario


def spread_misalignments(count: int, seed: int = 0) -> list[PlanarPose]:
    """Covers the whole training range: dx, dy in [-15, 15] mm, dtheta in [-30, 30] deg, the aligned case first."""
    rng = np.random.default_rng(seed)
    samples = [PlanarPose()]
    samples += [
        PlanarPose(x=x, y=y, theta=t)
        for x, y, t in zip(rng.uniform(-0.015, 0.015, count - 1), rng.uniform(-0.015, 0.015, count - 1), rng.uniform(-np.pi / 6, np.pi / 6, count - 1))
    ]
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--samples", type=int, default=24)
    parser.add_argument("--details", action="store_true", help="print every sample's settled force in both")
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="override on the default protocol")
    args = parser.parse_args()
    misalignments = spread_misalignments(args.samples)
    tolerance = FidelityTolerance()
    print(f"machine: {machine()}; {len(misalignments)} misalignments over the whole range")
    ref_cost, reference = core_seconds(load_scenario("reference"), misalignments)
    cost, default = core_seconds(apply_overrides(ScenarioConfig(), args.overrides), misalignments)
    print(f"reference (paper protocol, SAP 1 ms, 4 s + 2 s): {ref_cost:7.3f} core-s/sample  "
          f"(paper: {PAPER_CORE_SECONDS_PER_SAMPLE:.1f}, x{PAPER_CORE_SECONDS_PER_SAMPLE / ref_cost:.1f} cheaper)")
    print(f"default{' + ' + ' '.join(args.overrides) if args.overrides else ''}: {cost:7.3f} core-s/sample  "
          f"x{ref_cost / cost:.1f} cheaper than the reference, x{PAPER_CORE_SECONDS_PER_SAMPLE / cost:.0f} cheaper than the paper")
    report = compare(default, reference, tolerance)
    if args.details:
        for m, c, r in zip(misalignments, default, reference):
            dF = np.linalg.norm(np.subtract(c.wrench[:3], r.wrench[:3]))
            dp = np.abs(np.subtract(c.tip_position, r.tip_position)).max()
            print(f"  d=({m.x * 1e3:6.2f} mm, {m.y * 1e3:6.2f} mm, {np.degrees(m.theta):6.1f} deg)  F {np.round(c.wrench[:3], 3)} "
                  f"ref {np.round(r.wrench[:3], 3)}  |dF| {dF:.3f} N  dp {dp * 1e3:.3f} mm  engaged {c.engaged}/{r.engaged}")
    print_report("fidelity, default vs reference:", report, tolerance)


if __name__ == "__main__":
    main()
