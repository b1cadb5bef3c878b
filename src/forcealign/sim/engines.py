"""The simulated arm by engine name: one place that turns ``simulation.engine`` into a
:class:`forcealign.sim.episode.SimulatedRobot`.

    robot = engines.simulator(scenario, tareable=True)

Drake (``forcealign.sim.episode.ProbeSimulator``) is the reference: hydroelastic contact
under SAP, with a Meshcat view. MuJoCo (``forcealign.sim.mujoco_robot.MujocoSimulator``)
runs the same controller on MuJoCo's soft-constraint contact (docs/engines.md).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import get_args

from pydrake.geometry import Meshcat

from forcealign.scenario import EngineName, ScenarioConfig
from forcealign.sim.episode import ProbeSimulator, SimulatedRobot


def _mujoco() -> type[SimulatedRobot]:
    # Imported when asked for, so a Drake-only run does not load MuJoCo.
    from forcealign.sim.mujoco_robot import MujocoSimulator

    return MujocoSimulator


ENGINES: dict[EngineName, Callable[[], type[SimulatedRobot]]] = {
    "drake": lambda: ProbeSimulator,
    "mujoco": _mujoco,
}
assert set(ENGINES) == set(get_args(EngineName)), "every EngineName needs a simulator"
# The engines that draw in Meshcat (a recording, a live view).
VIEWABLE: frozenset[EngineName] = frozenset({"drake"})


def simulator(scenario: ScenarioConfig, *, tareable: bool = False, meshcat: Meshcat | None = None) -> SimulatedRobot:
    """The simulated arm of ``scenario``'s engine. ``tareable``: the sensor is read through
    its model, so the controller can zero it; ``meshcat``: draw there (Drake only)."""
    engine = scenario.simulation.engine
    if meshcat is not None:
        if engine not in VIEWABLE:
            raise ValueError(f"simulation.engine = {engine}: a Meshcat view or recording needs one of {', '.join(sorted(VIEWABLE))}")
        return ProbeSimulator(scenario, meshcat=meshcat, tareable=tareable)
    return ENGINES[engine]()(scenario, tareable=tareable)
