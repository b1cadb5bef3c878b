"""The engines by name: one place that turns ``simulation.engine`` into a simulated arm
(:class:`forcealign.sim.episode.SimulatedRobot`) or a batch of them.

    robot = engines.simulator(scenario, tareable=True)
    records = engines.batch(scenario, size=16).run(jobs)

Drake (``forcealign.sim.episode.ProbeSimulator``) is the reference: hydroelastic contact
under SAP, with a Meshcat view; a batch of Drake probes runs them in turn on one arm.
MuJoCo (``forcealign.sim.mujoco_robot.MujocoSimulator``) runs the same controller on
MuJoCo's soft-constraint contact (docs/engines.md); a batch steps its arms in lockstep
(``MujocoBatch``). Naming an engine loads neither: each is imported when first asked
for, so that a process that only plans a collection loads no physics.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, get_args

from forcealign.scenario import EngineName, ScenarioConfig

if TYPE_CHECKING:
    from pydrake.geometry import Meshcat

    from forcealign.control.record import ProbeResult
    from forcealign.sim.episode import ProbeRequest, SimulatedRobot
    from forcealign.sim.world import WorldDraw


class ProbeBatch(Protocol):
    """Probes run as a batch: each (cell, request) on an arm; the records (or what a probe
    raised) in the order of the jobs. A record does not depend on the batch it ran in."""

    def run(self, jobs: Sequence[tuple[WorldDraw, ProbeRequest]]) -> list[ProbeResult | BaseException]: ...


class OneAtATime:
    """A batch on one simulated arm, the probes in turn."""

    def __init__(self, robot: SimulatedRobot):
        self._robot = robot

    def run(self, jobs: Sequence[tuple[WorldDraw, ProbeRequest]]) -> list[ProbeResult | BaseException]:
        results: list[ProbeResult | BaseException] = []
        for world, request in jobs:
            try:
                self._robot.use_world(world)
                results.append(self._robot.run(request))
            except Exception as exc:  # noqa: BLE001 - one probe's failure is its own
                results.append(exc)
        return results


@dataclass(frozen=True)
class Engine:
    """An engine: its simulated arm and its batch (each imported when called), whether a
    batch steps its arms together (so that one is built per size; otherwise one runs any
    number in turn), the batch size a collection worker is handed by default, and whether
    it draws in Meshcat."""

    robot: Callable[[], type[SimulatedRobot]]
    batch: Callable[[ScenarioConfig, int], ProbeBatch]
    steps_together: bool
    default_batch: int  # MuJoCo steps that many arms together; Drake gains nothing from more than one
    viewable: bool


def _drake() -> type[SimulatedRobot]:
    from forcealign.sim.episode import ProbeSimulator

    return ProbeSimulator


def _drake_batch(scenario: ScenarioConfig, size: int) -> ProbeBatch:
    return OneAtATime(_drake()(scenario))


def _mujoco() -> type[SimulatedRobot]:
    from forcealign.sim.mujoco_robot import MujocoSimulator

    return MujocoSimulator


def _mujoco_batch(scenario: ScenarioConfig, size: int) -> ProbeBatch:
    from forcealign.sim.mujoco_robot import MujocoBatch

    return MujocoBatch(scenario, size)


ENGINES: dict[EngineName, Engine] = {
    "drake": Engine(robot=_drake, batch=_drake_batch, steps_together=False, default_batch=1, viewable=True),
    "mujoco": Engine(robot=_mujoco, batch=_mujoco_batch, steps_together=True, default_batch=16, viewable=False),
}
assert set(ENGINES) == set(get_args(EngineName)), "every EngineName needs an engine"
# The engines that draw in Meshcat (a recording, a live view).
VIEWABLE: frozenset[EngineName] = frozenset(name for name, engine in ENGINES.items() if engine.viewable)


def simulator(scenario: ScenarioConfig, *, tareable: bool = False, meshcat: Meshcat | None = None) -> SimulatedRobot:
    """The simulated arm of ``scenario``'s engine. ``tareable``: the sensor is read through
    its model, so the controller can zero it; ``meshcat``: draw there (Drake only)."""
    engine = scenario.simulation.engine
    if meshcat is not None:
        if engine not in VIEWABLE:
            raise ValueError(f"simulation.engine = {engine}: a Meshcat view or recording needs one of {', '.join(sorted(VIEWABLE))}")
        from forcealign.sim.episode import ProbeSimulator

        return ProbeSimulator(scenario, meshcat=meshcat, tareable=tareable)
    return ENGINES[engine].robot()(scenario, tareable=tareable)


def batch(scenario: ScenarioConfig, size: int) -> ProbeBatch:
    """A batch of ``scenario``'s engine for ``size`` probes at a time (it runs any number: more
    in rounds, fewer on part of it)."""
    return ENGINES[scenario.simulation.engine].batch(scenario, size)
