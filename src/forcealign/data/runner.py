"""What a worker does with a batch of sample requests: run them, and never let one raise.

A runner factory is a picklable callable ``factory(scenario) -> runner`` called once
per worker; ``runner(requests) -> list`` gives, for each request in order, a
:class:`ProbeResult`'s fields or the exception that stopped it. Making the factory a
parameter lets tests inject failures; the default runs the engine's own batch
(``forcealign.sim.engines``): Drake one probe after another, MuJoCo a batch of arms in
lockstep, the Python cost of a step shared.
A row does not depend on the batch it ran in.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from forcealign.control.record import ProbeResult, describe_failure
from forcealign.data.plan import SampleRequest
from forcealign.scenario import PlanarPose, ScenarioConfig

Runner = Callable[[Sequence[SampleRequest]], list]
RunnerFactory = Callable[[ScenarioConfig], Runner]


def one_by_one(run: Callable[[SampleRequest], dict]) -> Runner:
    """A runner of a function of one request: the requests in turn, each one's exception its own."""

    def runner(requests: Sequence[SampleRequest]) -> list:
        results: list = []
        for request in requests:
            try:
                results.append(run(request))
            except Exception as exc:  # noqa: BLE001 - one sample's failure is its row, not the batch's
                results.append(exc)
        return results

    return runner


def probe_runner(scenario: ScenarioConfig) -> Runner:
    """The default: the scenario's engine's batch (``forcealign.sim.engines.batch``), one per
    batch size a worker is handed where the engine steps its arms together (a plan's last
    batch may be shorter), one for every size otherwise; each request in its own cell when
    the scenario is perturbed (``forcealign.sim.world``). The first is built here, so that
    an engine that cannot be built fails the worker at once rather than every row."""
    # The engine loads in the worker that simulates, not in the process that plans a collection.
    from forcealign.sim import engines
    from forcealign.sim.episode import ProbeRequest
    from forcealign.sim.world import draw_world

    by_size = engines.ENGINES[scenario.simulation.engine].steps_together
    batches: dict[int, engines.ProbeBatch] = {1: engines.batch(scenario, 1)}

    def job(request: SampleRequest):
        x, y, theta = request.screw_pose
        dx, dy, dtheta = request.misalignment
        probe = ProbeRequest(misalignment=PlanarPose(x=dx, y=dy, theta=dtheta), screw_pose=PlanarPose(x=x, y=y, theta=theta))
        return draw_world(scenario, request.sample_id, "sample"), probe

    def runner(requests: Sequence[SampleRequest]) -> list:
        jobs: list = []
        for request in requests:
            try:
                jobs.append(job(request))
            except Exception as exc:  # noqa: BLE001 - a request that cannot start is its own failed row
                jobs.append(exc)
        runnable = [j for j in jobs if not isinstance(j, Exception)]
        if not runnable:
            return jobs
        size = len(runnable) if by_size else 1
        if size not in batches:
            batches[size] = engines.batch(scenario, size)
        done = iter(batches[size].run(runnable))
        return [j if isinstance(j, Exception) else _row(next(done)) for j in jobs]

    return runner


def _row(result) -> dict | BaseException:
    return result.to_dict() if isinstance(result, ProbeResult) else result


def run_samples(runner: Runner, requests: Sequence[SampleRequest]) -> list[dict]:
    """Dataset rows, one per request. An exception (the paper saw Drake solver crashes)
    becomes that sample's failed row; one of the whole batch, every sample's."""
    start = time.perf_counter()
    try:
        results = runner(requests)
        if len(results) != len(requests):
            raise RuntimeError(f"the runner gave {len(results)} results for {len(requests)} requests")
    except Exception as exc:  # noqa: BLE001 - any failure of a batch must not stop the run
        results = [exc] * len(requests)
    rows = []
    for request, result in zip(requests, results):
        row = _failed(request, result, time.perf_counter() - start) if isinstance(result, BaseException) else result
        row["sample_id"] = request.sample_id
        rows.append(row)
    return rows


def _failed(request: SampleRequest, exc: BaseException, seconds: float) -> dict:
    estimate = tuple(p + m for p, m in zip(request.screw_pose, request.misalignment))
    return ProbeResult(
        status="failed",
        error=describe_failure(exc),
        screw_pose=request.screw_pose,
        estimated_pose=estimate,  # type: ignore[arg-type]
        misalignment=request.misalignment,
        compute_time=seconds,
    ).to_dict()
