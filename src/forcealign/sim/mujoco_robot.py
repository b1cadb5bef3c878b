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
for all of them (the arms may stand in different cells: each has its own ``MjModel``).
:class:`MujocoBatch` runs many probes that way: each probe's unchanged motions
(``forcealign.control.probe``) in a thread of its own, which waits in ``advance_to``
while the arms that are due step together; the threads take turns under the GIL, so a
batch uses one core and shares the controller's Python cost among its arms. A probe's
record does not depend on the batch it ran in.

The wrist sensor is MuJoCo's force and torque sensors at the sensor face S: what the
flange exerts on the tool, in S. As in ``forcealign.sim.wrist_sensor``, the reading is
the contact wrench on the tool about So, in W: the flange's wrench negated, less the
tool's weight.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass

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
from forcealign.scenario import PlanarPose, ScenarioConfig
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


class _Buffers:
    """One tick's arrays for ``n`` arms, which each arm fills in its own row."""

    def __init__(self, n: int, nv: int, substeps: int):
        self.q, self.v, self.bias = np.zeros((n, nv)), np.zeros((n, nv)), np.zeros((n, nv))
        self.J, self.M = np.zeros((n, 6, nv)), np.zeros((n, nv, nv))  # J's angular rows first
        self.R_WS, self.p_WSo, self.quat_WS = np.zeros((n, 3, 3)), np.zeros((n, 3)), np.zeros((n, 4))
        self.state, self.lateral = np.zeros((n, laws.STATE_SIZE)), np.zeros(n)
        self.R_steps, self.flange_steps = np.zeros((n, substeps, 3, 3)), np.zeros((n, substeps, 6))
        self.weight_W, self.p_SoScm_S = np.zeros((n, 3)), np.zeros((n, 3))
        self.readings, self.dw, self.dp = np.zeros((n, 6)), np.zeros((n, 3)), np.zeros((n, 3))
        self.force_limit, self.accommodated = np.zeros(n), np.zeros(n, dtype=bool)


@dataclass(frozen=True)
class _ControlViews:
    """Views into the control model's data that its computations refresh in place."""

    qpos: np.ndarray
    qvel: np.ndarray
    R_WS: np.ndarray  # the tool frame's
    p_WSo: np.ndarray
    quat_WS: np.ndarray
    bias: np.ndarray

    @classmethod
    def of(cls, data: mujoco.MjData, tool: int) -> _ControlViews:
        return cls(data.qpos, data.qvel, data.xmat[tool].reshape(3, 3), data.xpos[tool], data.xquat[tool], data.qfrc_bias)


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
    tick alone."""

    def __init__(self) -> None:
        self._buffers: dict[tuple[int, int, int], _Buffers] = {}  # by arms ticked, their dofs and MuJoCo steps per period

    def tick(self, arms: Sequence[MujocoSimulator]) -> dict[MujocoSimulator, Exception]:
        """The next control time of each arm: the torque from its state there, its MuJoCo
        steps to the next under it, the mean wrench read and logged, the laws' updates.
        Returns the arms whose step failed (the law, the reference, MuJoCo), with what it
        raised: they are not to be ticked again, and the others are as if those arms had not
        been in the tick."""
        first = arms[0]
        control = first._controller
        shape = (len(arms), first._control_model.model.nv, first._substeps)
        if shape not in self._buffers:
            self._buffers[shape] = _Buffers(*shape)
        b = self._buffers[shape]
        failed: dict[MujocoSimulator, Exception] = {}
        for k, arm in enumerate(arms):
            try:
                arm._begin_period(b, k)
            except Exception as exc:  # noqa: BLE001 - one arm's failure is its probe's, not the tick's
                failed[arm] = exc
        # The tip frame T from the tool frame S, for every arm at once.
        R_ST, p_STo = control.X_ST.rotation().matrix(), control.X_ST.translation()
        R_WT = b.R_WS @ R_ST
        p_WT = b.p_WSo + b.R_WS @ p_STo
        quat_WT = laws.quaternion_multiply(b.quat_WS, control.quat_ST)
        inputs = (b.q, b.v, R_WT, p_WT, b.J, b.M, b.bias, laws.quaternion_error(b.state[:, 3:7], quat_WT),
                  b.state[:, :3], b.state[:, 7:13], b.lateral)
        try:
            tau = laws.impedance_torque(control.gains, *inputs)
        except RuntimeError:
            # Some arm's law has no answer (a matrix that is not positive definite, or a row an
            # arm that failed left unfilled): find which, each on its own rows, and leave it out.
            tau = np.zeros_like(b.q)
            for k, arm in enumerate(arms):
                if arm not in failed:
                    try:
                        tau[k] = laws.impedance_torque(control.gains, *(value[k : k + 1] for value in inputs))[0]
                    except RuntimeError as exc:
                        failed[arm] = exc
        for k, arm in enumerate(arms):
            if not failed or arm not in failed:
                try:
                    arm._step_world(tau[k], b.R_steps[k], b.flange_steps[k])
                except Exception as exc:  # noqa: BLE001 - as above
                    failed[arm] = exc
        raw = contact_wrenches(b.R_steps, b.flange_steps, b.weight_W, b.p_SoScm_S)
        period = control.period
        for k, arm in enumerate(arms):
            if not failed or arm not in failed:
                try:
                    b.readings[k] = arm._log(raw[k])
                    b.dw[k], b.dp[k] = arm._reference.displacement(arm._t_period, arm._t_period + period, b.readings[k])
                except Exception as exc:  # noqa: BLE001 - as above
                    failed[arm] = exc
        updated = laws.accommodate(
            b.state, b.readings, b.dw, b.dp, gain=control.gain, force_limit=b.force_limit, accommodated=b.accommodated,
            period=control.period,
        )
        for k, arm in enumerate(arms):
            if not failed or arm not in failed:
                try:
                    arm._end_period(updated[k])
                except Exception as exc:  # noqa: BLE001 - as above
                    failed[arm] = exc
        return failed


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


class MujocoSimulator(SimulatedRobot):
    """One arm in MuJoCo, behind the same primitives as the Drake simulation
    (:class:`forcealign.sim.episode.ProbeSimulator`). ``batch``: the :class:`MujocoBatch`
    whose lockstep advances it (default: it advances alone)."""

    def __init__(self, scenario: ScenarioConfig, tareable: bool = False, *, batch: MujocoBatch | None = None,
                 controller: _Controller | None = None):
        super().__init__(scenario, tareable)
        self._controller = controller or _controller(scenario)
        self._batch = batch
        self._alone = Lockstep()  # its own arrays: arms that advance alone may do so in threads of their own
        self._control_model = build_control_model(scenario.fastener)
        self._control_data = mujoco.MjData(self._control_model.model)
        self._control_views = _ControlViews.of(self._control_data, self._control_model.tool_body)
        self._p_STo = self._controller.X_ST.translation()
        self._sensor_model = tareable or not scenario.perturbation.sensor.nominal
        self._period = scenario.simulation.time_step
        self._substeps = int(round(scenario.simulation.time_step / scenario.mujoco.time_step))
        self._times: list[float] = []
        self._wrenches: list[np.ndarray] = []
        self._t = 0.0
        self._next = 0  # the next control time, as a multiple of the period
        self._t_period = 0.0  # the control time being ticked
        self._target: float | None = None  # where a batched advance_to waits to get to
        self._reference: Reference = PoseTrajectory(RigidTransform())
        self._force_limit = math.inf
        self._state = laws.initial_state(np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(6))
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
        self._tool_weight_W = float(model.body_mass[tool]) * model.opt.gravity.copy()
        self._p_SoScm_S = model.body_ipos[tool].copy()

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
        self._reference, self._force_limit = trajectory, force_limit
        X0 = trajectory.pose(self._t)
        self._state = laws.initial_state(X0.translation(), X0.rotation().ToQuaternion().wxyz(), trajectory.velocity(self._t))

    def follow(self, reference: Reference) -> None:
        self._reference = reference
        self._state = self._state.copy()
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
        if self._wrenches:
            return self._wrenches[-1].copy()
        self._t_period = self._t
        return self._read(np.zeros(6))

    def _zero_sensor(self, reading_W: np.ndarray) -> None:
        self._tare_S = self._tare_S + rotate_wrench(self._R_WS_read.T, reading_W)

    # One control period, in the order Lockstep.tick calls them.

    def _R_WS(self) -> np.ndarray:
        return self.data.xmat[self.cell.tool_body].reshape(3, 3)

    def _begin_period(self, b: _Buffers, k: int) -> None:
        """The control time ``_next``: row ``k`` of the tick's arrays, the impedance law's
        inputs of the state there from the controller's model (q, v; the tool frame's pose;
        J, angular rows first, at the tip; M; the bias), and the accommodation's."""
        self._t_period = self._next * self._period
        if self._sensor_model:
            self._R_WS_read = self._R_WS().copy()
        model, control, views = self._control_model.model, self._control_data, self._control_views
        views.qpos[:] = b.q[k] = self._qpos
        views.qvel[:] = b.v[k] = self._qvel
        # Positions (kinematics, the mass matrix) and velocities (the bias): no contact, no solve.
        mujoco.mj_fwdPosition(model, control)
        mujoco.mj_fwdVelocity(model, control)
        R_WS = views.R_WS
        b.R_WS[k], b.p_WSo[k], b.quat_WS[k] = R_WS, views.p_WSo, views.quat_WS
        mujoco.mj_jac(model, control, b.J[k, 3:], b.J[k, :3], views.p_WSo + R_WS @ self._p_STo, self._control_model.tool_body)
        mujoco.mj_fullM(model, control, b.M[k])
        # MuJoCo's bias is C(q, v) v less the gravity torques: what Drake's law adds when it compensates gravity.
        b.bias[k] = views.bias
        b.state[k] = self._state
        reference = self._reference
        b.lateral[k], b.force_limit[k], b.accommodated[k] = reference.lateral_stiffness_scale, self._force_limit, reference.accommodated
        b.weight_W[k], b.p_SoScm_S[k] = self._tool_weight_W, self._p_SoScm_S

    def _step_world(self, tau: np.ndarray, R_WS: np.ndarray, flange_S: np.ndarray) -> None:
        """MuJoCo's steps to the next control time under ``tau``, each step's R_WS and flange
        wrench (in S, of the state it stepped from) into ``R_WS`` and ``flange_S`` for
        :func:`contact_wrenches`."""
        model, data = self.cell.model, self.data
        self._ctrl[:] = tau
        xmat, flange = self._xmat_tool, self._flange
        R_rows = R_WS.view()
        R_rows.shape = (self._substeps, 9)  # each step's R_WS as MuJoCo lays it out (a view: never a copy)
        for k in range(self._substeps):
            mujoco.mj_step(model, data)
            R_rows[k] = xmat
            flange_S[k] = flange
        mujoco.mj_kinematics(model, data)  # the poses of the state stepped to, for tip_pose and the next period

    def _log(self, raw: np.ndarray) -> np.ndarray:
        """The period's contact wrench ``raw`` read and logged at its control time."""
        self._raw = raw
        reading = self._read(raw)
        self._times.append(self._t_period)
        self._wrenches.append(reading)
        return reading

    def _end_period(self, state: np.ndarray) -> None:
        self._state = state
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
        if self._batch is not None and self._due(t):
            self._batch.wait_for(self, t)
        while self._due(t):
            for exc in self._alone.tick([self]).values():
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
        times = np.array(self._times)
        wrenches = np.array(self._wrenches).reshape(-1, 6)
        keep = times >= since - 1e-9
        return times[keep], wrenches[keep]

    def _clear_log(self) -> None:
        self._times.clear()
        self._wrenches.clear()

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

    Each probe runs in a thread of its own on its own arm; an arm's ``advance_to`` hands
    its target to :meth:`wait_for` and sleeps, and once every arm's thread is asleep or
    done, the arms still short of their targets tick together (:meth:`Lockstep.tick`)
    until one reaches its target and is woken."""

    def __init__(self, scenario: ScenarioConfig, size: int, tareable: bool = False):
        if size < 1:
            raise ValueError(f"batch size = {size} must be >= 1")
        controller = _controller(scenario)
        self.arms = [MujocoSimulator(scenario, tareable, batch=self, controller=controller) for _ in range(size)]
        self._lockstep = Lockstep()
        self._changed = threading.Condition()
        self._running = 0  # threads that are computing (not waiting in wait_for, not done)
        self._waiting: set[MujocoSimulator] = set()
        self._wake: dict[MujocoSimulator, threading.Event] = {arm: threading.Event() for arm in self.arms}
        self._failures: dict[MujocoSimulator, Exception] = {}  # what an arm's tick raised, for its thread to raise
        self._in_round = False

    def wait_for(self, arm: MujocoSimulator, t: float) -> None:
        """Called from ``arm``'s thread: sleep until the batch has ticked it to ``t``."""
        if not self._in_round:
            raise RuntimeError("an arm of a MujocoBatch advances only inside MujocoBatch.run")
        wake = self._wake[arm]
        wake.clear()
        with self._changed:
            arm._target = t
            self._waiting.add(arm)
            self._running -= 1
            self._changed.notify()
        wake.wait()
        failure = self._failures.pop(arm, None)
        if failure is not None:
            raise failure

    def run(self, jobs: Sequence[tuple[WorldDraw, ProbeRequest]]) -> list[ProbeResult | BaseException]:
        """Each (cell, request) as one probe on an arm of its own, at most ``size`` at a time;
        the records (or what a probe raised) in the order of ``jobs``."""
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
            except BaseException as exc:  # noqa: BLE001 - handed to the caller with its probe
                results[k] = exc
            finally:
                with self._changed:
                    self._running -= 1
                    self._changed.notify()

        threads = [
            threading.Thread(target=probe, args=(k, arm, world, request), daemon=True)
            for k, (arm, (world, request)) in enumerate(zip(self.arms, jobs))
        ]
        with self._changed:
            self._running = len(threads)
            self._waiting.clear()
            self._failures.clear()
            self._in_round = True
        for thread in threads:
            thread.start()
        with self._changed:
            while True:
                while self._running:
                    self._changed.wait()
                if not self._waiting:
                    break
                try:
                    self._step_waiting()
                except Exception as exc:  # noqa: BLE001 - not one arm's (those come back from the tick)
                    # Every probe waiting ends with it; the finished ones keep their records.
                    self._failures.update(dict.fromkeys(self._waiting, exc))
                    self._release(list(self._waiting))
        for thread in threads:
            thread.join()
        self._in_round = False
        return [result if result is not None else RuntimeError("the probe's thread ended without a record") for result in results]

    def _step_waiting(self) -> None:
        """Tick the waiting arms together until at least one has reached its target or
        failed; wake those (a failed arm's thread raises what its tick raised)."""
        while True:
            due = [arm for arm in self._waiting if arm._target is not None and arm._due(arm._target)]
            reached = [arm for arm in self._waiting if arm not in due]
            if reached:
                break
            failed = self._lockstep.tick(due)
            if failed:
                self._failures.update(failed)
                reached = list(failed)
                break
        self._release(reached)

    def _release(self, arms: list[MujocoSimulator]) -> None:
        """Wake ``arms`` (under the lock): they compute again, no longer waiting."""
        for arm in arms:
            self._waiting.discard(arm)
            arm._target = None
            self._running += 1
            self._wake[arm].set()
