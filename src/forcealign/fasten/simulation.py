"""The fastening loop in simulation: the simulation side of ``forcealign.fasten``.

:class:`forcealign.fasten.loop.FasteningLoop` knows only the robot interface; here it
runs on the scenario's engine (:class:`forcealign.sim.episode.SimulatedRobot`, from
``forcealign.sim.engines``), which also holds the world the
controller does not know: where the screw really stands and, in a perturbed scenario,
the trial's cell (``forcealign.sim.world``).
"""

from __future__ import annotations

from pydrake.geometry import Meshcat

from forcealign.control.probe import SurfaceBelief
from forcealign.fasten.config import FasteningConfig
from forcealign.fasten.loop import FasteningLoop
from forcealign.fasten.predictors import OraclePredictor, Predictor
from forcealign.fasten.records import FasteningTrial, TrialResult
from forcealign.scenario import ScenarioConfig
from forcealign.sim import engines
from forcealign.sim.world import WorldDraw, draw_world


class FasteningSimulator:
    """The loop in simulation, built once (simulator and predictor); each
    :meth:`run` stands the screw at the trial's true pose, in the trial's cell when the
    scenario is perturbed, and resets the arm."""

    def __init__(self, scenario: ScenarioConfig, config: FasteningConfig, predictor: Predictor, meshcat: Meshcat | None = None):
        self.scenario = scenario
        # The loop may zero the sensor before each descent (config.tare_window), so it reads a tareable model.
        self.robot = engines.simulator(scenario, meshcat=meshcat, tareable=config.tare_window > 0.0)
        self.loop = FasteningLoop(self.robot, scenario, config, predictor)
        self.world: WorldDraw = draw_world(scenario, 0)  # the cell of the trial that runs (or ran last)

    def run(self, trial: FasteningTrial) -> TrialResult:
        if trial.true_pose is None:
            raise ValueError(f"trial {trial.trial_id}: a simulated trial needs the screw's true pose")
        self.world = draw_world(self.scenario, trial.trial_id)
        self.robot.use_world(self.world)
        self.robot.place_screw(trial.true_pose)
        if isinstance(self.loop.predictor, OraclePredictor):  # a test device: each trial's truth and error stream
            self.loop.predictor.start_trial(trial.trial_id, trial.true_pose, trial.estimate)
        result = self.loop.run(trial)
        if result.success and not self._seated():
            result.success, result.failure_cause = False, "false_engagement"
        return result

    def _seated(self) -> bool:
        """The bit, where it is now, in the engaged window of the real head: the trial's cell's
        surface, which the controller knew only as well as its belief (a touch-off, or the
        configured height)."""
        real = SurfaceBelief.of(self.world.scenario)
        return real.is_engaged(float(self.robot.tip_pose().translation()[2]))
