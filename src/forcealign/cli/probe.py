"""``forcealign simulate`` and ``sweep``: run, write files, summarise."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from forcealign.cli.errors import check_probe
from forcealign.control.record import ProbeResult
from forcealign.reports.plots import plot_sweep, plot_wrench_series
from forcealign.scenario import PlanarAxis, PlanarPose, ScenarioConfig
from forcealign.sim import engines
from forcealign.sim.episode import ProbeRequest
from forcealign.sim.sweep import sweep
from forcealign.visualization import head_top, local_meshcat, write_recording


def summarize(result: ProbeResult) -> str:
    dx, dy, dth = result.misalignment
    head = f"misalignment dx={dx * 1e3:+.2f} mm dy={dy * 1e3:+.2f} mm dtheta={math.degrees(dth):+.2f} deg"
    if not result.ok:
        return f"{head}\nstatus: failed ({result.error})"
    f, t = np.round(result.wrench[:3], 3), np.round(result.wrench[3:], 4)
    return "\n".join(
        [
            head,
            f"settled force F_So_W (N): {f.tolist()}  torque (N m): {t.tolist()}",
            f"engaged: {result.engaged}  peak |F|: {result.peak_force:.2f} N  "
            f"first contact: {result.first_contact_time:.3f} s  settled {result.settle_time:.3f} s after contact",
            f"socket tip p_WT (m): {np.round(result.tip_position, 5).tolist()}",
            f"q (rad): {np.round(result.q, 4).tolist()}",
            f"simulated {result.sim_time:.2f} s in {result.compute_time:.2f} s of compute",
        ]
    )


def run_simulate(
    scenario: ScenarioConfig,
    misalignment: PlanarPose,
    *,
    screw_pose: PlanarPose | None = None,
    json_path: Path | None = None,
    plot: Path | None = None,
    record: Path | None = None,
) -> str:
    meshcat = local_meshcat() if record is not None else None
    result = engines.simulator(scenario, meshcat=meshcat).run(ProbeRequest(misalignment, screw_pose))
    check_probe(result.ok, result.error, f"--dx {misalignment.x:g} --dy {misalignment.y:g} --dtheta {misalignment.theta:g}")
    lines = [summarize(result)]
    if json_path is not None:
        lines.append(f"wrote {write_json(json_path, {'scenario': scenario.model_dump(), 'result': result.to_dict()})}")
    if plot is not None and result.ok:
        lines.append(f"wrote {plot_wrench_series(result, plot)}")
    if meshcat is not None and record is not None:
        screw = screw_pose or scenario.scene.screw_pose
        lines.append(f"wrote {write_recording(meshcat, record, look_at=head_top(scenario, screw))}")
    return "\n".join(lines)


def run_sweep(
    scenario: ScenarioConfig,
    axis: PlanarAxis,
    start: float,
    stop: float,
    steps: int,
    *,
    plot: Path | None = None,
    json_path: Path | None = None,
) -> str:
    results = sweep(engines.simulator(scenario), axis, start, stop, steps)
    index = ("x", "y", "theta").index(axis)
    for r in results:
        check_probe(r.ok, r.error, f"--axis {axis} offset {r.misalignment[index]:g}")
    lines = [f"{'offset':>10} {'fx':>8} {'fy':>8} {'fz':>8} {'tx':>8} {'ty':>8} {'tz':>8}  engaged  peak|F|"]
    for r in results:
        w = r.wrench
        lines.append(
            f"{r.misalignment[index]:>10.4f} " + " ".join(f"{v:8.3f}" for v in w) + f"  {str(r.engaged):>7}  {r.peak_force:6.2f}"
        )
    if plot is not None:
        lines.append(f"wrote {plot_sweep(results, axis, plot)}")
    if json_path is not None:
        write_json(json_path, {"axis": axis, "results": [_settled(r) for r in results]})
        lines.append(f"wrote {json_path}")
    return "\n".join(lines)


def _settled(result: ProbeResult) -> dict:
    record = result.to_dict()
    record.pop("series_time")
    record.pop("series_wrench")
    return record


def write_json(path: Path, payload: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")  # a stop mid-write leaves no half a file at path
    partial.write_text(json.dumps(payload, indent=1, allow_nan=True))
    partial.replace(path)
    return path
