"""MuJoCo beside Drake on the fidelity guard's misalignments: per-axis settled wrench, the
settle depth and the engaged flag of the default probe, and the scan preset's contact
offsets, judged with the fidelity guard's tolerances (``forcealign.analysis.fidelity``),
Drake's default being the reference. Also the core-seconds of each, and their ratio.

    .venv/bin/python benchmarks/engine_crosscheck.py [--scans 8] [--set mujoco.solref_timeconst=0.006 ...]

The misalignments: the protocol guard's 24 over the whole range (seed 0), then 64 others
(40 over the whole range, 24 within 3 mm and 10 degrees).
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import PAPER_CORE_SECONDS_PER_SAMPLE, core_seconds, machine, print_report
from forcealign.analysis.fidelity import FidelityTolerance, ScanFidelityTolerance, compare, compare_scans
from forcealign.scenario import PlanarPose, ScenarioConfig, apply_overrides, load_scenario
from protocol_fidelity import spread_misalignments


def near_misalignments(count: int, seed: int) -> list[PlanarPose]:
    rng = np.random.default_rng(seed)
    return [PlanarPose(x=x, y=y, theta=t) for x, y, t in zip(rng.uniform(-3e-3, 3e-3, count), rng.uniform(-3e-3, 3e-3, count),
                                                            rng.uniform(-np.pi / 18, np.pi / 18, count))]


def per_axis(candidate, reference, same_flag: bool = False) -> str:
    ok = [(c, r) for c, r in zip(candidate, reference) if c.ok and r.ok and (c.engaged == r.engaged or not same_flag)]
    d = np.abs(np.array([c.wrench for c, _ in ok]) - [r.wrench for _, r in ok])
    dz = np.abs(np.array([c.tip_position[2] for c, _ in ok]) - [r.tip_position[2] for _, r in ok])
    names = ("fx", "fy", "fz", "tx", "ty", "tz")
    return ", ".join(f"{n} {d[:, i].max():.3f}/{np.median(d[:, i]):.3f}" for i, n in enumerate(names)) + (
        f" (N, N m: max/median); settle depth {dz.max() * 1e3:.3f}/{np.median(dz) * 1e3:.3f} mm")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scans", type=int, default=8, help="scan preset misalignments (the guard's first ones)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="override on the MuJoCo scenario")
    args = parser.parse_args()
    print(f"machine: {machine()}")
    mujoco_overrides = ["simulation.engine=mujoco", *args.overrides]
    sets = {"guard's 24": spread_misalignments(24), "64 others": spread_misalignments(40, seed=1) + near_misalignments(24, seed=2)}
    tolerance = FidelityTolerance()
    for name, misalignments in sets.items():
        drake_cost, drake = core_seconds(ScenarioConfig(), misalignments)
        mujoco_cost, mujoco = core_seconds(apply_overrides(ScenarioConfig(), mujoco_overrides), misalignments)
        print(f"{name}: Drake {drake_cost:.3f} core-s/probe, MuJoCo {mujoco_cost:.3f} (x{drake_cost / mujoco_cost:.2f} of Drake's; "
              f"x{PAPER_CORE_SECONDS_PER_SAMPLE / mujoco_cost:.0f} cheaper than the paper's)")
        print("  per axis |MuJoCo - Drake|: " + per_axis(mujoco, drake))
        for m, c, r in zip(misalignments, mujoco, drake):
            if c.ok and r.ok and c.engaged != r.engaged:
                print(f"  engaged in {'MuJoCo' if c.engaged else 'Drake'} only at ({m.x * 1e3:.2f} mm, {m.y * 1e3:.2f} mm, "
                      f"{np.degrees(m.theta):.1f} deg): tip {c.tip_position[2] * 1e3:.2f} mm in MuJoCo, {r.tip_position[2] * 1e3:.2f} in Drake")
        print("  per axis, where both agree on the engaged flag: " + per_axis(mujoco, drake, same_flag=True))
        print_report(f"  MuJoCo against Drake's default ({name}):", compare(mujoco, drake, tolerance), tolerance)
    if args.scans:
        scan = load_scenario("scan")
        misalignments = [m for m in spread_misalignments(4 * args.scans) if abs(m.x) < 6e-3 and abs(m.y) < 6e-3][: args.scans]
        misalignments = (misalignments + near_misalignments(args.scans, seed=3))[: args.scans]
        drake_cost, drake = core_seconds(scan, misalignments)
        mujoco_cost, mujoco = core_seconds(apply_overrides(scan, mujoco_overrides), misalignments)
        print(f"scan preset, {len(misalignments)} scans: Drake {drake_cost:.3f} core-s/scan, MuJoCo {mujoco_cost:.3f}")
        scan_tolerance = ScanFidelityTolerance()
        print_report("  MuJoCo scans against Drake's:", compare_scans(mujoco, drake, scan_tolerance), scan_tolerance)


if __name__ == "__main__":
    main()
