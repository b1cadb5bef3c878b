"""Collecting a dataset: plan, skip what is done, simulate the rest in parallel, store."""

from __future__ import annotations

import time
from collections.abc import Generator
from dataclasses import dataclass
from pathlib import Path

from forcealign.data.backend_process import run_process_pool
from forcealign.data.errors import SpecError
from forcealign.data.plan import SampleRequest, plan_samples, random_order
from forcealign.data.runner import RunnerFactory, probe_runner
from forcealign.data.spec import DatasetSpec
from forcealign.data.writer import DatasetWriter
from forcealign.parallel import Backend
from forcealign.progress import progress_bar
from forcealign.scenario import ScenarioConfig
from forcealign.sim.engines import ENGINES


@dataclass(frozen=True)
class CollectReport:
    folder: Path
    planned: int
    skipped: int  # already in the folder when the run started (resumed)
    simulated: int  # simulated by this run
    ok: int  # in the whole dataset
    failed: int  # in the whole dataset
    wall_seconds: float  # of this run's simulation phase

    @property
    def complete(self) -> bool:
        return self.ok + self.failed == self.planned


def collect(
    spec: DatasetSpec,
    out_dir: str | Path,
    workers: int = 2,
    backend: Backend = "process",
    address: str | None = None,
    progress: bool = True,
    shard_size: int = 256,
    flush_interval_s: float = 60.0,
    runner_factory: RunnerFactory = probe_runner,
    batch_size: int | None = None,
) -> CollectReport:
    """Collect ``spec`` into ``out_dir``, or resume it: samples already stored are skipped.

    The rows depend only on the spec (and the scenario it names), never on ``workers``,
    ``backend`` or how often the run was interrupted. ``shard_size`` rows, or
    ``flush_interval_s`` seconds of work, make one shard. ``batch_size`` requests go to
    a worker at a time (default: the engine's ``default_batch``, ``forcealign.sim.engines``);
    it changes no row. A batch's rows are journalled as soon as it finishes, so a SIGKILL loses only the
    batches being simulated.
    """
    if workers < 1:
        raise SpecError(f"workers = {workers} must be >= 1")
    if backend not in ("process", "ray"):
        raise SpecError(f"backend = {backend!r} must be 'process' or 'ray'")
    if address is not None and backend != "ray":
        raise SpecError("address is a Ray cluster address; it needs backend='ray'")
    if shard_size < 1:
        raise SpecError(f"shard_size = {shard_size} must be >= 1")
    if batch_size is not None and batch_size < 1:
        raise SpecError(f"batch_size = {batch_size} must be >= 1")
    scenario = spec.scenario_config()
    batch = batch_size or ENGINES[scenario.simulation.engine].default_batch
    plan = plan_samples(spec, scenario)
    folder = Path(out_dir)
    writer = DatasetWriter.open(folder, spec, scenario, plan, shard_size, flush_interval_s)
    skipped = len(writer.done_ids)
    # In random order, so that a collection stopped early is still a uniform sample of the plan.
    todo = [plan.request(int(i)) for i in random_order(len(plan)) if int(i) not in writer.done_ids]
    rows = _rows(scenario, todo, workers, batch, backend, address, runner_factory)
    bar = progress_bar(total=len(plan), initial=skipped, unit="sample", desc=spec.name, enabled=progress)
    start = time.perf_counter()
    try:
        for row in rows:
            writer.add(row)
            bar.update(1)
            bar.set_postfix(failed=writer.failed, refresh=False)
    except BaseException:
        rows.close()  # stop the workers before touching the disk again
        bar.close()
        writer.abort()
        raise
    bar.close()
    writer.close()
    return CollectReport(
        folder=folder, planned=len(plan), skipped=skipped, simulated=len(todo),
        ok=writer.ok, failed=writer.failed, wall_seconds=time.perf_counter() - start,
    )


def _rows(scenario: ScenarioConfig, todo: list[SampleRequest], workers: int, batch: int, backend: Backend,
          address: str | None, factory: RunnerFactory) -> Generator[dict, None, None]:
    if not todo:
        return
    # No more per batch than leaves every worker one.
    batch = max(1, min(batch, len(todo) // workers))
    batches = [todo[start : start + batch] for start in range(0, len(todo), batch)]
    workers = min(workers, len(batches))
    if backend == "ray":
        from forcealign.data.backend_ray import run_ray  # Ray is optional: import it only when asked for

        yield from run_ray(scenario, batches, workers, factory, address)
    else:
        yield from run_process_pool(scenario, batches, workers, factory)
