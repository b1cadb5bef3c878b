"""Generalized accommodation control, paper Eq. 1, as a Drake system (the law itself is
:func:`forcealign.control.laws.accommodate`).

    X_c[k] = X_c[k-1] + exp(-K_a |f_ext|) * dX_r[k]

The commanded pose advances along the reference by the reference's own step,
scaled down exponentially by the contact force, so free motion tracks the
reference exactly and contact slows the command to a crawl instead of winding
up a large impedance error.

An optional force limit latches an abort: from the first step whose |f| exceeds
it, the command stops advancing until a new reference is set, so a fastening
attempt backs off instead of pushing through.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from forcealign.control import laws
from forcealign.control.trajectory import PoseTrajectory, Reference


class AccommodationController(LeafSystem):
    """Input ``wrench`` (fx, fy, fz, tx, ty, tz); outputs ``X_WC`` (commanded pose),
    ``V_WC`` (commanded spatial velocity, angular first) and the reference's
    ``lateral_stiffness_scale`` for the impedance law.

    The reference trajectory is a context parameter, so one diagram serves every
    episode: :meth:`reset` swaps it in per episode, :meth:`set_trajectory` mid-episode.
    """

    def __init__(self, period: float, gain: float):
        super().__init__()
        self._period = period
        self._gain = gain
        self._wrench = self.DeclareVectorInputPort("wrench", 6)
        identity = PoseTrajectory(RigidTransform())
        self._trajectory_index = self.DeclareAbstractParameter(AbstractValue.Make(identity))
        self._force_limit_index = self.DeclareAbstractParameter(AbstractValue.Make(math.inf))
        # The law's state (forcealign.control.laws): p_WC, quaternion wxyz, V_WC, force scale, aborted.
        self._state = self.DeclareDiscreteState(laws.initial_state(np.zeros(3), np.array([1.0, 0, 0, 0]), np.zeros(6)))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), self._calc_pose,
            prerequisites_of_calc={self.xd_ticket()},
        )
        self.DeclareVectorOutputPort("V_WC", 6, self._calc_velocity, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort("scale", 1, self._calc_scale, prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "lateral_stiffness_scale", 1, self._calc_stiffness_scale, prerequisites_of_calc={self.all_parameters_ticket()}
        )

    def wrench_input(self):
        return self._wrench

    def reset(self, context: Context, trajectory: PoseTrajectory, force_limit: float = math.inf) -> None:
        """Start an episode on the trajectory at the context's time, moving with it."""
        context.get_mutable_abstract_parameter(self._force_limit_index).set_value(force_limit)
        context.get_mutable_abstract_parameter(self._trajectory_index).set_value(trajectory)
        t = context.get_time()
        X0 = trajectory.pose(t)
        context.SetDiscreteState(self._state, laws.initial_state(X0.translation(), X0.rotation().ToQuaternion().wxyz(), trajectory.velocity(t)))

    def set_trajectory(self, context: Context, trajectory: Reference) -> None:
        """Follow a new reference from the current command on (its displacements, not
        its absolute poses, move the command), and clear a force-limit abort."""
        context.get_mutable_abstract_parameter(self._trajectory_index).set_value(trajectory)
        x = context.get_discrete_state(self._state).get_value().copy()
        x[14] = 0.0
        context.SetDiscreteState(self._state, x)

    def aborted(self, context: Context) -> bool:
        return bool(context.get_discrete_state(self._state).get_value()[14])

    def commanded_pose(self, context: Context) -> RigidTransform:
        x = context.get_discrete_state(self._state).get_value()
        return RigidTransform(Quaternion(x[3:7]), x[:3])

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        trajectory: Reference = context.get_abstract_parameter(self._trajectory_index).get_value()
        t = context.get_time()
        wrench = self._wrench.Eval(context)
        dw, dp = trajectory.displacement(t, t + self._period, wrench)
        updated = laws.accommodate(
            context.get_discrete_state(self._state).get_value(), wrench, dw, dp, gain=self._gain,
            force_limit=context.get_abstract_parameter(self._force_limit_index).get_value(),
            accommodated=trajectory.accommodated, period=self._period,
        )
        discrete_state.set_value(self._state, updated)

    def _calc_pose(self, context: Context, output) -> None:
        output.set_value(self.commanded_pose(context))

    def _calc_velocity(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[7:13])

    def _calc_stiffness_scale(self, context: Context, output: BasicVector) -> None:
        trajectory: Reference = context.get_abstract_parameter(self._trajectory_index).get_value()
        output.SetFromVector([trajectory.lateral_stiffness_scale])

    def _calc_scale(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_discrete_state(self._state).get_value()[13:14])

