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
    (``MujocoBatch``: its probes share one core and one thread), after
    one batch to build what is built lazily."""
    from forcealign.sim.mujoco_robot import MujocoBatch
    from forcealign.sim.world import draw_world

    batch = MujocoBatch(scenario, size)
    world = draw_world(scenario, 0, "sample")
    batch.run([(world, ProbeRequest(m)) for m in misalignments[:size]])
    start = time.process_time()
    results = batch.run([(world, ProbeRequest(m)) for m in misalignments])
    return (time.process_time() - start) / len(misalignments), results


def interleaved_batch_costs(
    paper: ScenarioConfig, scenario: ScenarioConfig, misalignments: list[PlanarPose], size: int, rounds: int
) -> list[tuple[float, float]]:
    """(paper protocol, MuJoCo batch) CPU seconds per probe in each of ``rounds`` rounds:
    one probe of the paper's protocol, then a batch of ``size`` MuJoCo probes
    (``misalignments``, of one draw), in turn. Each round's ratio compares the two at one
    time, so a drift in the machine's speed between rounds (this kind of VM drifts by up to
    2x within minutes) does not enter it."""
    from forcealign.sim.mujoco_robot import MujocoBatch
    from forcealign.sim.world import draw_world

    reference = engines.simulator(paper)
    batch = MujocoBatch(scenario, size)
    world = draw_world(scenario, 0, "sample")
    jobs = [(world, ProbeRequest(m)) for m in misalignments]
    batch.run(jobs[:size])  # builds what is built lazily, in both
    reference.run(ProbeRequest(misalignments[0]))
    costs = []
    for k in range(rounds):
        start = time.process_time()
        reference.run(ProbeRequest(misalignments[k % len(misalignments)]))
        paper_cost = time.process_time() - start
        start = time.process_time()
        batch.run(jobs)
        costs.append((paper_cost, (time.process_time() - start) / len(jobs)))
    return costs


def print_rounds(label: str, costs: list[tuple[float, float]]) -> float:
    """Each round's ratio and their median (returned)."""
    ratios = [paper / batch for paper, batch in costs]
    median = float(np.median(ratios))
    print(f"{label}, each round's paper protocol probe over its batch's probe: "
          + ", ".join(f"{paper:.2f}/{batch:.3f} = {ratio:.1f}x" for (paper, batch), ratio in zip(costs, ratios)))
    print(f"  median {median:.1f}x over {len(ratios)} rounds (range {min(ratios):.1f}-{max(ratios):.1f}x)")
    return median
