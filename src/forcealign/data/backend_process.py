"""Local process pool: one worker process per core, each holding its own simulator."""

from __future__ import annotations

import multiprocessing
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from forcealign.data.errors import CollectionError
from forcealign.data.plan import SampleRequest
from forcealign.data.runner import Runner, RunnerFactory, run_sample
from forcealign.scenario import ScenarioConfig

# Requests queued per worker: enough to hide the hand-over, few enough that a kill loses little.
QUEUE_PER_WORKER = 2

_runner: Runner | None = None


def _init_worker(scenario_json: str, factory: RunnerFactory) -> None:
    global _runner
    _runner = factory(ScenarioConfig.model_validate_json(scenario_json))


def _run(request: SampleRequest) -> dict:
    assert _runner is not None, "worker initializer did not run"
    return run_sample(_runner, request)


def run_process_pool(
    scenario: ScenarioConfig, requests: Iterable[SampleRequest], workers: int, factory: RunnerFactory
) -> Iterator[dict]:
    """Yield one row per request, in completion order."""
    # spawn: forking a parent that has imported Drake copies its threads' locks mid-state.
    context = multiprocessing.get_context("spawn")
    pending = iter(requests)
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=context, initializer=_init_worker,
        initargs=(scenario.model_dump_json(), factory),
    ) as pool:
        in_flight: set[Future] = set()
        try:
            while True:
                for request in pending:
                    in_flight.add(pool.submit(_run, request))
                    if len(in_flight) >= workers * QUEUE_PER_WORKER:
                        break
                if not in_flight:
                    return
                done, in_flight = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    yield future.result()
        except BrokenProcessPool as exc:
            raise CollectionError(
                "a worker process died (a crash inside the simulator, or out of memory); the finished "
                "samples are saved: rerun the same command to resume"
            ) from exc
        finally:
            for future in in_flight:
                future.cancel()
