"""Ray backend: the same work on a Ray cluster, one actor (one simulator) per worker.

Ray is optional and imported only here. ``address=None`` starts a private local Ray
with ``workers`` CPUs; ``"auto"`` or ``"ray://host:10001"`` joins a running cluster,
whose nodes need forcealign installed in the same version (info.json records it).

A node can die mid-collection (its raylet killed, the machine gone): its actors die with
it, and the samples they held go to the actors left, so the collection still finishes
with every sample of the plan once. A sample whose actor dies :data:`MAX_ACTOR_DEATHS`
times is a crash inside the simulator rather than a lost node, and ends the run; so
does losing every actor. Either way the finished samples are saved, and rerunning the
command resumes.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Iterable, Iterator, Sequence

from forcealign.data.errors import CollectionError
from forcealign.data.plan import SampleRequest
from forcealign.data.runner import RunnerFactory, run_samples
from forcealign.scenario import ScenarioConfig

QUEUE_PER_ACTOR = 2
CONNECT_TIMEOUT_S = 5.0
MAX_ACTOR_DEATHS = 2  # a sample whose actor died this often crashes the simulator itself


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Fail in one line, within ``timeout_s``, when nothing listens at a Ray cluster's
    host:port: ray.init itself retries for minutes. "auto" is resolved by Ray, which fails
    fast when it finds no running cluster."""
    if address == "auto":
        return
    target = address.removeprefix("ray://")
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit():
        raise CollectionError(f"--address {address!r}: give auto, host:port or ray://host:port")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise CollectionError(f"--address {address}: no Ray cluster answers there within {timeout_s:g} s ({reason})") from None


class _SimulatorActor:
    def __init__(self, scenario_json: str, factory: RunnerFactory):
        self._runner = factory(ScenarioConfig.model_validate_json(scenario_json))

    def run(self, batch: Sequence[SampleRequest]) -> list[dict]:
        return run_samples(self._runner, batch)


def run_ray(
    scenario: ScenarioConfig,
    batches: Iterable[Sequence[SampleRequest]],
    workers: int,
    factory: RunnerFactory,
    address: str | None = None,
) -> Iterator[dict]:
    """Yield one row per request of every batch, a batch's rows when it finishes."""
    try:
        import ray
    except ImportError as exc:
        raise CollectionError("backend 'ray' needs Ray: pip install 'ray==2.60.0'") from exc

    started_here = not ray.is_initialized()
    if started_here:
        # Ray reports usage statistics over the network unless told not to.
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, logging_level="warning")
        else:
            check_reachable(address)
            try:
                ray.init(address=address, log_to_driver=False, logging_level="warning")
            except ConnectionError as exc:
                raise CollectionError(f"--address {address}: {str(exc).splitlines()[0]}") from None
    try:
        actor_class = ray.remote(num_cpus=1)(_SimulatorActor)
        actors = {index: actor_class.remote(scenario.model_dump_json(), factory) for index in range(workers)}
        pending = iter(batches)
        returned: list[Sequence[SampleRequest]] = []  # batches of a dead actor, to run again first
        in_flight: dict = {}  # object ref -> (index of the actor running it, its batch)
        sent: dict[int, list] = {index: [] for index in actors}  # each actor's refs in flight, in the order it runs them
        deaths: dict[int, int] = {}  # a batch's first sample id -> how often the actor running it died
        while True:
            for index, actor in actors.items():
                while len(sent[index]) < QUEUE_PER_ACTOR:
                    batch = returned.pop() if returned else next(pending, None)
                    if batch is None:
                        break
                    ref = actor.run.remote(batch)
                    in_flight[ref] = (index, batch)
                    sent[index].append(ref)
            if not in_flight:
                return
            done, _ = ray.wait(list(in_flight), num_returns=1)
            for ref in done:
                index, batch = in_flight.pop(ref)
                try:
                    rows = ray.get(ref)
                except ray.exceptions.RayActorError as exc:
                    # An actor runs its tasks in the order sent: of those it held, the ones that finished
                    # before it died are kept, the oldest unfinished one was running when it died and is
                    # the only one marked, and the rest waited behind it.
                    held, finished = [], []
                    for other in sent.pop(index):
                        if other == ref:
                            held.append(batch)
                            continue
                        other_batch = in_flight.pop(other)[1]
                        try:
                            finished.extend(ray.get(other, timeout=0))
                        except (ray.exceptions.RayActorError, ray.exceptions.GetTimeoutError):
                            held.append(other_batch)
                    yield from finished
                    ids = [request.sample_id for request in held[0]]
                    running = ids[0]
                    label = f"sample {running}" if len(ids) == 1 else f"the batch of {len(ids)} samples from sample {running}"
                    deaths[running] = deaths.get(running, 0) + 1
                    cause = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                    if deaths[running] >= MAX_ACTOR_DEATHS:
                        raise CollectionError(
                            f"{label}'s Ray actor died {deaths[running]} times (a crash inside "
                            f"the simulator; the last: {cause}); the finished samples are saved: rerun the same command to resume"
                        ) from exc
                    actors.pop(index)
                    if not actors:
                        raise CollectionError(
                            f"every Ray actor died (the last: {cause}); the finished samples are saved: rerun the same "
                            "command to resume"
                        ) from exc
                    returned.extend(reversed(held))  # returned.pop() takes the oldest first
                    continue
                sent[index].remove(ref)
                yield from rows
    finally:
        if started_here:
            ray.shutdown()
