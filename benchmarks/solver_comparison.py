"""Why SAP is the default: settled wrench, creep and cost of each discrete solver.

A bit resting on the head with a lateral offset should stay put (friction 0.7 far
exceeds |F_lateral| / F_z). 'creep' is how far the tip slides while the command
holds still: the tip after the descent against the tip after a further --hold seconds.

    .venv/bin/python benchmarks/solver_comparison.py [--offset 0.003]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from _common import core_seconds, machine
from forcealign.scenario import PlanarPose, apply_overrides, load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--offset", type=float, default=0.003)
    parser.add_argument("--time-step", type=float, default=0.001)
    parser.add_argument("--hold", type=float, default=4.0)
    args = parser.parse_args()
    print(f"machine: {machine()}; dx = {args.offset * 1e3:.1f} mm, time step {args.time_step * 1e3:.0f} ms")
    print(f"{'solver':<8} {'fx':>7} {'fy':>7} {'fz':>7}  {'creep (mm)':>10} {'peak |F|':>8} {'engaged':>7} {'core-s':>7}")
    reference = load_scenario("reference")
    for solver in ("sap", "tamsi", "lagged", "similar"):
        # The reference protocol, with a fixed-length hold: an early settle would hide the creep.
        base = [f"simulation.solver={solver}", f"simulation.time_step={args.time_step}", "probe.stop_when_settled=false"]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, (at_descent_end,) = core_seconds(apply_overrides(reference, [*base, "probe.settle_duration=0"]), [PlanarPose(x=args.offset)])
            scenario = apply_overrides(reference, [*base, f"probe.settle_duration={args.hold}"])
            cost, (result,) = core_seconds(scenario, [PlanarPose(x=args.offset)])
        if not (result.ok and at_descent_end.ok):
            print(f"{solver:<8} failed: {result.error or at_descent_end.error}")
            continue
        creep = np.hypot(*(np.array(result.tip_position[:2]) - np.array(at_descent_end.tip_position[:2])))
        fx, fy, fz = result.wrench[:3]
        print(f"{solver:<8} {fx:7.3f} {fy:7.3f} {fz:7.3f}  {creep * 1e3:10.3f} {result.peak_force:8.2f} {str(result.engaged):>7} {cost:7.2f}")


if __name__ == "__main__":
    main()
