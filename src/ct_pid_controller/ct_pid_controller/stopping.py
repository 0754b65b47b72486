"""A smooth stop: from the current desired state (q, q', q'') to rest, within v/a limits.

Per joint the stop is the quartic ``q(t) = q0 + v0 t + a0 t^2/2 + c3 t^3 + c4 t^4`` with
``q'(T) = q''(T) = 0``: the minimum of the integral of jerk squared when the final
position is free (the transversality condition of the quintic makes its t^5
coefficient zero). It starts with the current acceleration, so the desired
acceleration stays continuous; all joints share one T (a coordinated stop).

T is the shortest one at which every joint's peak |q'| and |q''| on [0, T] stays
within the limits. The peaks are exact: |q''| peaks at the root of the (linear) jerk
or at an end, |q'| at the roots of q'' (a quadratic) or at an end. Peak velocity is
not monotone in T (an accelerating joint overshoots more on a long stop), so T is
bracketed on a geometric grid and then bisected. When no T meets the limits (the
start itself is at a limit and still pushing outward), the T of least violation is
used and ``within_limits`` is False.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .sampling import DesiredState

T_GRID = np.geomspace(1e-3, 60.0, 600)


def quartic_stop_coefficients(v0, a0, T):
    """c3, c4 of the stop over T; arrays broadcast (T may be (m, 1) against joints (n,))."""
    T = np.asarray(T, dtype=float)
    c3 = -(2.0 * a0 * T + 3.0 * v0) / (3.0 * T**2)
    c4 = (v0 + 0.5 * a0 * T) / (2.0 * T**3)
    return c3, c4


def peaks(v0, a0, T):
    """Exact max |q'| and |q''| over [0, T] per joint, and max |q'''| (at an end).

    ``T`` shape (m, 1) or scalar; returns arrays of shape (m, n)."""
    v0 = np.asarray(v0, dtype=float)
    a0 = np.asarray(a0, dtype=float)
    T = np.asarray(T, dtype=float)
    c3, c4 = quartic_stop_coefficients(v0, a0, T)
    T = np.broadcast_to(T, c3.shape)

    def vel(t):
        return v0 + a0 * t + 3.0 * c3 * t**2 + 4.0 * c4 * t**3

    def acc(t):
        return a0 + 6.0 * c3 * t + 12.0 * c4 * t**2

    with np.errstate(divide="ignore", invalid="ignore"):
        # jerk 6 c3 + 24 c4 t = 0
        tj = np.where(c4 != 0.0, -c3 / (4.0 * c4), 0.0)
        tj = np.clip(np.nan_to_num(tj), 0.0, T)
        a_peak = np.maximum(np.maximum(np.abs(a0) + 0 * T, np.abs(acc(tj))), 0.0)  # acc(T) = 0
        # q'' = 0: 12 c4 t^2 + 6 c3 t + a0 = 0
        A, B, C = 12.0 * c4, 6.0 * c3, a0 + 0 * T
        disc = np.maximum(B * B - 4.0 * A * C, 0.0)
        sq = np.sqrt(disc)
        quad = np.abs(A) > 1e-300
        r1 = np.where(quad, (-B - sq) / (2.0 * np.where(quad, A, 1.0)), np.where(B != 0, -C / np.where(B != 0, B, 1.0), 0.0))
        r2 = np.where(quad, (-B + sq) / (2.0 * np.where(quad, A, 1.0)), r1)
    v_peak = np.abs(v0) + 0 * T  # v(T) = 0
    for r in (r1, r2):
        r = np.clip(np.nan_to_num(r), 0.0, T)
        v_peak = np.maximum(v_peak, np.abs(vel(r)))
    j_peak = np.maximum(np.abs(6.0 * c3), np.abs(6.0 * c3 + 24.0 * c4 * T))
    return v_peak, a_peak, j_peak


class Stop(NamedTuple):
    """The stop from ``q0, v0, a0``: sample with :meth:`sample` (t from the stop's start)."""

    q0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    T: float
    within_limits: bool

    def sample(self, t: float) -> DesiredState:
        if self.T <= 0.0 or t >= self.T:
            return self.final_state()
        t = max(float(t), 0.0)
        c3, c4 = quartic_stop_coefficients(self.v0, self.a0, self.T)
        q = self.q0 + self.v0 * t + 0.5 * self.a0 * t**2 + c3 * t**3 + c4 * t**4
        qd = self.v0 + self.a0 * t + 3.0 * c3 * t**2 + 4.0 * c4 * t**3
        qdd = self.a0 + 6.0 * c3 * t + 12.0 * c4 * t**2
        return DesiredState(q, qd, qdd)

    def final_state(self) -> DesiredState:
        z = np.zeros_like(self.q0)
        if self.T <= 0.0:
            return DesiredState(self.q0.copy(), z, z.copy())
        c3, c4 = quartic_stop_coefficients(self.v0, self.a0, self.T)
        T = self.T
        q = self.q0 + self.v0 * T + 0.5 * self.a0 * T**2 + c3 * T**3 + c4 * T**4
        return DesiredState(q, z, z.copy())


def _ratio(v0, a0, T, v_max, a_max, j_max):
    vp, ap, jp = peaks(v0, a0, T)
    r = np.maximum(vp / v_max, ap / a_max)
    if j_max is not None:
        r = np.maximum(r, jp / j_max)
    return r.max(axis=-1)


def plan_stop(q0, v0, a0, v_max, a_max, j_max=None) -> Stop:
    """The shortest quartic stop from (q0, v0, a0) within the v/a (and j) limits."""
    q0, v0, a0 = (np.asarray(x, dtype=float).copy() for x in (q0, v0, a0))
    v_max = np.asarray(v_max, dtype=float)
    a_max = np.asarray(a_max, dtype=float)
    if not (np.any(v0 != 0.0) or np.any(a0 != 0.0)):
        return Stop(q0, v0, a0, 0.0, True)
    r = _ratio(v0, a0, T_GRID[:, None], v_max, a_max, j_max)
    ok = r <= 1.0
    if not ok.any():
        k = int(np.argmin(r))
        return Stop(q0, v0, a0, float(T_GRID[k]), False)
    k = int(np.argmax(ok))
    if k == 0:
        return Stop(q0, v0, a0, float(T_GRID[0]), True)
    lo, hi = float(T_GRID[k - 1]), float(T_GRID[k])  # infeasible, feasible
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if _ratio(v0, a0, np.array([[mid]]), v_max, a_max, j_max)[0] <= 1.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-12 * hi:
            break
    return Stop(q0, v0, a0, hi, True)
