"""The probe cell in MuJoCo as a :class:`forcealign.control.robot.Robot`, one arm or many
stepped together.

The controller is the same law as Drake's (``forcealign.control.laws``: accommodation,
Eq. 1, into Cartesian impedance, Eq. 2) with the same sensor model
(``forcealign.sim.world.SensorLaw``), evaluated as array code without a Drake diagram.
The impedance law's mass matrix, Jacobian and bias come from the controller's own
MuJoCo model of the arm and tool (``mujoco_cell.build_control_model``: nominal, as
Drake's control plant is), the gains and limits from Drake's control plant as Drake's
system takes them.

A control period (``simulation.time_step``) reads as a step of Drake's discrete plant:
the torque comes from the state at the period's start and the controller's state before
its update; the wrench the controller reads at that time (and the log records) is the
mean over the period's MuJoCo steps (``mujoco.time_step``, torque held), as Drake's
reaction force at a time is that of the step from it; then the controller and the
sensor's model update. Between control times nothing moves, so ``advance_to`` stops on
any time, as Drake's simulator does.

:class:`Lockstep` steps a set of arms one period at a time with the laws evaluated once
for all of them (the arms may stand in different cells: each has its own ``MjModel``;
the controller's model holds one copy of the arm per slot, so one call computes every
arm's kinematics and dynamics). :class:`MujocoBatch` runs many probes that way: each
probe's unchanged motions (``forcealign.control.probe``) in a greenlet of their own,
which waits in ``advance_to`` while the arms that are due step together; a batch uses one
core and shares the controller's Python cost among its arms. A probe's record does not
depend on the batch it ran in, nor on its slot.

The wrist sensor is MuJoCo's force and torque sensors at the sensor face S: what the
flange exerts on the tool, in S. As in ``forcealign.sim.wrist_sensor``, the reading is
the contact wrench on the tool about So, in W: the flange's wrench negated, less the
tool's weight.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import greenlet
import mujoco
import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame

from forcealign.control import laws
from forcealign.control.impedance import gains_of_plant
from forcealign.control.record import ProbeResult
from forcealign.control.trajectory import PoseTrajectory, Reference
from forcealign.models.arm import build_control_plant, rotate_wrench
from forcealign.scenario import FastenerConfig, PlanarPose, ScenarioConfig
from forcealign.sim.episode import ProbeRequest, SimulatedRobot
from forcealign.sim.mujoco_cell import MujocoCell, build_cell, build_control_model
from forcealign.sim.world import ARM_LINKS, SensorLaw, WorldDraw


@dataclass(frozen=True)
class _Controller:
    """What every arm of one scenario shares: the laws' constants and the nominal models."""

    gains: laws.ImpedanceGains
    gain: float  # the accommodation gain
    period: float
    control_plant: MultibodyPlant
    tip_frame: Frame
    X_ST: RigidTransform  # the tip in the tool frame S
    quat_ST: np.ndarray  # its rotation, wxyz
    sensor: SensorLaw


def _controller(scenario: ScenarioConfig) -> _Controller:
    plant, arm = build_control_plant(scenario.fastener)
    X_ST = arm.tip_frame.GetFixedPoseInBodyFrame()
    gains = gains_of_plant(plant, scenario.controller, np.array(scenario.scene.arm_home))
    period = scenario.simulation.time_step
    return _Controller(gains, scenario.controller.accommodation_gain, period, plant, arm.tip_frame, X_ST,
                       X_ST.rotation().ToQuaternion().wxyz(), SensorLaw.of(scenario.perturbation.sensor, period))


def _substeps(scenario: ScenarioConfig) -> int:
    """MuJoCo's steps per control period."""
    return int(round(scenario.simulation.time_step / scenario.mujoco.time_step))


def _slice(indices: np.ndarray) -> slice:
    """``indices`` as a slice: reading through it is a view that the data's steps refresh.
    The cell builds the arm first, so its coordinates lie together."""
    first = int(indices[0])
    if not np.array_equal(indices, np.arange(first, first + len(indices))):
        raise ValueError(f"the arm's coordinates {indices.tolist()} are not consecutive in the MuJoCo cell")
    return slice(first, first + len(indices))


class Lockstep:
    """Steps arms of one scenario one control period at a time, the laws evaluated once for
    all the arms due (:meth:`tick`). Arms that advance on their own (no :class:`MujocoBatch`)
    each have one of their own.

    Each arm holds a slot (:meth:`join`): its rows of the arrays the laws read and write
    (the accommodation's state, the reference's settings, the period's steps) and its copy
    of the arm in the controller's model (``mujoco_cell.build_control_model``, one arm per
    slot). So a tick computes every arm's kinematics, mass matrix and bias in one call,
    and a row that changes only with a reference or a cell is written only then."""

    def __init__(self, controller: _Controller, fastener: FastenerConfig, capacity: int, substeps: int):
        self._controller = controller
        self._control = build_control_model(fastener, capacity)
        self._data = mujoco.MjData(self._control.model)
        n, nv = capacity, self._control.nv
        self._slots = 0
        # Views of the controller's model, which its computations refresh in place.
        self.q, self.v = self._data.qpos.reshape(n, nv), self._data.qvel.reshape(n, nv)
        self._bias = self._data.qfrc_bias.reshape(n, nv)
        self._M = np.zeros((n * nv, n * nv))
        self._jac = np.zeros((n, 6, n * nv))  # each arm's tip Jacobian over every dof, angular rows first
        self._jac_rows = [(self._jac[k, 3:], self._jac[k, :3]) for k in range(n)]  # mj_jac's outputs: translational, angular
        self._tools = self._control.tool_bodies
        self._everyone = list(range(n))
        # Rows by slot.
        self.state = np.zeros((n, laws.STATE_SIZE))
        self.lateral, self.force_limit, self.accommodated = np.ones(n), np.full(n, math.inf), np.ones(n, dtype=bool)
        self.R_steps, self.flange_steps = np.zeros((n, substeps, 3, 3)), np.zeros((n, substeps, 6))
        self.weight_W, self.p_SoScm_S = np.zeros((n, 3)), np.zeros((n, 3))

    def join(self) -> int:
        """A free slot, for an arm to hold."""
        if self._slots == len(self._tools):
            raise ValueError(f"a lockstep of {len(self._tools)} arms is full")
        self._slots += 1
        return self._slots - 1

    def tick(self, arms: Sequence[MujocoSimulator]) -> dict[MujocoSimulator, Exception]:
        """The next control time of each arm: the torque from its state there, its MuJoCo
        steps to the next under it, the mean wrench read and logged, the laws' updates.
        Returns the arms whose step failed (the law, the reference, MuJoCo), with what it
        raised: they are not to be ticked again, and the others are as if those arms had not
        been in the tick. What the arms share (the controller's model) raising ends the tick
        for all of them (:class:`MujocoBatch` then ends every probe waiting)."""
        control = self._controller
        slots = [arm._slot for arm in arms]
        # Every arm in slot order reads the arrays whole (views); a subset, its rows gathered.
        rows: slice | list[int] = slice(None) if slots == self._everyone else slots
        failed: dict[MujocoSimulator, Exception] = {}
        for arm in arms:
            try:
                arm._begin_period()
            except Exception as exc:  # noqa: BLE001 - one arm's failure is its probe's, not the tick's
                failed[arm] = exc
        inputs = self._law_inputs(arms, rows)
        try:
            tau = laws.impedance_torque(control.gains, *inputs)
        except RuntimeError:
            # Some arm's law has no answer (a matrix that is not positive definite, or a row an
            # arm that failed left unfilled): find which, each on its own rows, and leave it out.
            tau = np.zeros((len(arms), self._control.nv))
            for k, arm in enumerate(arms):
                if arm not in failed:
                    try:
                        tau[k] = laws.impedance_torque(control.gains, *(value[k : k + 1] for value in inputs))[0]
                    except RuntimeError as exc:
                        failed[arm] = exc
        for k, arm in enumerate(arms):
            if not failed or arm not in failed:
                try:
                    arm._step_world(tau[k])
                except Exception as exc:  # noqa: BLE001 - as above
                    failed[arm] = exc
        raw = contact_wrenches(self.R_steps[rows], self.flange_steps[rows], self.weight_W[rows], self.p_SoScm_S[rows])
        period = control.period
        readings, dw, dp = np.zeros((len(arms), 6)), np.zeros((len(arms), 3)), np.zeros((len(arms), 3))
        for k, arm in enumerate(arms):
            if not failed or arm not in failed:
                try:
                    readings[k] = arm._log(raw[k])
                    dw[k], dp[k] = arm._reference.displacement(arm._t_period, arm._t_period + period, readings[k])
                    arm._end_period()
                except Exception as exc:  # noqa: BLE001 - as above
                    failed[arm] = exc
        # Eq. 1's update of every arm's command at once (an arm's own period ends with the sensor's).
        updated = laws.accommodate(
            self.state[rows], readings, dw, dp, gain=control.gain, force_limit=self.force_limit[rows],
            accommodated=self.accommodated[rows], period=period,
        )
        if failed:
            kept = [k for k, arm in enumerate(arms) if arm not in failed]
            self.state[[slots[k] for k in kept]] = updated[kept]
        else:
            self.state[rows] = updated
        return failed

    def _law_inputs(self, arms: Sequence[MujocoSimulator], rows: slice | list[int]) -> tuple[np.ndarray, ...]:
        """The impedance law's inputs for ``arms`` (slots ``rows``) from the state each arm's
        :meth:`MujocoSimulator._begin_period` put in the controller's model: q, v; the tip
        frame's pose; J, angular rows first, at the tip; M; the bias; the orientation error,
        the command's position and velocity; the reference's lateral scale."""
        model, data, control = self._control.model, self._data, self._controller
        # Positions (kinematics, the mass matrix) and velocities (the bias): no contact, no solve.
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_fwdVelocity(model, data)
        tools = self._tools[rows]
        R_WS = data.xmat[tools].reshape(-1, 3, 3)
        # The tip frame T from the tool frame S, for every arm at once.
        R_WT = R_WS @ control.X_ST.rotation().matrix()
        p_WT = data.xpos[tools] + R_WS @ control.X_ST.translation()
        quat_WT = laws.quaternion_multiply(data.xquat[tools], control.quat_ST)
        for arm, p_WTo in zip(arms, p_WT):
            jacp, jacr = self._jac_rows[arm._slot]
            mujoco.mj_jac(model, data, jacp, jacr, p_WTo, int(self._tools[arm._slot]))
        mujoco.mj_fullM(model, data, self._M)
        # Each arm's own block: its tip's Jacobian over its dofs, its mass matrix.
        n, nv = len(self._tools), self._control.nv
        blocks = self._everyone if isinstance(rows, slice) else rows
        J = self._jac.reshape(n, 6, n, nv)[blocks, :, blocks, :]
        M = self._M.reshape(n, nv, n, nv)[blocks, :, blocks, :]
        state = self.state[rows]
        # MuJoCo's bias is C(q, v) v less the gravity torques: what Drake's law adds when it compensates gravity.
        return (self.q[rows], self.v[rows], R_WT, p_WT, J, M, self._bias[rows],
                laws.quaternion_error(state[:, 3:7], quat_WT), state[:, :3], state[:, 7:13], self.lateral[rows])


def contact_wrenches(R_WS: np.ndarray, flange_S: np.ndarray, weight_W: np.ndarray, p_SoScm_S: np.ndarray) -> np.ndarray:
    """F_So_W on each arm's tool from its contacts over a period's MuJoCo steps (arms x
    steps): each step's sensor reading (what the flange exerts, in S, of the state it
    stepped from) turned into W with that state's R_WS, averaged, negated, less the
    tool's weight (``weight_W``, at ``p_SoScm_S`` from So)."""
    arms, steps = flange_S.shape[:2]
    flange_W = np.einsum("nkij,nkmj->nmi", R_WS, flange_S.reshape(arms, steps, 2, 3)).reshape(arms, 6) / steps
    p = np.einsum("nij,nj->ni", R_WS.sum(axis=1) / steps, p_SoScm_S)  # p_SoScm_W
    w = weight_W
    wrench = np.empty_like(flange_W)
    wrench[:, :3] = -flange_W[:, :3] - w
    # The weight's moment about So, p x w, written out (np.cross costs five times as much on small arrays).
    wrench[:, 3] = -flange_W[:, 3] - (p[:, 1] * w[:, 2] - p[:, 2] * w[:, 1])
    wrench[:, 4] = -flange_W[:, 4] - (p[:, 2] * w[:, 0] - p[:, 0] * w[:, 2])
    wrench[:, 5] = -flange_W[:, 5] - (p[:, 0] * w[:, 1] - p[:, 1] * w[:, 0])
    return wrench


class _WrenchLog:
    """The readings logged at control times, in arrays that grow by doubling: an append
    and a read of the recent ones cost the same however long the episode has run."""

    def __init__(self, capacity: int = 1024):
        self._times, self._wrenches, self._n = np.empty(capacity), np.empty((capacity, 6)), 0

    def __len__(self) -> int:
        return self._n

    def append(self, t: float, wrench: np.ndarray) -> None:
        if self._n == len(self._times):
            self._times = np.concatenate([self._times, np.empty(self._n)])
            self._wrenches = np.concatenate([self._wrenches, np.empty((self._n, 6))])
        self._times[self._n], self._wrenches[self._n] = t, wrench
        self._n += 1

    def last(self) -> np.ndarray:
        return self._wrenches[self._n - 1].copy()

    def since(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The times at or after ``t`` (to 1e-9 s) and their readings; the times increase."""
        start = int(np.searchsorted(self._times[: self._n], t - 1e-9, side="left"))
        return self._times[start : self._n].copy(), self._wrenches[start : self._n].copy()

    def clear(self) -> None:
        self._n = 0


class MujocoSimulator(SimulatedRobot):
    """One arm in MuJoCo, behind the same primitives as the Drake simulation
    (:class:`forcealign.sim.episode.ProbeSimulator`). ``batch``: the :class:`MujocoBatch`
    whose lockstep advances it (default: it advances alone)."""

    def __init__(self, scenario: ScenarioConfig, tareable: bool = False, *, batch: MujocoBatch | None = None,
                 controller: _Controller | None = None):
        super().__init__(scenario, tareable)
        self._controller = controller or _controller(scenario)
        self._batch = batch
        # The lockstep that advances it and its slot there: the batch's, or one of its own
        # (arms that advance alone may do so in threads of their own).
        self._lockstep = batch._lockstep if batch is not None else Lockstep(self._controller, scenario.fastener, 1, _substeps(scenario))
        self._slot = self._lockstep.join()
        # Views of its rows: the controller's state, which the lockstep's laws update, and its
        # coordinates in the controller's model.
        self._state = self._lockstep.state[self._slot]
        self._q_control, self._v_control = self._lockstep.q[self._slot], self._lockstep.v[self._slot]
        # Each MuJoCo step's rows: its R_WS as MuJoCo lays it out (9 numbers), its flange wrench.
        steps_R = self._lockstep.R_steps[self._slot].view()
        steps_R.shape = (-1, 9)  # a view, never a copy (which would leave the lockstep's rows unfilled)
        self._step_rows = list(zip(steps_R, self._lockstep.flange_steps[self._slot]))
        self._sensor_model = tareable or not scenario.perturbation.sensor.nominal
        self._period = scenario.simulation.time_step
        self._log_W = _WrenchLog()
        self._t = 0.0
        self._next = 0  # the next control time, as a multiple of the period
        self._t_period = 0.0  # the control time being ticked
        self._target: float | None = None  # where a batched advance_to waits to get to
        self._reference: Reference
        self._reset_command(PoseTrajectory(RigidTransform()), math.inf)
        self._clear_sensor()
        self._rebuild(self._world)

    def _rebuild(self, world: WorldDraw) -> None:
        self.cell: MujocoCell = build_cell(world.scenario, world.screw_tilt)
        self.data = mujoco.MjData(self.cell.model)
        model = self.cell.model
        # The arm's coordinates (a slice where they lie together, as the arm is built first), and
        # views of them and of the controls, which the data's steps refresh in place.
        self._arm_qpos, self._arm_dof = _slice(self.cell.qpos), _slice(self.cell.dof)
        self._qpos, self._qvel, self._ctrl = self.data.qpos[self._arm_qpos], self.data.qvel[self._arm_dof], self.data.ctrl
        # Views into the data, which step with it: the tool's R_WS and the wrist sensor's reading.
        self._xmat_tool = self.data.xmat[self.cell.tool_body]
        self._flange = self.data.sensordata[self.cell.wrist_sensor]
        self._arm_bodies = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) for name in ARM_LINKS])
        self._link_masses = model.body_mass[self._arm_bodies].copy()
        self._link_inertias = model.body_inertia[self._arm_bodies].copy()
        tool = self.cell.tool_body
        self._lockstep.weight_W[self._slot] = float(model.body_mass[tool]) * model.opt.gravity
        self._lockstep.p_SoScm_S[self._slot] = model.body_ipos[tool]

    # The controller's models and state.

    @property
    def control_plant(self) -> MultibodyPlant:
        return self._controller.control_plant

    @property
    def tip_frame(self) -> Frame:
        return self._controller.tip_frame

    @property
    def reads_sensor_model(self) -> bool:
        return self._sensor_model

    @property
    def time(self) -> float:
        return self._t

    def _clear_sensor(self) -> None:
        # As a Drake context at its defaults: no draw, nothing delayed, drifted or zeroed.
        self._bias_S = np.zeros(6)
        self._seed = self._episode = 0
        self._tare_S = np.zeros(6)
        self._drift_S = np.zeros(6)
        self._delayed = [np.zeros(6) for _ in range(self._controller.sensor.delay_steps)]
        self._R_WS_read = np.eye(3)  # R_WS where the sensor's model last read the tool's pose

    def _sensor_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self._drift_S.copy(), self._tare_S.copy()

    def _start_sensor(self, bias_S: tuple[float, ...], seed: int, episode: int, carried: tuple[np.ndarray, np.ndarray] | None) -> None:
        self._bias_S, self._seed, self._episode = np.asarray(bias_S, dtype=float), int(seed), int(episode)
        if carried is not None:
            self._drift_S, self._tare_S = (value.copy() for value in carried)

    def _reset_command(self, trajectory: PoseTrajectory, force_limit: float) -> None:
        self._reference = trajectory
        self._lockstep.force_limit[self._slot] = force_limit
        X0 = trajectory.pose(self._t)
        self._state[:] = laws.initial_state(X0.translation(), X0.rotation().ToQuaternion().wxyz(), trajectory.velocity(self._t))

    def follow(self, reference: Reference) -> None:
        self._reference = reference
        self._state[14] = 0.0

    def commanded_pose(self) -> RigidTransform:
        return RigidTransform(Quaternion(self._state[3:7]), self._state[:3])

    def aborted(self) -> bool:
        return bool(self._state[14])

    def _read(self, raw: np.ndarray) -> np.ndarray:
        """What the controller reads at the current control time of a contact wrench ``raw``."""
        if not self._sensor_model:
            return raw
        sensor = self._controller.sensor
        seen = self._delayed[0] if sensor.delay_steps else raw
        return seen + sensor.offset(self._R_WS_read, self._bias_S - self._tare_S + self._drift_S, self._seed, self._episode, self._t_period)

    def wrench(self) -> np.ndarray:
        # The last reading logged: the wrench of the period that ended now (Drake's reads the
        # step that begins now, which MuJoCo has not taken yet); before the first, no contact.
        if len(self._log_W):
            return self._log_W.last()
        self._t_period = self._t
        return self._read(np.zeros(6))

    def _zero_sensor(self, reading_W: np.ndarray) -> None:
        self._tare_S = self._tare_S + rotate_wrench(self._R_WS_read.T, reading_W)

    # One control period, in the order Lockstep.tick calls them.

    def _R_WS(self) -> np.ndarray:
        return self.data.xmat[self.cell.tool_body].reshape(3, 3)

    def _begin_period(self) -> None:
        """The control time ``_next``: the arm's state there and its reference's settings into
        its slot, from which the lockstep computes the laws' inputs."""
        self._t_period = self._next * self._period
        if self._sensor_model:
            self._R_WS_read = self._R_WS().copy()
        self._q_control[:] = self._qpos
        self._v_control[:] = self._qvel
        # The reference's settings as they are now (as Drake's systems read them each period).
        lockstep, slot, reference = self._lockstep, self._slot, self._reference
        lockstep.lateral[slot], lockstep.accommodated[slot] = reference.lateral_stiffness_scale, reference.accommodated

    def _step_world(self, tau: np.ndarray) -> None:
        """MuJoCo's steps to the next control time under ``tau``, each step's R_WS and flange
        wrench (in S, of the state it stepped from) into the arm's rows of the lockstep's
        arrays, for :func:`contact_wrenches`."""
        model, data, step = self.cell.model, self.data, mujoco.mj_step
        self._ctrl[:] = tau
        xmat, flange = self._xmat_tool, self._flange
        for R_rows, flange_row in self._step_rows:
            step(model, data)
            R_rows[:] = xmat
            flange_row[:] = flange
        mujoco.mj_kinematics(model, data)  # the poses of the state stepped to, for tip_pose and the next period

    def _log(self, raw: np.ndarray) -> np.ndarray:
        """The period's contact wrench ``raw`` read and logged at its control time."""
        self._raw = raw
        reading = self._read(raw)
        self._log_W.append(self._t_period, reading)
        return reading

    def _end_period(self) -> None:
        """The sensor's model and the clock move on to the next control time (the lockstep updates the command)."""
        sensor = self._controller.sensor
        if self._sensor_model:
            if sensor.delay_steps:
                self._delayed = [*self._delayed[1:], self._raw]
            if sensor.drifts:
                self._drift_S = self._drift_S + sensor.drift_increment(self._seed, self._episode, self._t_period)
        self._next += 1
        self._t = max(self._t, self._t_period)

    def _due(self, t: float) -> bool:
        """A control time lies before ``t`` (Drake's simulator runs the events before the time it stops at)."""
        return self._next * self.sample_period < t - 1e-9

    def advance_to(self, t: float, poll_period: float | None = None) -> bool:
        if poll_period is not None:
            # As the Drake simulation polls: run to the next poll (or t), then look.
            while self._t < t - 1e-9:
                self.advance_to(min(self._t + poll_period, t))
                if self.aborted():
                    return False
            return True
        if self._batch is not None:
            if self._due(t):
                self._batch.wait_for(self, t)
        else:
            while self._due(t):
                for exc in self._lockstep.tick([self]).values():
                    raise exc
        self._t = max(t, self._t)
        return True

    # The world's state.

    def tip_pose(self) -> RigidTransform:
        R_WS, p_WSo = self._R_WS(), self.data.xpos[self.cell.tool_body]
        X_WS = RigidTransform(RotationMatrix(R_WS.copy()), p_WSo.copy())
        return X_WS.multiply(self._controller.X_ST)

    def joint_positions(self) -> np.ndarray:
        return self.data.qpos[self.cell.qpos].copy()

    def wrench_history(self, since: float) -> tuple[np.ndarray, np.ndarray]:
        return self._log_W.since(since)

    def _clear_log(self) -> None:
        self._log_W.clear()

    def _place(self, t0: float, q0: np.ndarray, v0: np.ndarray, true_pose: PlanarPose) -> None:
        cell, model, data = self.cell, self.cell.model, self.data
        self._clear_sensor()
        self._t = t0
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
        # Before the first control time the sensor's model reads the tool's pose now.
        self._R_WS_read = self._R_WS().copy()


class MujocoBatch:
    """``size`` MuJoCo arms of one scenario that run probes in lockstep (:meth:`run`).

    Each probe's motions run in a greenlet of their own on their own arm: an arm's
    ``advance_to`` hands its target to :meth:`wait_for`, which switches back to
    :meth:`run`'s loop. Once every probe is waiting or done, the loop ticks the arms still
    short of their targets together (:meth:`Lockstep.tick`) until one reaches its target,
    and switches back to it. Greenlets switch in one thread at points the code names, so a
    batch runs on one core without the operating system's thread switches, locks or the
    interpreter's lock handed between threads (which on two cores moved the work between
    them and cost a third of a scan's time)."""

    def __init__(self, scenario: ScenarioConfig, size: int, tareable: bool = False):
        if size < 1:
            raise ValueError(f"batch size = {size} must be >= 1")
        controller = _controller(scenario)
        self._lockstep = Lockstep(controller, scenario.fastener, size, _substeps(scenario))
        self.arms = [MujocoSimulator(scenario, tareable, batch=self, controller=controller) for _ in range(size)]
        self._probes: dict[MujocoSimulator, greenlet.greenlet] = {}  # the round's probe of each arm
        self._loop: greenlet.greenlet | None = None  # the greenlet running the round's loop
        self._waiting: set[MujocoSimulator] = set()
        self._failures: dict[MujocoSimulator, Exception] = {}  # what an arm's tick raised, for its probe to raise

    def wait_for(self, arm: MujocoSimulator, t: float) -> None:
        """Called from ``arm``'s probe: back to the batch's loop until it has ticked the arm to ``t``."""
        if self._loop is None or greenlet.getcurrent() is not self._probes.get(arm):
            raise RuntimeError("an arm of a MujocoBatch advances only inside MujocoBatch.run")
        arm._target = t
        self._waiting.add(arm)
        self._loop.switch()
        failure = self._failures.pop(arm, None)
        if failure is not None:
            raise failure

    def run(self, jobs: Sequence[tuple[WorldDraw, ProbeRequest]]) -> list[ProbeResult | BaseException]:
        """Each (cell, request) as one probe on an arm of its own, at most ``size`` at a time;
        the records (or what a probe raised) in the order of ``jobs``."""
        if self._loop is not None:
            raise RuntimeError("a MujocoBatch runs one set of jobs at a time")
        results: list[ProbeResult | BaseException] = []
        for start in range(0, len(jobs), len(self.arms)):
            results += self._run_round(jobs[start : start + len(self.arms)])
        return results

    def _run_round(self, jobs: Sequence[tuple[WorldDraw, ProbeRequest]]) -> list[ProbeResult | BaseException]:
        results: list[ProbeResult | BaseException | None] = [None] * len(jobs)

        def probe(k: int, arm: MujocoSimulator, world: WorldDraw, request: ProbeRequest) -> None:
            try:
                arm.use_world(world)
                results[k] = arm.run(request)
            except Exception as exc:  # noqa: BLE001 - handed to the caller with its probe
                results[k] = exc
            # Anything else (an interrupt, SystemExit) leaves the greenlet for the loop, which ends the run with it.

        self._loop = greenlet.getcurrent()
        self._waiting.clear()
        self._failures.clear()
        # Each probe's greenlet returns here (its parent) when it ends.
        self._probes = {
            arm: greenlet.greenlet(functools.partial(probe, k, arm, world, request))
            for k, (arm, (world, request)) in enumerate(zip(self.arms, jobs))
        }
        try:
            for resume in self._probes.values():
                resume.switch()  # runs until it first waits, or ends
            while self._waiting:
                try:
                    woken = self._step_waiting()
                except Exception as exc:  # noqa: BLE001 - not one arm's (those come back from the tick)
                    # Every probe waiting ends with it; the finished ones keep their records.
                    woken = [arm for arm in self.arms if arm in self._waiting]
                    self._failures.update(dict.fromkeys(woken, exc))
                for arm in woken:
                    self._waiting.discard(arm)
                    arm._target = None
                    self._probes[arm].switch()
        finally:
            # After an interrupt, end the probes still suspended here, in this thread, so that
            # their own clean-up runs now (not whenever the collector finds them).
            for suspended in self._probes.values():
                if suspended:
                    suspended.throw(greenlet.GreenletExit)
            self._loop = None
            self._probes = {}
        return [result if result is not None else RuntimeError("the probe ended without a record") for result in results]

    def _step_waiting(self) -> list[MujocoSimulator]:
        """Tick the waiting arms together until at least one has reached its target or
        failed; those, to wake (a failed arm's probe raises what its tick raised)."""
        waiting = [arm for arm in self.arms if arm in self._waiting]  # in slot order: a tick of all reads whole arrays
        while True:
            due: list[MujocoSimulator] = []
            reached: list[MujocoSimulator] = []
            for arm in waiting:
                (due if arm._target is not None and arm._due(arm._target) else reached).append(arm)
            if reached:
                return reached
            failed = self._lockstep.tick(due)
            if failed:
                self._failures.update(failed)
                return list(failed)
