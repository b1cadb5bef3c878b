"""What a worker does with one sample request: run it, and never let it raise.

A runner factory is a picklable callable ``factory(scenario) -> runner`` called once
per worker; ``runner(request) -> dict`` returns a :class:`ProbeResult`'s fields.
Making the factory a parameter lets tests inject failures and lets a second engine
plug in without touching the collection loop.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from forcealign.control.record import ProbeResult, describe_failure
from forcealign.data.plan import SampleRequest
from forcealign.scenario import PlanarPose, ScenarioConfig

Runner = Callable[[SampleRequest], dict]
RunnerFactory = Callable[[ScenarioConfig], Runner]


def probe_runner(scenario: ScenarioConfig) -> Runner:
    """The default: one simulator of the scenario's engine per worker, built here once and
    reset per sample (in the sample's own cell when the scenario is perturbed:
    ``forcealign.sim.world``)."""
    # The engine loads in the worker that simulates, not in the process that plans a collection.
    from forcealign.sim import engines
    from forcealign.sim.episode import ProbeRequest
    from forcealign.sim.world import draw_world

    simulator = engines.simulator(scenario)

    def run(request: SampleRequest) -> dict:
        simulator.use_world(draw_world(scenario, request.sample_id, "sample"))
        x, y, theta = request.screw_pose
        dx, dy, dtheta = request.misalignment
        probe = ProbeRequest(
            misalignment=PlanarPose(x=dx, y=dy, theta=dtheta), screw_pose=PlanarPose(x=x, y=y, theta=theta)
        )
        return simulator.run(probe).to_dict()

    return run


def run_sample(runner: Runner, request: SampleRequest) -> dict:
    """One dataset row. An exception (the paper saw Drake solver crashes) becomes a failed row."""
    start = time.perf_counter()
    try:
        row = runner(request)
    except Exception as exc:  # noqa: BLE001 - any failure of one sample must not stop the run
        estimate = tuple(p + m for p, m in zip(request.screw_pose, request.misalignment))
        failed = ProbeResult(
            status="failed",
            error=describe_failure(exc),
            screw_pose=request.screw_pose,
            estimated_pose=estimate,  # type: ignore[arg-type]
            misalignment=request.misalignment,
            compute_time=time.perf_counter() - start,
        )
        row = failed.to_dict()
    row["sample_id"] = request.sample_id
    return row
