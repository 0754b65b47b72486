"""Both criteria through joint-space via points, with the via times chosen.

``min_energy``: the minimum of the integral of jerk squared through the vias
at given times is a quintic spline (``q^(6) = 0`` on each segment), continuous
up to the 4th derivative at the interior vias, velocities and accelerations
there free, boundary states at the ends given (rest by default). With the
positions fixed, each segment is the quintic Hermite piece of its end
positions, velocities and accelerations, so q, q', q'' are continuous by
construction and continuity of jerk and snap at the interior vias is a
block-tridiagonal linear system in the via velocities and accelerations: one
sparse LU factorisation, one solve for all joints at once.

Via times. From rest to rest, a spline through fixed positions stretched in
time by ``lambda`` has velocity, acceleration and jerk scaled by
``lambda^-1, ^-2, ^-3`` and its integral of jerk^2 by ``lambda^-5``, so the
*distribution* of time over the segments that minimises the integral of
jerk^2 does not depend on the total. We choose it once (minimising the
weighted sum over joints of the integral of jerk^2, weights ``1/j_max^2``),
then the total ``T`` is the smallest one that keeps every joint within its
v/a/j limits, in closed form from the peaks at unit total time (exact
peaks). That is the minimum-jerk timing at the least total time; a
time-optimal distribution would shorten the total at the price of jerk, the
opposite of the paper's aim. Given a total duration instead, the same
distribution is used (it is optimal at every total) and the limits are
checked. With moving end states scaling is no longer exact: the distribution
is optimised at the requested (or a first estimate of the) total and the
shortest feasible total for it is found by a geometric scan upwards (12 per
decade, from a tenth of the rest-to-rest estimate) and bisection; feasibility
is again checked with the exact peaks.

``minmax_jerk``: the minimum of max |jerk| through the vias at given times is
a linear program over piecewise-constant jerk on a grid that has every via
time as a node (HiGHS), per joint. Its optimum approaches the continuous one
from above as the grid is refined; the trajectory it returns is exact (a
piecewise cubic, continuous acceleration). The via times are those of the
``min_energy`` distribution; the same scaling gives the shortest total.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.optimize
import scipy.sparse as sp
import scipy.sparse.linalg

from . import boundary
from .boundary import DEG, LIMIT_RTOL, Infeasible, Limits, State, Trajectory
from .profiles import MIN_ENERGY, MINMAX_JERK


class ViaPlan(NamedTuple):
    """A trajectory through vias: ``via_times`` (K+1,) are knots of ``trajectory``."""

    trajectory: Trajectory
    via_times: np.ndarray
    duration: float
    peaks: boundary.Peaks


def _check_vias(vias, n=None):
    P = np.asarray(vias, dtype=float)
    if P.ndim != 2 or P.shape[0] < 2:
        raise ValueError(f"vias must be an array (number of points >= 2, joints), got shape {P.shape}")
    if n is not None and P.shape[1] != n:
        raise ValueError(f"vias have {P.shape[1]} joints, the limits {n}")
    if not np.all(np.isfinite(P)):
        raise ValueError("vias have non-finite values (NaN or inf)")
    return P


def _hermite_linear(h):
    """Per segment: coefficients (c0..c5, 6) as linear maps of (dq, v0, a0, v1, a1): (K, 5, 6)."""
    K = h.size
    eye = np.eye(5)
    z = np.zeros((K, 5))
    x0 = State(z, np.broadcast_to(eye[1], (K, 5)), np.broadcast_to(eye[2], (K, 5)))
    x1 = State(np.broadcast_to(eye[0], (K, 5)), np.broadcast_to(eye[3], (K, 5)), np.broadcast_to(eye[4], (K, 5)))
    return boundary.min_energy_coefficients(x0, x1, h)


def min_energy_spline(vias, times, start: State | None = None, goal: State | None = None) -> Trajectory:
    """The minimum-integral-jerk^2 spline through ``vias`` (K+1, n) at ``times`` (K+1,).

    ``start``/``goal`` give the end velocities and accelerations (positions are
    the first and last via); None is rest.
    """
    P = _check_vias(vias)
    t = np.asarray(times, dtype=float).reshape(-1)
    K, n = P.shape[0] - 1, P.shape[1]
    if t.shape != (K + 1,) or not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise ValueError(f"times must be {K + 1} strictly increasing finite values, got {t}")
    t = t - t[0]
    h = np.diff(t)
    v = np.zeros((K + 1, n))
    a = np.zeros((K + 1, n))
    if start is not None:
        v[0], a[0] = start.qd, start.qdd
    if goal is not None:
        v[K], a[K] = goal.qd, goal.qdd
    L = _hermite_linear(h)  # (K, 5, 6)
    # Jerk and snap at the start and end of each segment as linear maps of (dq, v0, a0, v1, a1).
    c3, c4, c5 = L[..., 3], L[..., 4], L[..., 5]
    hh = h[:, None]
    j_start, s_start = 6 * c3, 24 * c4
    j_end, s_end = 6 * c3 + 24 * c4 * hh + 60 * c5 * hh**2, 24 * c4 + 120 * c5 * hh
    if K > 1:
        # Unknowns (v_k, a_k), k = 1..K-1, at columns 2(k-1), 2(k-1)+1. Row pairs per interior knot k:
        # end of segment k-1 minus start of segment k, for jerk and for snap.
        dq = np.diff(P, axis=0)  # (K, n)
        k = np.arange(1, K)
        rows, cols, vals = [], [], []
        rhs = np.zeros((2 * (K - 1), n))
        known = np.stack([v, a], axis=1)  # (K+1, 2, n): end knots are given
        for r_off, (end, beg) in enumerate(((j_end, j_start), (s_end, s_start))):
            row = 2 * (k - 1) + r_off
            # segment k-1: (dq, v_{k-1}, a_{k-1}, v_k, a_k); segment k: (dq, v_k, a_k, v_{k+1}, a_{k+1})
            rhs[row] -= end[k - 1, 0, None] * dq[k - 1] - beg[k, 0, None] * dq[k]
            for knot, which, coef in ((k - 1, 0, end[k - 1, 1]), (k - 1, 1, end[k - 1, 2]),
                                      (k, 0, end[k - 1, 3] - beg[k, 1]), (k, 1, end[k - 1, 4] - beg[k, 2]),
                                      (k + 1, 0, -beg[k, 3]), (k + 1, 1, -beg[k, 4])):
                inner = (knot >= 1) & (knot <= K - 1)
                rows.append(row[inner])
                cols.append(2 * (knot[inner] - 1) + which)
                vals.append(coef[inner])
                rhs[row[~inner]] -= coef[~inner, None] * known[knot[~inner], which]
        rows, cols, vals = (np.concatenate(x) for x in (rows, cols, vals))
        M = sp.csc_matrix((vals, (rows, cols)), shape=(2 * (K - 1), 2 * (K - 1)))
        x = scipy.sparse.linalg.splu(M).solve(rhs)
        v[1:K], a[1:K] = x[0::2], x[1::2]
    inputs = np.stack([np.diff(P, axis=0), v[:-1], a[:-1], v[1:], a[1:]], axis=1)  # (K, 5, n)
    coeffs = np.einsum("kbc,kbn->nkc", L, inputs)
    coeffs[..., 0] = P[:-1].T
    breaks = np.broadcast_to(t, (n, K + 1)).copy()
    return Trajectory(MIN_ENERGY, breaks, coeffs, t.copy())


def _weights(lim: Limits | None, n):
    return np.ones(n) if lim is None else 1.0 / lim.j_max**2


def _initial_ratios(P):
    # Chord lengths (max over joints, scaled) to the 1/2: a cheap start the optimiser refines.
    d = np.sqrt(np.max(np.abs(np.diff(P, axis=0)), axis=1) + 1e-9 * np.ptp(P).max() + 1e-300)
    return d / d.sum()


def _segment_energy(P, v, a, h):
    """Integral of jerk^2 of each quintic Hermite segment: (n, K) for knot data (K+1, n), durations (K,)."""
    c = boundary.min_energy_coefficients(State(P[:-1], v[:-1], a[:-1]), State(P[1:], v[1:], a[1:]), h)  # (K, n, 6)
    c3, c4, c5 = c[..., 3], c[..., 4], c[..., 5]
    hh = h[:, None]
    # int_0^h (6 c3 + 24 c4 t + 60 c5 t^2)^2 dt, expanded
    e = (36 * c3**2 * hh + 144 * c3 * c4 * hh**2 + (192 * c4**2 + 240 * c3 * c5) * hh**3
         + 720 * c4 * c5 * hh**4 + 720 * c5**2 * hh**5)
    return e.T


def optimal_ratios(vias, lim: Limits | None = None, start: State | None = None, goal: State | None = None,
                   total: float = 1.0, maxiter: int = 200) -> np.ndarray:
    """Segment-time fractions (K,) that minimise the weighted integral of jerk^2 at total ``total``.

    The gradient is exact and cheap by the envelope theorem: the via
    velocities and accelerations are optimal for the given times, so the
    derivative of the total with respect to one segment's duration is that
    segment's own derivative with its end data held fixed.
    """
    P = _check_vias(vias)
    K = P.shape[0] - 1
    r0 = _initial_ratios(P)
    if K == 1:
        return np.ones(1)
    w = _weights(lim, P.shape[1])

    def cost(z):
        r = np.exp(z - z.max())
        r = r / r.sum()
        h = r * total
        tr = min_energy_spline(P, np.r_[0.0, np.cumsum(h)], start, goal)
        v = np.vstack([tr.coeffs[:, :, 1].T, np.zeros((1, P.shape[1])) if goal is None else goal.qd])
        acc = np.vstack([2 * tr.coeffs[:, :, 2].T, np.zeros((1, P.shape[1])) if goal is None else goal.qdd])
        E = float(w @ _segment_energy(P, v, acc, h).sum(axis=1))
        dh = 1e-6 * h
        dE = w @ (_segment_energy(P, v, acc, h + dh) - _segment_energy(P, v, acc, h - dh)) / (2 * dh)  # (K,)
        # h = total * softmax(z): dh/dz = total (diag(r) - r r^T)
        g = total * (r * dE - r * (r @ dE))
        return np.log(E + 1e-300), g / (E + 1e-300)

    res = scipy.optimize.minimize(cost, np.log(r0), jac=True, method="L-BFGS-B", options={"maxiter": maxiter})
    z = res.x if res.fun <= cost(np.log(r0))[0] else np.log(r0)
    r = np.exp(z - z.max())
    return r / r.sum()


def _scale_to_limits(pk: boundary.Peaks, lim: Limits) -> float:
    """Smallest time-stretch factor making unit-time peaks feasible (rest ends: exact)."""
    return float(np.max(np.maximum.reduce([pk.velocity / lim.v_max, np.sqrt(pk.acceleration / lim.a_max),
                                           np.cbrt(pk.jerk / lim.j_max)])))


def _check_positions(pk: boundary.Peaks, lim: Limits, what: str):
    if lim.q_min is None:
        return
    out = np.flatnonzero((pk.q_low < lim.q_min) | (pk.q_high > lim.q_max))
    if out.size:
        i = out[0]
        raise Infeasible(f"the {what} through the vias leaves joint {i + 1}'s position limits "
                         f"[{lim.q_min[i]:.6g}, {lim.q_max[i]:.6g}] between vias (it reaches "
                         f"[{pk.q_low[i]:.6g}, {pk.q_high[i]:.6g}]); add vias or move them away from the limit")


def _check_limits(traj: Trajectory, lim: Limits, what: str) -> boundary.Peaks:
    pk = traj.peaks()
    r = boundary._ratios(pk, Limits(lim.v_max, lim.a_max, lim.j_max))
    if r.max() > LIMIT_RTOL:
        j, li = np.unravel_index(np.argmax(r), r.shape)
        raise Infeasible(f"the {what} in {traj.duration:.6g} s exceeds joint {j + 1}'s "
                         f"{boundary._LIMIT_NAMES[li]} limit by {100 * r[j, li]:.3g} %; "
                         "choose a longer duration (0 = the shortest feasible)")
    _check_positions(pk, lim, what)
    return pk


def _validate_ends(P, lim, start, goal):
    n = P.shape[1]
    if lim.q_min is not None:
        bad = np.argwhere((P < lim.q_min) | (P > lim.q_max))
        if bad.size:
            i, j = bad[0]
            raise Infeasible(f"via {i} puts joint {j + 1} at {P[i, j]:.6g} rad, outside its limits "
                             f"[{lim.q_min[j]:.6g}, {lim.q_max[j]:.6g}]")
    for name, x, q in (("start", start, P[0]), ("goal", goal, P[-1])):
        if x is not None:
            if not np.allclose(x.q, q, atol=1e-12, rtol=0):
                which = "first" if name == "start" else "last"
                raise ValueError(f"the {name} state's position must be the {which} via")
            boundary.check_state(name, State(np.asarray(x.q, float).reshape(n), x.qd, x.qdd), lim)


def _moving(x):
    return x is not None and (np.any(np.asarray(x.qd) != 0) or np.any(np.asarray(x.qdd) != 0))


def _dedupe(P):
    keep = np.r_[True, np.any(np.diff(P, axis=0) != 0, axis=1)]
    if keep.sum() < 2:
        raise ValueError("the vias are all the same point: there is no motion to time")
    return P[keep], keep


def plan_min_energy(vias, lim: Limits, start: State | None = None, goal: State | None = None,
                    duration: float | None = None) -> ViaPlan:
    """The minimum-jerk spline through ``vias`` within the limits (see module docstring).

    Consecutive repeated vias are merged (a zero-length segment has no time).
    """
    P, _ = _dedupe(_check_vias(vias, lim.v_max.size))
    _validate_ends(P, lim, start, goal)
    moving = _moving(start) or _moving(goal)
    if not moving:
        r = optimal_ratios(P, lim)
        unit = min_energy_spline(P, np.r_[0.0, np.cumsum(r)])
        pk = unit.peaks()
        _check_positions(pk, lim, "min_energy spline")  # the path does not change with the total
        T = _scale_to_limits(pk, lim) * (1 + 1e-12) if not duration else float(duration)
        traj = min_energy_spline(P, np.r_[0.0, np.cumsum(r)] * T)
        pk = _check_limits(traj, lim, "min_energy spline")
        return ViaPlan(traj, traj.knots.copy(), traj.duration, pk)
    # Moving ends: optimise the distribution at a first total, then search the shortest feasible total.
    r_rest = optimal_ratios(P, lim)
    if duration:
        T0 = float(duration)
    else:
        T0 = _scale_to_limits(min_energy_spline(P, np.r_[0.0, np.cumsum(r_rest)]).peaks(), lim)
    r = optimal_ratios(P, lim, start, goal, total=T0)
    if duration:
        traj = min_energy_spline(P, np.r_[0.0, np.cumsum(r)] * float(duration), start, goal)
        pk = _check_limits(traj, lim, "min_energy spline")
        return ViaPlan(traj, traj.knots.copy(), traj.duration, pk)

    def margin(T):
        tr = min_energy_spline(P, np.r_[0.0, np.cumsum(r)] * T, start, goal)
        return float(boundary._ratios(tr.peaks(), lim).max())

    T = _search(margin, T0)
    traj = min_energy_spline(P, np.r_[0.0, np.cumsum(r)] * T, start, goal)
    pk = _check_limits(traj, lim, "min_energy spline")
    return ViaPlan(traj, traj.knots.copy(), traj.duration, pk)


def _search(margin, T0, decades=(-1, 2), per_decade=12, bisections=40):
    """Smallest T with margin(T) <= LIMIT_RTOL: geometric scan upwards, then bisection (not monotone)."""
    Ts = T0 * np.logspace(decades[0], decades[1], per_decade * (decades[1] - decades[0]) + 1)
    prev = None
    for T in Ts:  # one spline per step; stops at the first feasible one
        if margin(T) <= LIMIT_RTOL:
            a, b = (prev if prev is not None else T), T
            for _ in range(bisections):
                mid = np.sqrt(a * b)
                a, b = (a, mid) if margin(mid) <= LIMIT_RTOL else (mid, b)
            return b
        prev = T
    raise Infeasible(f"no total duration between {Ts[0]:.3g} s and {Ts[-1]:.3g} s keeps the spline through the "
                     "vias within the limits from these end states")


# --------------------------------------------------------------------------- minmax_jerk (LP)
def minmax_jerk_lp(vias, times, start: State | None = None, goal: State | None = None,
                   intervals: int = 400) -> Trajectory:
    """Min of max |jerk| per joint through ``vias`` at ``times``: piecewise-constant jerk LP (HiGHS).

    The grid has about ``intervals`` equal-ish steps, every via time a node;
    the returned trajectory's knots are all the grid nodes.
    """
    P = _check_vias(vias)
    t = np.asarray(times, dtype=float).reshape(-1) - float(times[0])
    K, n = P.shape[0] - 1, P.shape[1]
    h = np.diff(t)
    if t.shape != (K + 1,) or not np.all(h > 0):
        raise ValueError(f"times must be {K + 1} strictly increasing values")
    counts = np.maximum(4, np.round(intervals * h / t[-1]).astype(int))
    grid = np.concatenate([np.linspace(t[k], t[k + 1], counts[k] + 1)[:-1] for k in range(K)] + [t[-1:]])
    s, e = grid[:-1], grid[1:]
    N = s.size
    v0 = np.zeros(n) if start is None else np.asarray(start.qd, float)
    a0 = np.zeros(n) if start is None else np.asarray(start.qdd, float)
    v1 = np.zeros(n) if goal is None else np.asarray(goal.qd, float)
    a1 = np.zeros(n) if goal is None else np.asarray(goal.qdd, float)
    T = t[-1]
    # Positions at the vias 1..K, then the final velocity and acceleration, linear in u (exact).
    tv = t[1:, None]
    past = e[None, :] <= tv + 1e-12 * T
    Aq = np.where(past, ((tv - s) ** 3 - np.maximum(tv - e, 0) ** 3) / 6, 0.0)
    Av = ((T - s) ** 2 - (T - e) ** 2) / 2
    Aa = e - s
    A_eq = np.vstack([Aq, Av, Aa])
    eye = sp.identity(N, format="csr")
    col = sp.csr_matrix(-np.ones((N, 1)))
    A_ub = sp.vstack([sp.hstack([eye, col]), sp.hstack([-eye, col])], format="csr")
    A_eq_s = sp.hstack([sp.csr_matrix(A_eq), sp.csr_matrix((A_eq.shape[0], 1))], format="csr")
    c = np.r_[np.zeros(N), 1.0]
    U = np.zeros((n, N))
    for j in range(n):  # one small LP per joint
        free = P[0, j] + v0[j] * t[1:] + a0[j] * t[1:] ** 2 / 2
        b_eq = np.r_[P[1:, j] - free, v1[j] - v0[j] - a0[j] * T, a1[j] - a0[j]]
        res = scipy.optimize.linprog(c, A_ub=A_ub, b_ub=np.zeros(2 * N), A_eq=A_eq_s, b_eq=b_eq,
                                     bounds=[(None, None)] * N + [(0.0, None)], method="highs")
        if res.status != 0:
            raise ArithmeticError(f"minmax_jerk LP for joint {j + 1} failed: {res.message}")
        u = res.x[:N]
        # HiGHS meets the equalities to its feasibility tolerance; the least-norm correction makes the
        # trajectory pass the vias to rounding (it moves the peak jerk by that tolerance only).
        U[j] = u + np.linalg.lstsq(A_eq, b_eq - A_eq @ u, rcond=None)[0]
    # Integrate exactly: piecewise cubics; knots are the grid nodes.
    coeffs = np.zeros((n, N, DEG + 1))
    q, v, a = P[0].copy(), v0.copy(), a0.copy()
    dt = e - s
    for i in range(N):  # the LP grid (hundreds of steps), once per plan
        u = U[:, i]
        coeffs[:, i, :4] = np.stack([q, v, a / 2, u / 6], axis=-1)
        h = dt[i]
        q, v, a = q + v * h + a * h**2 / 2 + u * h**3 / 6, v + a * h + u * h**2 / 2, a + u * h
    breaks = np.broadcast_to(grid, (n, N + 1)).copy()
    # Every grid node is a knot: the jerk switches there (a sampler that keeps them reproduces the
    # piecewise cubic exactly under quintic Hermite interpolation).
    return Trajectory(MINMAX_JERK, breaks, coeffs, grid.copy())


def plan_minmax_jerk(vias, lim: Limits, intervals: int = 400, duration: float | None = None) -> ViaPlan:
    """Min of max |jerk| through ``vias`` from rest to rest, at the shortest total within the limits."""
    P, _ = _dedupe(_check_vias(vias, lim.v_max.size))
    _validate_ends(P, lim, None, None)
    r = optimal_ratios(P, lim)
    times = np.r_[0.0, np.cumsum(r)]
    unit = minmax_jerk_lp(P, times, intervals=intervals)
    pk = unit.peaks()
    _check_positions(pk, lim, "minmax_jerk trajectory")
    # Rest to rest the LP's solution scales exactly with the total: u ~ T^-3.
    T = _scale_to_limits(pk, lim) * (1 + 1e-12) if not duration else float(duration)
    traj = Trajectory(MINMAX_JERK, unit.breaks * T,
                      unit.coeffs * T ** -np.arange(DEG + 1), unit.knots * T)
    pk = _check_limits(traj, lim, "minmax_jerk trajectory")
    return ViaPlan(traj, times * T, traj.duration, pk)


def plan(kind: str, vias, lim: Limits, start: State | None = None, goal: State | None = None,
         duration: float | None = None) -> ViaPlan:
    """``kind`` through ``vias`` within ``lim`` (rest ends unless start/goal are given for min_energy)."""
    if kind == MIN_ENERGY:
        return plan_min_energy(vias, lim, start, goal, duration)
    if kind == MINMAX_JERK:
        if _moving(start) or _moving(goal):
            raise ValueError("minmax_jerk through vias plans from rest to rest; use min_energy for moving ends")
        return plan_minmax_jerk(vias, lim, duration=duration)
    raise ValueError(f"unknown kind {kind!r}; known: {MINMAX_JERK}, {MIN_ENERGY}")
