"""Desired joint state at any time from a trajectory given as knot arrays.

A trajectory is ``times (K,)`` (s, from its start, strictly increasing) and
``positions, velocities, accelerations (K, n)``. Between two knots the desired
state is the quintic Hermite polynomial that matches position, velocity and
acceleration at both knots, so it is C2 across knots and exact at every knot
whatever profile was sampled; a quintic (the paper's ``min_energy``) is
reproduced exactly everywhere, the bang-bang-jerk ``minmax_jerk`` to
``O(h^4)`` jerk-limited error between 1 kHz knots.

Outside the knots: before ``times[0]`` the first point (with its velocity and
acceleration, as given), after ``times[-1]`` the last position held with zero
velocity and acceleration.

Sampling is vectorised over query times (``np.searchsorted`` + Horner); the
segment coefficients are computed once, in :class:`Trajectory`.
"""
from __future__ import annotations

import bisect
from typing import NamedTuple

import numpy as np


class DesiredState(NamedTuple):
    """Desired position, velocity, acceleration; shape (n,) or (m, n)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


def quintic_hermite_coefficients(times, pos, vel, acc) -> np.ndarray:
    """Polynomial coefficients ``c[k, j, :]`` (power ``j`` = 0..5 in ``tau = t - times[k]``)
    of each segment ``k`` (K-1 of them), shape ``(K-1, 6, n)``."""
    h = np.diff(times)[:, None]
    p0, p1 = pos[:-1], pos[1:]
    v0, v1 = vel[:-1], vel[1:]
    a0, a1 = acc[:-1], acc[1:]
    dp = p1 - p0
    c = np.empty((len(h), 6, pos.shape[1]))
    c[:, 0] = p0
    c[:, 1] = v0
    c[:, 2] = a0 / 2.0
    c[:, 3] = (20.0 * dp - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h**2) / (2.0 * h**3)
    c[:, 4] = (-30.0 * dp + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h**2) / (2.0 * h**4)
    c[:, 5] = (12.0 * dp - 6.0 * (v1 + v0) * h + (a1 - a0) * h**2) / (2.0 * h**5)
    return c


class Trajectory:
    """A validated trajectory (times relative to its start) ready to sample.

    ``joint_names`` is informational; arrays are in that joint order.
    """

    def __init__(self, times, positions, velocities, accelerations, joint_names=()):
        self.times = np.ascontiguousarray(times, dtype=float).reshape(-1)
        self.positions = np.ascontiguousarray(positions, dtype=float)
        self.velocities = np.ascontiguousarray(velocities, dtype=float)
        self.accelerations = np.ascontiguousarray(accelerations, dtype=float)
        K = len(self.times)
        if K == 0:
            raise ValueError("a trajectory needs at least one point")
        for name, arr in (("positions", self.positions), ("velocities", self.velocities),
                          ("accelerations", self.accelerations)):
            if arr.ndim != 2 or arr.shape[0] != K:
                raise ValueError(f"{name} must have shape (K={K}, n), got {arr.shape}")
        if not (self.positions.shape == self.velocities.shape == self.accelerations.shape):
            raise ValueError("positions, velocities and accelerations must have the same shape")
        if K > 1 and np.any(np.diff(self.times) <= 0.0):
            raise ValueError("trajectory times must be strictly increasing")
        self.joint_names = tuple(joint_names)
        self.fitted = ""  # what feasibility.check_trajectory fitted ("positions", "velocities")
        self.from_start = False  # the first knot is the arm's desired state at the start, not a goal's point
        self.fit_start = None  # the desired state at the start that a fit or the first knot came from
        self.n = self.positions.shape[1]
        self._times_list = self.times.tolist()  # the arrays are not changed after construction
        self._duration = self._times_list[-1]
        self._coef = (quintic_hermite_coefficients(self.times, self.positions, self.velocities,
                                                   self.accelerations)
                      if K > 1 else np.zeros((0, 6, self.n)))
        self._zero = np.zeros(self.n)

    @property
    def start_time(self) -> float:
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        return float(self.times[-1])

    @property
    def duration(self) -> float:
        """Time from the trajectory's start (t = 0) to its last point."""
        return self._duration

    def sample(self, t) -> DesiredState:
        """Desired state at time(s) ``t`` (s from the trajectory's start); a scalar ``t``
        gives arrays of shape (n,), an array of shape (m,) gives (m, n)."""
        if type(t) is float:  # the per-tick call: skip the array round trip
            return self._sample_one(t)
        t_arr = np.asarray(t, dtype=float)
        if t_arr.ndim == 0:
            return self._sample_one(float(t_arr))
        tq = t_arr.reshape(-1)
        K = len(self.times)
        before = tq <= self.times[0]
        after = tq >= self.times[-1]
        if K > 1:
            k = np.clip(np.searchsorted(self.times, tq, side="right") - 1, 0, K - 2)
            q, qd, qdd = self.derivatives_at(k, tq - self.times[k], jerk=False)
        else:
            q = np.broadcast_to(self.positions[0], (len(tq), self.n)).copy()
            qd = np.zeros_like(q)
            qdd = np.zeros_like(q)
        if np.any(before):
            q[before] = self.positions[0]
            qd[before] = self.velocities[0]
            qdd[before] = self.accelerations[0]
        if np.any(after):
            q[after] = self.positions[-1]
            qd[after] = 0.0
            qdd[after] = 0.0
        return DesiredState(q, qd, qdd)

    def _sample_one(self, t: float) -> DesiredState:
        """One query time: the same polynomial, without the vectorised bookkeeping."""
        times = self._times_list
        if t <= times[0]:
            return DesiredState(self.positions[0].copy(), self.velocities[0].copy(),
                                self.accelerations[0].copy())
        if t >= times[-1]:
            return self.final_state()
        k = bisect.bisect_right(times, t) - 1
        x = t - times[k]
        x2 = x * x
        x3 = x2 * x
        # a flat list converts faster than a nested one (the per-tick path)
        basis = np.array([1.0, x, x2, x3, x3 * x, x3 * x2,
                          0.0, 1.0, 2.0 * x, 3.0 * x2, 4.0 * x3, 5.0 * x3 * x,
                          0.0, 0.0, 2.0, 6.0 * x, 12.0 * x2, 20.0 * x3]).reshape(3, 6)
        out = basis.dot(self._coef[k])  # the same product as ``@``, with less call overhead
        return DesiredState(out[0], out[1], out[2])

    def derivatives_at(self, segment, tau, jerk: bool = True):
        """Position, velocity, acceleration and (``jerk``) jerk, each (m, n), at local times
        ``tau`` (m,) within segments ``segment`` (m,) (indices into the knots), vectorised."""
        c = self._coef[segment]  # (m, 6, n)
        x = np.asarray(tau, dtype=float)[:, None]
        q = c[:, 5]
        for j in (4, 3, 2, 1, 0):
            q = q * x + c[:, j]
        qd = c[:, 5] * 5.0
        for j in (4, 3, 2, 1):
            qd = qd * x + c[:, j] * j
        qdd = c[:, 5] * 20.0
        for j, f in ((4, 12.0), (3, 6.0), (2, 2.0)):
            qdd = qdd * x + c[:, j] * f
        if not jerk:
            return q, qd, qdd
        qddd = (c[:, 5] * 60.0 * x + c[:, 4] * 24.0) * x + c[:, 3] * 6.0
        return q, qd, qdd, qddd

    def final_state(self) -> DesiredState:
        """The state held after the end: last position, zero velocity and acceleration."""
        return DesiredState(self.positions[-1].copy(), self._zero.copy(), self._zero.copy())

