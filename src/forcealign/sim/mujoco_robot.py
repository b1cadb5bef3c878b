"""The probe cell in MuJoCo as a :class:`forcealign.control.robot.Robot`.

The controller is Drake's, the same systems the Drake simulation and the robot over LCM
run (``forcealign.control.controller.add_controller``), with the sensor's model and the
wrench log, in a small Drake diagram of their own whose inputs are the arm's state and
the wrist wrench. MuJoCo is the world: at every control time (the multiples of
``simulation.time_step``, as Drake's periodic events) the diagram's torque is applied
and MuJoCo steps ``mujoco.time_step`` at a time to the next, holding it. The period
reads as a step of Drake's discrete plant does: the torque comes from the state at the
period's start and the controller's state before its update; the wrench the
controller reads at that time (and the log records) is the mean over the period's
MuJoCo steps, as Drake's reaction force at a time is that of the step from it; then
the controller updates. Between control times nothing moves, so ``advance_to`` stops
on any time, as Drake's simulator does.

The wrist sensor is MuJoCo's force and torque sensors at the sensor face S: what the
flange exerts on the tool, in S. As in ``forcealign.sim.wrist_sensor``, the reading is
the contact wrench on the tool about So, in W: the flange's wrench negated, less the
tool's weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, InputPort, LeafSystem, OutputPort
from pydrake.systems.primitives import PassThrough

from forcealign.control.accommodation import AccommodationController
from forcealign.models.arm import JOINTS, ArmHandles, weight_wrench
from forcealign.scenario import PlanarPose, ScenarioConfig
from forcealign.sim.episode import ControlSystems, SimulatedRobot
from forcealign.sim.mujoco_cell import MujocoCell, build_cell
from forcealign.sim.scene import add_control_side
from forcealign.sim.world import ARM_LINKS, WorldDraw


@dataclass(frozen=True)
class MujocoControl:
    """The controller's diagram (no plant): inputs arm state (q, v), the raw wrist wrench
    (F_So_W) and the tool's pose (for the sensor's model); output the joint torques."""

    diagram: Diagram
    accommodation: AccommodationController
    reading: LeafSystem
    control_plant: MultibodyPlant
    control_arm: ArmHandles
    arm_state: InputPort
    raw_wrench: InputPort
    tool_pose: InputPort | None
    torque: OutputPort


def build_control(scenario: ScenarioConfig, tareable: bool) -> MujocoControl:
    """The controller's half of ``forcealign.sim.scene.build_probe_scene``, with the plant's
    outputs as the diagram's inputs."""
    builder = DiagramBuilder()
    state = builder.AddSystem(PassThrough(2 * JOINTS))
    raw = builder.AddSystem(PassThrough(6))
    # The sensor's model reads the tool's pose from a list of one pose: the diagram's input.
    side = add_control_side(builder, scenario, raw, state.get_output_port(), 0, tareable)
    tool_pose = None if side.sensor_model is None else builder.ExportInput(side.sensor_model.body_poses_input(), "tool_pose")
    controller = side.controller
    arm_state = builder.ExportInput(state.get_input_port(), "arm_state")
    raw_wrench = builder.ExportInput(raw.get_input_port(), "raw_wrench")
    torque = builder.ExportOutput(controller.torque, "torque")
    diagram = builder.Build()
    return MujocoControl(
        diagram=diagram,
        accommodation=controller.accommodation,
        reading=side.reading,
        control_plant=side.control_plant,
        control_arm=side.control_arm,
        arm_state=diagram.get_input_port(arm_state),
        raw_wrench=diagram.get_input_port(raw_wrench),
        tool_pose=diagram.get_input_port(tool_pose) if tool_pose is not None else None,
        torque=diagram.get_output_port(torque),
    )


class MujocoSimulator(SimulatedRobot):
    """The probe and the fastening trial in MuJoCo, behind the same primitives as the
    Drake simulation (:class:`forcealign.sim.episode.ProbeSimulator`)."""

    def __init__(self, scenario: ScenarioConfig, tareable: bool = False):
        super().__init__(scenario, tareable)
        self._control = build_control(scenario, tareable)
        self._context = self._control.diagram.CreateDefaultContext()
        self._substeps = int(round(scenario.simulation.time_step / scenario.mujoco.time_step))
        self._next = 0  # the next control time, as a multiple of the period
        self._R_steps = np.zeros((self._substeps, 3, 3))  # R_WS and the sensor's reading at each MuJoCo step of a period
        self._flange_steps = np.zeros((self._substeps, 6))
        self._times: list[float] = []
        self._wrenches: list[np.ndarray] = []
        self._rebuild(self._world)

    def _rebuild(self, world: WorldDraw) -> None:
        self.cell: MujocoCell = build_cell(world.scenario, world.screw_tilt)
        self.data = mujoco.MjData(self.cell.model)
        model = self.cell.model
        self._arm_bodies = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) for name in ARM_LINKS])
        self._link_masses = model.body_mass[self._arm_bodies].copy()
        self._link_inertias = model.body_inertia[self._arm_bodies].copy()
        tool = self.cell.tool_body
        self._tool_weight_W = float(model.body_mass[tool]) * model.opt.gravity.copy()
        self._p_SoScm_S = model.body_ipos[tool].copy()

    @property
    def control(self) -> ControlSystems:
        return self._control

    def _root(self) -> Context:
        return self._context

    @property
    def time(self) -> float:
        return self._context.get_time()

    # The world's state, read by the controller.

    def _R_WS(self) -> np.ndarray:
        return self.data.xmat[self.cell.tool_body].reshape(3, 3)

    def _contact_wrench(self, R_WS: np.ndarray, flange_S: np.ndarray) -> np.ndarray:
        """F_So_W on the tool from its contacts, over a period's MuJoCo steps: each step's
        sensor reading (what the flange exerts, in S, of the state it stepped from) turned
        into W with that state's R_WS, averaged, negated, less the tool's weight."""
        n = len(R_WS)
        flange_W = np.concatenate([np.einsum("kij,kj->i", R_WS, flange_S[:, :3]), np.einsum("kij,kj->i", R_WS, flange_S[:, 3:])]) / n
        return -flange_W - weight_wrench(self._tool_weight_W, R_WS.mean(axis=0) @ self._p_SoScm_S)

    def _fix_state(self) -> None:
        data, cell = self.data, self.cell
        self._control.arm_state.FixValue(self._context, np.concatenate([data.qpos[cell.qpos], data.qvel[cell.dof]]))

    def _tool_pose(self) -> RigidTransform | None:
        """X_WS now (the poses MuJoCo last computed: of the state now, after mj_kinematics),
        where the sensor's model reads it."""
        if self._control.tool_pose is None:
            return None
        return RigidTransform(RotationMatrix(self._R_WS().copy()), self.data.xpos[self.cell.tool_body].copy())

    def _fix_reading(self, raw: np.ndarray, tool_pose: RigidTransform | None) -> None:
        control = self._control
        control.raw_wrench.FixValue(self._context, raw)
        if control.tool_pose is not None:
            control.tool_pose.FixValue(self._context, AbstractValue.Make([tool_pose]))

    def _tick(self) -> None:
        """The control time ``_next``: the torque from the state there, MuJoCo's steps to
        the next control time under it, their mean wrench read and logged at this one, and
        the controller's update."""
        control, context, data, model = self._control, self._context, self.data, self.cell.model
        t = self._next * self.sample_period
        context.SetTime(t)
        self._fix_state()
        tool_pose = self._tool_pose()
        data.ctrl[:] = control.torque.Eval(context)
        R_WS, flange_S = self._R_steps, self._flange_steps
        tool, sensor = self.cell.tool_body, self.cell.wrist_sensor
        for k in range(self._substeps):
            mujoco.mj_step(model, data)
            R_WS[k] = data.xmat[tool].reshape(3, 3)
            flange_S[k] = data.sensordata[sensor]
        mujoco.mj_kinematics(model, data)  # the poses of the state stepped to, for tip_pose and the next period
        self._fix_reading(self._contact_wrench(R_WS, flange_S), tool_pose)
        self._times.append(t)
        self._wrenches.append(control.reading.get_output_port().Eval(control.reading.GetMyContextFromRoot(context)).copy())
        context.SetDiscreteState(control.diagram.EvalUniquePeriodicDiscreteUpdate(context))
        self._next += 1

    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        if poll_period is not None:
            # As the Drake simulation polls: run to the next poll (or t), then look.
            while self.time < t - 1e-9:
                self.advance_to(min(self.time + poll_period, t))
                if self.aborted():
                    return False
            return True
        # The control times before t, as Drake's simulator runs the events before the time it stops at.
        while self._next * self.sample_period < t - 1e-9:
            self._tick()
        self._context.SetTime(max(t, self.time))
        return True

    def wrench(self) -> np.ndarray:
        # The last reading logged: the wrench of the period that ended now (Drake's reads the
        # step that begins now, which MuJoCo has not taken yet).
        return self._wrenches[-1].copy() if self._wrenches else super().wrench()

    def tip_pose(self) -> RigidTransform:
        R_WS, p_WSo = self._R_WS(), self.data.xpos[self.cell.tool_body]
        X_WS = RigidTransform(RotationMatrix(R_WS.copy()), p_WSo.copy())
        return X_WS.multiply(self._control.control_arm.tip_frame.GetFixedPoseInBodyFrame())

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.cell.qpos].copy()

    def wrench_history(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        times = np.array(self._times)
        wrenches = np.array(self._wrenches).reshape(-1, 6)
        keep = times >= since - 1e-9
        return times[keep], wrenches[keep]

    def _clear_log(self) -> None:
        self._times.clear()
        self._wrenches.clear()

    def _place(self, t0: float, q0: np.ndarray, v0: np.ndarray, true_pose: PlanarPose) -> None:
        cell, model, data = self.cell, self.cell.model, self.data
        self._control.diagram.SetDefaultContext(self._context)
        self._context.SetTime(t0)
        scale = np.array(self._world.link_mass_scale)
        masses = self._link_masses * scale
        if not np.array_equal(masses, model.body_mass[self._arm_bodies]):
            # The drawn link masses, inertia scaled with them (as Drake's SetMass keeps the
            # unit inertia); mj_setConst recomputes what depends on them (it uses data as scratch).
            model.body_mass[self._arm_bodies] = masses
            model.body_inertia[self._arm_bodies] = self._link_inertias * scale[:, None]
            mujoco.mj_setConst(model, data)
        # The screw stands on the surface at the planar pose; a drawn tilt turns with it about
        # its foot, as the weld on Drake's planar joint does.
        yaw = np.zeros(4)
        mujoco.mju_axisAngle2Quat(yaw, np.array([0.0, 0.0, 1.0]), true_pose.theta)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, yaw, cell.screw_foot_quat)
        model.body_pos[cell.screw_body] = [true_pose.x, true_pose.y, self._world.scenario.scene.surface_height]
        model.body_quat[cell.screw_body] = quat
        mujoco.mj_resetData(model, data)
        data.time = t0
        data.qpos[cell.qpos] = q0
        data.qvel[cell.dof] = v0
        mujoco.mj_forward(model, data)
        # The first control time at or after t0 (Drake's periodic events are at the period's multiples).
        self._next = math.ceil(t0 / self.sample_period - 1e-9)

    def _initialize(self) -> None:
        # Before the first control time the sensor reads no contact (the log starts there).
        self._fix_state()
        self._fix_reading(np.zeros(6), self._tool_pose())
