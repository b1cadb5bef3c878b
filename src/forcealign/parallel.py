"""A bounded pool of spawned worker processes, each holding state built once.

Collection and evaluation both need it: one simulator per worker, built by the
initializer and reused for every item, results in completion order, and only a
few items queued per worker, so a kill loses little.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, Literal, TypeVar

T = TypeVar("T")
# Where a collection's probes run: a local process pool (this module), or a Ray cluster.
Backend = Literal["process", "ray"]

# Items queued per worker: enough to hide the hand-over, few enough that a kill loses little.
QUEUE_PER_WORKER = 2


def imap_unordered(
    run: Callable[[T], Any],
    items: Iterable[T],
    workers: int,
    initializer: Callable[..., None],
    initargs: tuple = (),
) -> Iterator[Any]:
    """Yield ``run(item)`` for every item, in completion order. A dead worker raises
    ``concurrent.futures.process.BrokenProcessPool``; callers say what it means for them."""
    # spawn: forking a parent that has imported Drake copies its threads' locks mid-state.
    context = multiprocessing.get_context("spawn")
    pending = iter(items)
    with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=initializer, initargs=initargs) as pool:
        in_flight: set[Future] = set()
        try:
            while True:
                for item in pending:
                    in_flight.add(pool.submit(run, item))
                    if len(in_flight) >= workers * QUEUE_PER_WORKER:
                        break
                if not in_flight:
                    return
                done, in_flight = wait(in_flight, return_when=FIRST_COMPLETED)
                # Every finished result first, then the first failure: `done` is a set, and
                # under load a result and a failure can finish in the same wait.
                failed = [future for future in done if future.exception() is not None]
                for future in done:
                    if future.exception() is None:
                        yield future.result()
                if failed:
                    failed[0].result()
        finally:
            for future in in_flight:
                future.cancel()
