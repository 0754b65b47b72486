"""The controller's smooth stop: from the current desired state (q, q', q'') to rest.

One stop implementation in the suite: :func:`minjerk_planner.boundary.stop`, the
shortest stop to rest under the velocity, acceleration and jerk limits with a
continuous acceleration (each joint brakes with jerk -J, acceleration held at most at
-a_max, then +J back to zero just as its velocity reaches zero; joints that stop early
hold still). It starts with the current acceleration, so the desired acceleration is
continuous through a cancel or a path-tolerance brake.

Here it is only made total: a start the limits cannot stop from (a velocity or
acceleration already past its limit, e.g. a goal accepted within the limit slack, or
limits not checked) gets the same brake under limits widened just enough for that
start, and ``within_limits`` is False; position limits are not the brake's concern
(the arm stops where it can). The stop is sampled with the planner's exact per-joint
evaluation (its switch times differ per joint; a shared-knot Hermite copy would
lose the jerk to round-off on switch intervals of microseconds).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from minjerk_planner import boundary

from .sampling import DesiredState


class Stop(NamedTuple):
    """The stop from ``q0, v0, a0``: sample with :meth:`sample` (t from the stop's start)."""

    q0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    T: float
    within_limits: bool
    trajectory: boundary.Trajectory | None = None  # None when already at rest (T = 0)

    def sample(self, t) -> DesiredState:
        """Desired state at time(s) ``t`` (scalar: arrays (n,); (m,): arrays (m, n))."""
        scalar = np.ndim(t) == 0
        if self.trajectory is None:
            f = self.final_state()
            return f if scalar else DesiredState(*(np.broadcast_to(x, (np.size(t), x.size)).copy() for x in f))
        if scalar:
            return self._sample_one(float(t))
        d = self.trajectory.derivatives(np.maximum(np.asarray(t, dtype=float), 0.0), 2)
        return DesiredState(d[0], d[1], d[2])

    def _sample_one(self, t: float) -> DesiredState:
        """One tick: each joint's piece at once (the planner's evaluation loops over joints)."""
        tr = self.trajectory
        t = min(max(t, 0.0), self.T)
        b = tr.breaks  # (n, pieces + 1)
        k = np.minimum(np.count_nonzero(b[:, 1:] <= t, axis=1), b.shape[1] - 2)
        rows = np.arange(b.shape[0])
        x = t - b[rows, k]
        c = tr.coeffs[rows, k]  # (n, 6) ascending
        q = ((((c[:, 5] * x + c[:, 4]) * x + c[:, 3]) * x + c[:, 2]) * x + c[:, 1]) * x + c[:, 0]
        qd = (((5 * c[:, 5] * x + 4 * c[:, 4]) * x + 3 * c[:, 3]) * x + 2 * c[:, 2]) * x + c[:, 1]
        qdd = ((20 * c[:, 5] * x + 12 * c[:, 4]) * x + 6 * c[:, 3]) * x + 2 * c[:, 2]
        return DesiredState(q, qd, qdd)

    def final_state(self) -> DesiredState:
        z = np.zeros_like(self.q0)
        q = self.q0 if self.trajectory is None else self.trajectory.derivatives([self.T], 0)[0, 0]
        return DesiredState(q.copy(), z, z.copy())


def _brake(q0, v0, a0, v_max, a_max, j_max):
    """boundary.stop under the limits, or (when the start forbids it) under limits widened
    to the start: (trajectory, within_limits)."""
    x0 = boundary.State(q0, v0, a0)
    try:
        return boundary.stop(x0, boundary.Limits(v_max, a_max, j_max)), True
    except boundary.Infeasible:
        pass
    # |a0| past a_max, or a velocity that the jerk-limited ramp-down of a0 carries past v_max
    a_w = np.maximum(a_max, np.abs(a0)) * (1 + 1e-9)
    v_w = np.maximum(v_max, np.abs(v0) + a0 * a0 / (2.0 * j_max)) * (1 + 1e-9)
    return boundary.stop(x0, boundary.Limits(v_w, a_w, j_max)), False


def plan_stop(q0, v0, a0, v_max, a_max, j_max) -> Stop:
    """The shortest stop from (q0, v0, a0) within the v/a/j limits (module docstring)."""
    q0, v0, a0 = (np.asarray(x, dtype=float).reshape(-1).copy() for x in (q0, v0, a0))
    v_max, a_max = np.asarray(v_max, dtype=float), np.asarray(a_max, dtype=float)
    if j_max is None:
        raise ValueError("the stop needs jerk limits (the robot's j_max)")
    j_max = np.asarray(j_max, dtype=float)
    if not (np.any(v0 != 0.0) or np.any(a0 != 0.0)):
        return Stop(q0, v0, a0, 0.0, True)
    traj, ok = _brake(q0, v0, a0, v_max, a_max, j_max)
    return Stop(q0, v0, a0, traj.duration, ok, traj)
