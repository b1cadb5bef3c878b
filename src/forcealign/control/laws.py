"""The controller's laws as array code: accommodation (paper Eq. 1) and Cartesian
impedance (Eq. 2), for one arm or a batch of them.

Every function takes arrays whose leading axes are a batch (none for one arm) and
returns the same. The Drake systems (:class:`forcealign.control.accommodation.AccommodationController`,
:class:`forcealign.control.impedance.CartesianImpedanceController`) call them with one arm's
values from Drake's plant; the MuJoCo engine (``forcealign.sim.mujoco_robot``) calls them
once per control period for all the arms it steps together, with the same quantities of
the controller's nominal model. So the two engines and the robot over LCM run one law.

The accommodation state of an arm is :data:`STATE_SIZE` numbers: p_WC (3), the
commanded orientation as a unit quaternion wxyz (4), V_WC (6, angular first), the
last force scale (1) and the abort latch (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.linalg import lapack

from forcealign.scenario import ControllerConfig

STATE_SIZE = 15


def initial_state(p_WC: np.ndarray, quat_WC: np.ndarray, V_WC: np.ndarray) -> np.ndarray:
    """An arm's state at the start of a reference: on it, moving with it, not aborted."""
    return np.concatenate([p_WC, quat_WC, V_WC, [1.0, 0.0]])


def accommodate(
    state: np.ndarray,
    wrench: np.ndarray,
    dw: np.ndarray,
    dp: np.ndarray,
    *,
    gain: float,
    force_limit: np.ndarray | float,
    accommodated: np.ndarray | bool,
    period: float,
) -> np.ndarray:
    """Eq. 1 over one period: the command advances by the reference's displacement (dw,
    a rotation vector in W, and dp, m in W) scaled by exp(-gain |f|) where the reference
    is accommodated (1 where it is not), and stops (scale 0) from the first period whose
    |f| exceeds ``force_limit`` until the latch is cleared. Returns the updated state.
    One arm (a state of one dimension) takes scalar arithmetic, the same numbers a batch
    row gets to rounding, at a fifth of the cost of array calls on one row."""
    if state.ndim == 1:
        return _accommodate_one(state, wrench, dw, dp, gain, float(force_limit), bool(accommodated), period)
    force = np.sqrt(np.sum(wrench[..., :3] ** 2, axis=-1))
    aborted = (state[..., 14] != 0.0) | (force > force_limit)
    scale = np.where(aborted, 0.0, np.where(accommodated, np.exp(-gain * force), 1.0))
    updated = state.copy()
    updated[..., :3] += scale[..., None] * dp
    angle = np.sqrt(np.sum(dw**2, axis=-1))
    turned = quaternion_multiply(axis_angle_quaternion(dw, scale * angle, angle), state[..., 3:7])
    updated[..., 3:7] = np.where((angle > 0.0)[..., None], _canonical(turned), state[..., 3:7])
    updated[..., 7:10] = dw * (scale / period)[..., None]
    updated[..., 10:13] = dp * (scale / period)[..., None]
    updated[..., 13] = scale
    updated[..., 14] = aborted.astype(float)
    return updated


def _accommodate_one(state, wrench, dw, dp, gain: float, force_limit: float, accommodated: bool, period: float) -> np.ndarray:
    fx, fy, fz = float(wrench[0]), float(wrench[1]), float(wrench[2])
    force = math.sqrt(fx * fx + fy * fy + fz * fz)
    aborted = bool(state[14]) or force > force_limit
    scale = 0.0 if aborted else (math.exp(-gain * force) if accommodated else 1.0)
    updated = state.copy()
    updated[:3] += scale * dp
    wx, wy, wz = float(dw[0]), float(dw[1]), float(dw[2])
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle > 0.0:
        # The turn's quaternion a times the command's b (Hamilton product), normalised, w >= 0.
        half = 0.5 * scale * angle
        s = math.sin(half) / angle
        aw, ax, ay, az = math.cos(half), s * wx, s * wy, s * wz
        bw, bx, by, bz = (float(c) for c in state[3:7])
        w = aw * bw - ax * bx - ay * by - az * bz
        x = aw * bx + ax * bw + ay * bz - az * by
        y = aw * by - ax * bz + ay * bw + az * bx
        z = aw * bz + ax * by - ay * bx + az * bw
        norm = math.copysign(math.sqrt(w * w + x * x + y * y + z * z), w)
        updated[3:7] = (w / norm, x / norm, y / norm, z / norm)
    updated[7:10] = dw * (scale / period)
    updated[10:13] = dp * (scale / period)
    updated[13], updated[14] = scale, float(aborted)
    return updated


@dataclass(frozen=True)
class ImpedanceGains:
    """Eq. 2's gains and the arm's limits: task-frame stiffness (rotational, then
    translational), the damping ratio, the null-space posture law, the feedforward of
    the model's joint damping, and the torque limits."""

    K: np.ndarray  # (6,) N m/rad and N/m, in the task frame
    damping_ratio: float
    k_posture: float
    d_posture: float
    q_posture: np.ndarray  # (n,) rad
    joint_damping: np.ndarray  # (n,) N m s/rad, cancelled by feedforward (zeros where not configured)
    torque_limit: np.ndarray  # (n,) N m

    @classmethod
    def of(
        cls, config: ControllerConfig, q_posture: np.ndarray, joint_damping: np.ndarray, effort_limits: np.ndarray,
        torque_limit_fraction: float = 1.0,
    ) -> ImpedanceGains:
        return cls(
            K=np.concatenate([config.rotational_stiffness, config.translational_stiffness]),
            damping_ratio=config.damping_ratio,
            k_posture=config.nullspace_stiffness,
            d_posture=config.nullspace_damping,
            q_posture=np.asarray(q_posture, dtype=float),
            joint_damping=np.asarray(joint_damping, dtype=float) if config.compensate_joint_damping else np.zeros(len(q_posture)),
            torque_limit=torque_limit_fraction * np.asarray(effort_limits, dtype=float),
        )

    @cached_property
    def isotropic(self) -> bool:
        """Equal gains on the three axes of each block: frame-independent, no rotations needed."""
        K = self.K
        return bool(np.all(K[:3] == K[0]) and np.all(K[3:] == K[3]))

    @cached_property
    def B(self) -> np.ndarray:
        """The damping at the ratio, of the configured stiffness."""
        return 2.0 * self.damping_ratio * np.sqrt(self.K)


def impedance_torque(
    gains: ImpedanceGains,
    q: np.ndarray,
    v: np.ndarray,
    R_WT: np.ndarray,
    p_WT: np.ndarray,
    J: np.ndarray,
    M: np.ndarray,
    bias: np.ndarray,
    rotation_error: np.ndarray,
    p_WC: np.ndarray,
    V_WC: np.ndarray,
    lateral_scale: np.ndarray | float,
) -> np.ndarray:
    """Eq. 2: the joint torques that pull the tip frame T (pose R_WT, p_WT; spatial-velocity
    Jacobian J, angular rows first, in W) toward the command C (``rotation_error``, the
    angle-axis vector of R_WC R_WT^T from :func:`quaternion_error` or Drake's rotations;
    p_WC; V_WC), with the task frame's x-y stiffness times ``lateral_scale`` (damping kept
    at the ratio).

        F = K e + B (V_C - J v)        (task-frame gains, rotated to W)
        tau = J^T Lambda F + N^T tau_posture + bias + joint damping feedforward

    e is the angle-axis vector of R_WC R_WT^T and p_WC - p_WT; Lambda = (J M^-1 J^T)^-1;
    the dynamically consistent null-space projector N^T = I - J^T Lambda J M^-1 is folded
    into one 6x6 solve. ``bias`` is what the model needs to hold the arm's motion: C(q, v) v,
    less the gravity torques where the controller compensates gravity. Clipped to the limits.
    One arm (q of one dimension) takes plain matrix products, the same numbers as a batch
    row to rounding, at half the cost of the batched calls on one row."""
    if q.ndim == 1:
        return _impedance_one(gains, q, v, R_WT, p_WT, J, M, bias, rotation_error, p_WC, V_WC, float(lateral_scale))
    M_inv_JT = spd_solve(M, np.swapaxes(J, -1, -2))
    Lambda_inv = J @ M_inv_JT
    error = np.concatenate([rotation_error, p_WC - p_WT], axis=-1)
    velocity_error = V_WC - _apply(J, v)
    scale = np.asarray(lateral_scale, dtype=float)
    scaled = scale != 1.0  # per arm: the reference stiffens (or softens) x-y in the task frame
    if np.any(scaled):
        K = np.broadcast_to(gains.K, error.shape).copy()
        K[..., 3:5] *= scale[..., None] if scale.ndim else scale
        B = 2.0 * gains.damping_ratio * np.sqrt(K)
    else:
        K, B = gains.K, gains.B
    # Isotropic gains at their configured values need no frame; the others are diagonal in
    # the task frame T: K_W = R_WT K_T R_WT^T per 3x3 block. Chosen per arm, so that an arm's
    # torque is the same whatever the others in its batch do.
    rotated = np.logical_or(scaled, not gains.isotropic)
    F = K * error + B * velocity_error
    if np.any(rotated):
        R_TW = np.swapaxes(R_WT, -1, -2)
        F_T = np.concatenate(
            [
                _apply(R_WT, K[..., :3] * _apply(R_TW, error[..., :3]) + B[..., :3] * _apply(R_TW, velocity_error[..., :3])),
                _apply(R_WT, K[..., 3:] * _apply(R_TW, error[..., 3:]) + B[..., 3:] * _apply(R_TW, velocity_error[..., 3:])),
            ],
            axis=-1,
        )
        F = np.where(rotated[..., None], F_T, F) if rotated.ndim else F_T
    tau_posture = gains.k_posture * (gains.q_posture - q) - gains.d_posture * v
    task = _solve_vector(Lambda_inv, F - _apply(np.swapaxes(M_inv_JT, -1, -2), tau_posture))
    tau = _apply(np.swapaxes(J, -1, -2), task) + tau_posture + bias + gains.joint_damping * v
    return np.minimum(np.maximum(tau, -gains.torque_limit), gains.torque_limit)


def _impedance_one(gains: ImpedanceGains, q, v, R_WT, p_WT, J, M, bias, rotation_error, p_WC, V_WC, scale: float) -> np.ndarray:
    M_inv_JT = spd_solve(M, J.T)
    Lambda_inv = J @ M_inv_JT
    error = np.concatenate([rotation_error, p_WC - p_WT])
    velocity_error = V_WC - J @ v
    K, B = gains.K, gains.B
    if scale != 1.0:
        K = K.copy()
        K[3:5] *= scale
        B = 2.0 * gains.damping_ratio * np.sqrt(K)
    if gains.isotropic and scale == 1.0:
        F = K * error + B * velocity_error
    else:
        R_TW = R_WT.T
        F = np.concatenate(
            [
                R_WT @ (K[:3] * (R_TW @ error[:3]) + B[:3] * (R_TW @ velocity_error[:3])),
                R_WT @ (K[3:] * (R_TW @ error[3:]) + B[3:] * (R_TW @ velocity_error[3:])),
            ]
        )
    tau_posture = gains.k_posture * (gains.q_posture - q) - gains.d_posture * v
    task = spd_solve(Lambda_inv, F - M_inv_JT.T @ tau_posture)
    tau = J.T @ task + tau_posture + bias + gains.joint_damping * v
    return np.minimum(np.maximum(tau, -gains.torque_limit), gains.torque_limit)


def spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A^-1 b for symmetric positive definite A (one, or a batch). For one arm LAPACK's
    Cholesky solve costs a quarter of ``np.linalg.solve``'s call overhead; a batch is one
    ``np.linalg.solve``. An A that is not positive definite is an error, not a result."""
    if A.ndim == 2:
        _, x, info = lapack.dposv(A, b)
        if info != 0:
            raise RuntimeError(f"impedance controller: a matrix that must be positive definite is not (LAPACK info {info})")
        return x
    try:
        np.linalg.cholesky(A)
    except np.linalg.LinAlgError as exc:
        raise RuntimeError("impedance controller: a matrix that must be positive definite is not") from exc
    return np.linalg.solve(A, b)


def _solve_vector(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    return spd_solve(A, b[..., None])[..., 0] if A.ndim > 2 else spd_solve(A, b)


def _apply(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x, batched over the leading axes."""
    return A @ x if A.ndim == 2 else np.einsum("...ij,...j->...i", A, x)


# Rotations as arrays (wxyz quaternions, rotation vectors), batched.


# The Hamilton product's terms, row i of the product being sum_j _SIGN[i, j] a_j b_{_PAIR[i, j]}
# (in the order of the written-out product, so the sums round as it does).
_PAIR = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])
_SIGN = np.array([[1.0, -1.0, -1.0, -1.0], [1.0, 1.0, 1.0, -1.0], [1.0, -1.0, 1.0, 1.0], [1.0, 1.0, -1.0, 1.0]])
_CONJUGATE = np.array([1.0, -1.0, -1.0, -1.0])


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The Hamilton product a b (wxyz): the rotation b, then a."""
    return (a[..., None, :] * b[..., _PAIR] * _SIGN).sum(axis=-1)


def axis_angle_quaternion(direction: np.ndarray, angle: np.ndarray, norm: np.ndarray) -> np.ndarray:
    """The rotation by ``angle`` about ``direction`` / ``norm`` (the identity where norm is 0)."""
    half = 0.5 * np.asarray(angle)
    safe = np.where(norm > 0.0, norm, 1.0)
    return np.concatenate([np.cos(half)[..., None], (np.sin(half) / safe)[..., None] * direction], axis=-1)


def _canonical(quat: np.ndarray) -> np.ndarray:
    """Unit length, w >= 0 (q and -q are one rotation), as Drake's ToQuaternion gives it."""
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    return np.where(quat[..., :1] < 0.0, -quat, quat)


def quaternion_error(quat_desired: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """The angle-axis vector (angle in [0, pi] times the unit axis) of R_desired R^-1 from
    wxyz quaternions: correct for any angle, where the small-angle vee(skew) form of the
    matrices vanishes at 180 degrees."""
    conjugate = quat * _CONJUGATE
    return _quaternion_vector(_canonical(quaternion_multiply(quat_desired, conjugate)))


def _quaternion_vector(quat: np.ndarray) -> np.ndarray:
    """The angle-axis vector of a unit quaternion with w >= 0."""
    vector = quat[..., 1:]
    sin_half = np.linalg.norm(vector, axis=-1)
    angle = 2.0 * np.arctan2(sin_half, quat[..., 0])
    factor = np.where(sin_half > 1e-12, angle / np.where(sin_half > 1e-12, sin_half, 1.0), 2.0)
    return factor[..., None] * vector
