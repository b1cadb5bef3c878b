"""Local process pool: one worker process per core, each holding its own simulator and
running a batch of requests at a time."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures.process import BrokenProcessPool

from forcealign.data.errors import CollectionError
from forcealign.data.plan import SampleRequest
from forcealign.data.runner import Runner, RunnerFactory, run_samples
from forcealign.parallel import imap_unordered
from forcealign.scenario import ScenarioConfig

_runner: Runner | None = None


def _init_worker(scenario_json: str, factory: RunnerFactory) -> None:
    global _runner
    _runner = factory(ScenarioConfig.model_validate_json(scenario_json))


def _run(batch: Sequence[SampleRequest]) -> list[dict]:
    assert _runner is not None, "worker initializer did not run"
    return run_samples(_runner, batch)


def run_process_pool(
    scenario: ScenarioConfig, batches: Iterable[Sequence[SampleRequest]], workers: int, factory: RunnerFactory
) -> Iterator[dict]:
    """Yield one row per request of every batch, a batch's rows when it finishes."""
    try:
        for rows in imap_unordered(_run, batches, workers, _init_worker, (scenario.model_dump_json(), factory)):
            yield from rows
    except BrokenProcessPool as exc:
        raise CollectionError(
            "a worker process died (a crash inside the simulator, or out of memory); the finished "
            "samples are saved: rerun the same command to resume"
        ) from exc
