"""Measuring what one sample costs on this machine, for ``list_presets`` estimates."""

from __future__ import annotations

import statistics

from forcealign.data.plan import plan_samples
from forcealign.data.runner import probe_runner, run_sample
from forcealign.data.spec import DatasetSpec


def measure_sample_cost(spec: DatasetSpec, samples: int = 3) -> float:
    """Median core-seconds per sample over the first ``samples`` requests of ``spec``'s plan.

    The diagram is built before timing starts, as a collection worker builds it once.
    """
    scenario = spec.scenario_config()
    plan = plan_samples(spec, scenario)
    runner = probe_runner(scenario)
    # The first episode in a process pays one-off costs (lazy geometry and solver set-up).
    run_sample(runner, plan.request(0))
    rows = [run_sample(runner, plan.request(i)) for i in range(min(samples, len(plan)))]
    return statistics.median(row["compute_time"] for row in rows)
