"""What a tilt scan reads, tilt by tilt, with SAP's near-rigid regularisation on and off.

For a few misalignments it runs a probe with the scan and prints, at each tilt's read time,
the contact offset the scan records (from the wrench, r = (-L Fx - My) / Fz), the centre
of pressure of Drake's hydroelastic contact surfaces (force-weighted centroids, from the bit
axis), the lateral force on the bit and the axial force. The two columns differ by the
lateral force times the bit length over Fz: a lateral force the contact holds by friction
moves the recorded offset away from the true centre of pressure.

    .venv/bin/python benchmarks/scan_reading.py [--thresholds 1 0]
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from _common import machine
from wrench_asymmetry import centre_of_pressure

from forcealign.control.search import ForceRegulated, contact_offset
from forcealign.control.trajectory import PoseTrajectory
from forcealign.data import preset
from forcealign.scenario import SCAN_DIRECTIONS, PlanarPose, apply_overrides
from forcealign.sim.episode import ProbeRequest, ProbeSimulator, in_frame_of
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform, RotationMatrix

CASES = {
    "centred, turned +25 deg": PlanarPose(theta=math.radians(25.0)),
    "centred, turned -25 deg": PlanarPose(theta=math.radians(-25.0)),
    "off (+3, 0) mm": PlanarPose(x=0.003),
    "off (0, -3) mm, +10 deg": PlanarPose(y=-0.003, theta=math.radians(10.0)),
}


def scan_by_tilt(simulator, misalignment: PlanarPose, only: int | None = None) -> list[dict]:
    """The probe's scan (ProbeSimulator.scan's moves), stepped so each read time can be inspected."""
    scan = simulator.scenario.probe.scan
    bare = simulator.bare
    bare.run(ProbeRequest(misalignment))  # descent and settle only; the scan follows here
    yaw = (bare.scenario.scene.screw_pose + misalignment).theta
    accommodation, context = bare.scene.accommodation, bare.accommodation_context
    X_level = accommodation.commanded_pose(context)
    trajectory = PoseTrajectory(X_level, start_time=bare.time)
    reads = []
    for k in range(SCAN_DIRECTIONS) if only is None else (only,):
        axis = np.array([math.cos(yaw + k * math.pi / 3.0), math.sin(yaw + k * math.pi / 3.0), 0.0])
        X_tilted = RigidTransform(RotationMatrix(AngleAxis(scan.tilt, axis)).multiply(X_level.rotation()), X_level.translation())
        trajectory.then_move_to(X_tilted, scan.move_duration).then_hold(scan.hold_duration)
        reads.append(trajectory.end_time)
        trajectory.then_move_to(X_level, scan.move_duration)
    accommodation.set_trajectory(context, ForceRegulated(trajectory, scan.axial))
    frame = PlanarPose(theta=yaw)
    p_start = bare.tip_pose().translation()
    rows = []
    for t in reads:
        bare._simulator.AdvanceTo(t)
        wrench = bare.wrench()
        tip = bare.tip_pose().translation()
        cop, _, _ = centre_of_pressure(bare)
        rows.append({
            "recorded": in_frame_of(frame, contact_offset(wrench, bare.scenario.fastener.bit_length, scan.min_contact_force)),
            "cop": in_frame_of(frame, cop - tip[:2]),
            "lateral": in_frame_of(frame, wrench[:2]),
            "fz": wrench[2],
            "drift": in_frame_of(frame, tip[:2] - p_start[:2]),
        })
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--thresholds", type=float, nargs="+", default=[1.0, 0.0])
    args = parser.parse_args()
    print(f"machine: {machine()}")
    base = preset("scan-coarse").scenario_config()
    for threshold in args.thresholds:
        scenario = apply_overrides(base, [f"simulation.sap_near_rigid_threshold={threshold}"])
        simulator = argparse.Namespace(scenario=scenario, bare=ProbeSimulator(apply_overrides(scenario, ["probe.scan=null"])))
        for label, misalignment in CASES.items():
            rows = scan_by_tilt(simulator, misalignment)
            recorded = np.array([r["recorded"] for r in rows]) * 1e3
            cop = np.array([r["cop"] for r in rows]) * 1e3
            print(f"threshold {threshold:g}, {label}: mean recorded ({recorded[:, 0].mean():+.2f}, {recorded[:, 1].mean():+.2f}) mm, "
                  f"mean CoP ({cop[:, 0].mean():+.2f}, {cop[:, 1].mean():+.2f}) mm")
            for k, r in enumerate(rows):
                print(f"   tilt {k}: recorded ({1e3 * r['recorded'][0]:+6.2f}, {1e3 * r['recorded'][1]:+6.2f}) mm  "
                      f"CoP ({1e3 * r['cop'][0]:+6.2f}, {1e3 * r['cop'][1]:+6.2f}) mm  "
                      f"F_lat ({r['lateral'][0]:+6.3f}, {r['lateral'][1]:+6.3f}) N  Fz {r['fz']:5.2f} N  "
                      f"tip moved ({1e3 * r['drift'][0]:+5.2f}, {1e3 * r['drift'][1]:+5.2f}) mm", flush=True)
            alone = [scan_by_tilt(simulator, misalignment, only=k)[0]["cop"] * 1e3 for k in range(SCAN_DIRECTIONS)]
            print("   each tilt alone from level, CoP mm: " + "  ".join(f"({c[0]:+.2f}, {c[1]:+.2f})" for c in alone), flush=True)


if __name__ == "__main__":
    main()
