"""What a tilt scan reads, tilt by tilt, with SAP's near-rigid regularisation on and off.

For a few misalignments it runs a probe with the scan and prints, at each tilt's read time,
the contact offset the scan records (from the wrench, r = (-L Fx - My) / Fz), the centre
of pressure of Drake's hydroelastic contact surfaces (force-weighted centroids, from the bit
axis), the lateral force on the bit, the axial force and how far the tip has slid since
the scan began; then each tilt run alone from level. With the regularisation off, a tilt
of a centred, turned bit can stay on the corner the previous tilt loaded (the tip slides
instead of rocking over), so the sequence reads differently from the tilts taken alone.

    .venv/bin/python benchmarks/scan_reading.py [--thresholds 1 0]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from _common import machine
from forcealign.analysis.inspect import scan_by_tilt
from forcealign.scenario import SCAN_DIRECTIONS, PlanarPose, apply_overrides, load_scenario
from forcealign.sim.episode import ProbeSimulator

CASES = {
    "centred, turned +25 deg": PlanarPose(theta=math.radians(25.0)),
    "centred, turned -25 deg": PlanarPose(theta=math.radians(-25.0)),
    "off (+3, 0) mm": PlanarPose(x=0.003),
    "off (0, -3) mm, +10 deg": PlanarPose(y=-0.003, theta=math.radians(10.0)),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--thresholds", type=float, nargs="+", default=[1.0, 0.0])
    args = parser.parse_args()
    print(f"machine: {machine()}")
    base = load_scenario("scan")
    for threshold in args.thresholds:
        scenario = apply_overrides(base, [f"simulation.sap_near_rigid_threshold={threshold}"])
        scan = scenario.probe.scan
        simulator = ProbeSimulator(apply_overrides(scenario, ["probe.scan=null"]))  # the scan is stepped here
        for label, misalignment in CASES.items():
            rows = scan_by_tilt(simulator, misalignment, scan)
            recorded = np.array([r["recorded"] for r in rows]) * 1e3
            cop = np.array([r["cop"] for r in rows]) * 1e3
            print(f"threshold {threshold:g}, {label}: mean recorded ({recorded[:, 0].mean():+.2f}, {recorded[:, 1].mean():+.2f}) "
                  f"mm, mean CoP ({cop[:, 0].mean():+.2f}, {cop[:, 1].mean():+.2f}) mm")
            for k, r in enumerate(rows):
                print(f"   tilt {k}: recorded ({1e3 * r['recorded'][0]:+6.2f}, {1e3 * r['recorded'][1]:+6.2f}) mm  "
                      f"CoP ({1e3 * r['cop'][0]:+6.2f}, {1e3 * r['cop'][1]:+6.2f}) mm  "
                      f"F_lat ({r['lateral'][0]:+6.3f}, {r['lateral'][1]:+6.3f}) N  Fz {r['fz']:5.2f} N  "
                      f"tip moved ({1e3 * r['drift'][0]:+5.2f}, {1e3 * r['drift'][1]:+5.2f}) mm", flush=True)
            alone = [scan_by_tilt(simulator, misalignment, scan, (k,))[0]["cop"] * 1e3 for k in range(SCAN_DIRECTIONS)]
            print("   each tilt alone from level, CoP mm: " + "  ".join(f"({c[0]:+.2f}, {c[1]:+.2f})" for c in alone), flush=True)


if __name__ == "__main__":
    main()
