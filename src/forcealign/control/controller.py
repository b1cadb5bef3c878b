"""The controller, wired once: accommodation (paper Eq. 1) into Cartesian impedance (Eq. 2).

The simulation (``forcealign.sim.scene``) and the robot over LCM
(``forcealign.robot.lcm``) both add it to their diagrams through :func:`add_controller`,
so the two run the same systems with the same gains; they differ only in what they
connect it to (the plant's state and actuation, or the driver's status and command)
and in what the robot itself does under the commanded torque (gravity compensation on
an iiwa in torque-only mode).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort

from forcealign.control.accommodation import AccommodationController
from forcealign.control.impedance import CartesianImpedanceController
from forcealign.scenario import ScenarioConfig


@dataclass(frozen=True)
class Controller:
    """The controller's systems in a diagram, and its ports."""

    accommodation: AccommodationController
    impedance: CartesianImpedanceController
    wrench: InputPort  # F_So_W, tared, in W: what the accommodation law reads
    torque: OutputPort  # the joint torques to command


def add_controller(
    builder: DiagramBuilder,
    control_plant: MultibodyPlant,
    tip_frame: Frame,
    scenario: ScenarioConfig,
    *,
    period: float,
    arm_state: OutputPort,
    compensate_gravity: bool = True,
    torque_limit_fraction: float = 1.0,
) -> Controller:
    """Add the accommodation and impedance controllers, updated every ``period`` s, with
    the gains and rest posture of ``scenario``. ``control_plant`` is the controller's own
    model of the arm and tool (``forcealign.models.arm.build_control_plant``) and
    ``tip_frame`` its task frame; ``arm_state`` gives (q, v). ``compensate_gravity``
    False leaves gravity to a robot whose own controller compensates it under the
    commanded torque; the torque is clipped to ``torque_limit_fraction`` of the arm's
    effort limits. The caller connects :attr:`Controller.wrench` and :attr:`Controller.torque`."""
    gains = scenario.controller
    accommodation = builder.AddSystem(AccommodationController(period, gains.accommodation_gain))
    impedance = builder.AddSystem(
        CartesianImpedanceController(
            control_plant,
            tip_frame,
            gains,
            np.array(scenario.scene.arm_home),
            compensate_gravity=compensate_gravity,
            torque_limit_fraction=torque_limit_fraction,
        )
    )
    builder.Connect(arm_state, impedance.arm_state_input())
    builder.Connect(accommodation.GetOutputPort("X_WC"), impedance.pose_input())
    builder.Connect(accommodation.GetOutputPort("V_WC"), impedance.velocity_input())
    builder.Connect(accommodation.GetOutputPort("lateral_stiffness_scale"), impedance.lateral_stiffness_scale_input())
    return Controller(accommodation, impedance, accommodation.wrench_input(), impedance.get_output_port())
