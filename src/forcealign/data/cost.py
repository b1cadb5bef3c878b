"""Measuring what one sample costs on this machine, for ``list_presets`` estimates."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

from forcealign.data.plan import plan_samples
from forcealign.data.runner import probe_runner, run_samples
from forcealign.data.spec import DatasetSpec


@dataclass(frozen=True)
class SampleCost:
    core_seconds: float  # CPU time of this process per sample, after warm-up
    wall_seconds: float  # wall time per sample over the same samples
    samples: int
    load: float  # the 1-minute load average when measured
    cores: int

    @property
    def busy(self) -> bool:
        """Other work was running: more runnable processes than cores beside this one."""
        return self.load > self.cores - 0.5

    def describe(self) -> str:
        text = f"per-sample cost: {self.core_seconds:.3f} core-s (marginal, after warm-up, over {self.samples} samples)"
        if self.busy:
            text += (
                f"; the machine is busy (load {self.load:.1f} on {self.cores} cores), and on a shared machine a core-second "
                "runs 2-4x long: measure again when it is idle"
            )
        return text


def measure_sample_cost(spec: DatasetSpec, samples: int = 3) -> SampleCost:
    """Core-seconds per sample over requests 1 .. ``samples`` of ``spec``'s plan, as a
    collection worker pays them: the diagram is built and one episode run (lazy geometry
    and solver set-up) before timing starts. Process CPU time, so time spent waiting for
    a core while another job runs does not count; the load average says whether one did."""
    if samples < 1:
        raise ValueError(f"samples = {samples} must be >= 1")
    scenario = spec.scenario_config()
    plan = plan_samples(spec, scenario)
    runner = probe_runner(scenario)
    ids = [1 + k % (len(plan) - 1) for k in range(samples)] if len(plan) > 1 else [0] * samples
    batch = [plan.request(i) for i in ids]
    # One batch, as a worker is handed them (MuJoCo steps its arms together; Drake runs them
    # in turn), run once first so that what is built for a batch of that size is not timed.
    run_samples(runner, batch)
    cpu, wall = time.process_time(), time.perf_counter()
    run_samples(runner, batch)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    return SampleCost(cpu / samples, wall / samples, samples, os.getloadavg()[0], os.cpu_count() or 1)
