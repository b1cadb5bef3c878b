"""Shared helpers for the benchmark scripts (not a test: prints figures, never fails on speed)."""

from __future__ import annotations

import platform
import time

import numpy as np

from forcealign.control.record import ProbeResult
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.sim import engines
from forcealign.sim.episode import ProbeRequest

# The paper: 41^3 = 68,921 samples in 8.5 h on 32 parallel simulations.
PAPER_CORE_SECONDS_PER_SAMPLE = 8.5 * 3600.0 * 32 / 41**3


def machine() -> str:
    import os

    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"


def print_report(title: str, report, tolerance) -> None:
    """A fidelity report (``forcealign.analysis.fidelity``): its lines under ``title``, then the verdict."""
    print(title)
    for line in report.lines(tolerance):
        print("  " + line)
    print(f"  verdict: {'within tolerance' if report.passes(tolerance) else 'OUTSIDE tolerance'}")


def core_seconds(scenario: ScenarioConfig, misalignments: list[PlanarPose]) -> tuple[float, list[ProbeResult]]:
    """Mean single-core CPU seconds per probe (process time, so other load does not count), in the scenario's engine."""
    simulator = engines.simulator(scenario)
    results, costs = [], []
    for misalignment in misalignments:
        start = time.process_time()
        results.append(simulator.run(ProbeRequest(misalignment)))
        costs.append(time.process_time() - start)
    return float(np.mean(costs)), results


def batch_core_seconds(scenario: ScenarioConfig, misalignments: list[PlanarPose], size: int) -> tuple[float, list]:
    """Mean CPU seconds per probe of MuJoCo arms stepped ``size`` at a time in lockstep
    (``MujocoBatch``; its threads share one core, and process time counts them all), after
    one batch to build what is built lazily."""
    from forcealign.sim.mujoco_robot import MujocoBatch
    from forcealign.sim.world import draw_world

    batch = MujocoBatch(scenario, size)
    world = draw_world(scenario, 0, "sample")
    batch.run([(world, ProbeRequest(m)) for m in misalignments[:size]])
    start = time.process_time()
    results = batch.run([(world, ProbeRequest(m)) for m in misalignments])
    return (time.process_time() - start) / len(misalignments), results
