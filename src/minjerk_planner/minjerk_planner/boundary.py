"""The paper's two criteria between any boundary states, their minimum time
under velocity/acceleration/jerk limits, and the shortest smooth stop.

Sections 3 and 4 of the paper move from rest to rest. From a moving state
``(q0, q0', q0'')`` to a goal state ``(q1, q1', q1'')`` in time ``T``:

- ``min_energy``: the minimum of the integral of jerk squared is the quintic
  that meets the six boundary conditions (the Euler-Lagrange equation
  ``q^(6) = 0``), in closed form.
- ``minmax_jerk``: the minimum of max |jerk| for the triple integrator. Its
  switching function (the adjoint times the input vector) is a quadratic in
  ``t``, so the optimal jerk is bang-bang ``+m, -m, +m`` with at most two
  switches ``t1 <= t2``. Writing the three end conditions in normalised time
  and eliminating the switch times leaves one quartic in the signed jerk
  ``m`` (see :func:`_minmax_quartic`); its leading coefficient is the
  constant 3/16, so no degree is ever lost. Each real root gives candidate
  switch times; the valid candidates (``0 <= t1 <= t2 <= 1``) are polished by
  Newton on the three end conditions and the one with the smallest ``|m|`` is
  the optimum.

Minimum time (:func:`t_min`): the smallest ``T`` at which every joint's
profile stays within its limits (and the position limits, when given). The
peaks are exact: a polynomial piece's extrema are at its ends and at the real
roots of its derivative (closed-form roots polished by Newton). Feasibility
need not be monotone in ``T`` (from a moving start a long ``T`` can overshoot
a position limit, a short one breaks the jerk limit, and two joints can have
disjoint feasible windows), so the search scans a geometric grid of ``T``
decade by decade, zooms into every dip of the worst margin between grid
points (a feasible window narrower than the grid), rescans the first
feasible step finely, then finds its left edge by k-section; the result is
checked with the exact peaks. A window that neither the grid nor a dip
reveals is missed, which gives a longer, still feasible ``T`` (or a refusal).

Every trajectory is a :class:`Trajectory`: per-joint piecewise polynomials
(ascending coefficients in local time), with exact evaluation and peaks.
Requests no trajectory within the limits can meet raise :class:`Infeasible`
with the joint, the limit and the numbers.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .profiles import MIN_ENERGY, MINMAX_JERK, PEAK_COEFFICIENTS

KINDS = (MINMAX_JERK, MIN_ENERGY)
DEG = 5  # every piece is stored as a quintic (bang-bang pieces have zero top coefficients)
# A peak may exceed its limit by this much relative (the exactness of the root-based peaks).
LIMIT_RTOL = 1e-12
_LIMIT_NAMES = ("velocity", "acceleration", "jerk")


class Infeasible(ValueError):
    """No trajectory within the limits meets the request; the message says which joint and why."""


class State(NamedTuple):
    """Position, velocity, acceleration; each of shape ``(..., n)``."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray


class Limits(NamedTuple):
    """Symmetric velocity/acceleration/jerk limits ``(n,)``; optional position limits."""

    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    q_min: np.ndarray | None = None
    q_max: np.ndarray | None = None


def limits(v_max, a_max, j_max, q_min=None, q_max=None) -> Limits:
    """Validated :class:`Limits` (positive, finite, same length)."""
    arrs = [np.atleast_1d(np.asarray(x, dtype=float)) for x in (v_max, a_max, j_max)]
    n = arrs[0].shape[-1]
    for name, x in zip(("v_max", "a_max", "j_max"), arrs):
        if x.shape != (n,):
            raise ValueError(f"{name} must have one value per joint ({n}), got shape {x.shape}")
        if not np.all(np.isfinite(x) & (x > 0)):
            raise ValueError(f"{name} must be positive and finite, got {x}")
    qlo = qhi = None
    if (q_min is None) != (q_max is None):
        raise ValueError("give both q_min and q_max, or neither")
    if q_min is not None:
        qlo, qhi = (np.asarray(x, dtype=float).reshape(n) for x in (q_min, q_max))
        if not np.all(qlo < qhi):
            raise ValueError(f"q_min must be below q_max, got {qlo} and {qhi}")
    return Limits(*arrs, qlo, qhi)


def state(q, qd=None, qdd=None) -> State:
    """A :class:`State`; missing derivatives are zero (rest)."""
    q = np.asarray(q, dtype=float)
    z = np.zeros_like(q)
    qd = z if qd is None else np.broadcast_to(np.asarray(qd, dtype=float), q.shape)
    qdd = z if qdd is None else np.broadcast_to(np.asarray(qdd, dtype=float), q.shape)
    for name, x in (("position", q), ("velocity", qd), ("acceleration", qdd)):
        if not np.all(np.isfinite(x)):
            raise ValueError(f"boundary {name} has non-finite values: {x}")
    return State(q, qd, qdd)


# --------------------------------------------------------------------------- polynomials
def _derivative(c, k=1):
    """Ascending coefficients (..., D+1) -> those of the k-th derivative, same length."""
    c = np.asarray(c, dtype=float)
    D = c.shape[-1] - 1
    out = c
    for _ in range(k):
        out = np.concatenate([out[..., 1:] * np.arange(1, D + 1), np.zeros(out.shape[:-1] + (1,))], axis=-1)
    return out


def _horner(c, x):
    """Evaluate ascending coefficients ``c`` (..., D+1) at ``x`` (...)."""
    y = np.zeros(np.broadcast_shapes(c.shape[:-1], np.shape(x)))
    for k in range(c.shape[-1] - 1, -1, -1):
        y = y * x + c[..., k]
    return y


def _polish_roots(c, r, iterations=2):
    """Newton steps on complex roots ``r`` (..., D) of ascending ``c`` (..., D+1)."""
    dc = _derivative(c)
    for _ in range(iterations):
        f = _horner(c[..., None, :].astype(complex), r)
        df = _horner(dc[..., None, :].astype(complex), r)
        step = np.where(df != 0, f / np.where(df != 0, df, 1.0), 0.0)
        r = r - np.where(np.isfinite(step), step, 0.0)
    return r


def _cbrt_c(z):
    """Principal complex cube root."""
    return np.where(z == 0, 0.0, np.abs(z) ** (1.0 / 3.0) * np.exp(1j * np.angle(z) / 3.0))


def _cubic_roots(c, polish: int = 0):
    """The three complex roots of ascending ``c`` (..., 4), c[..., 3] != 0 (Cardano; ``polish`` Newton steps)."""
    a, b, cc = (c[..., k] / c[..., 3] for k in (2, 1, 0))
    p = b - a * a / 3.0
    q = 2 * a**3 / 27.0 - a * b / 3.0 + cc
    sq = np.sqrt((q * q / 4.0 + p**3 / 27.0).astype(complex))
    w = -q / 2.0 + np.where(np.real(np.conj(sq) * -q) >= 0, sq, -sq)  # the larger of -q/2 +- sq
    u = _cbrt_c(w)
    omega = np.exp(2j * np.pi / 3.0)
    us = u[..., None] * np.array([1.0, omega, omega**2])
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(us != 0, us - p[..., None] / (3.0 * np.where(us != 0, us, 1.0)), 0.0)
    r = t - a[..., None] / 3.0
    return _polish_roots(c, r, polish) if polish else r


def _quartic_roots(c, polish: int = 0):
    """The four complex roots of ascending ``c`` (..., 5), c[..., 4] != 0 (Ferrari; ``polish`` Newton steps)."""
    b, cc, d, e = (c[..., k] / c[..., 4] for k in (3, 2, 1, 0))
    p = cc - 3 * b * b / 8.0
    q = d - b * cc / 2.0 + b**3 / 8.0
    r = e - b * d / 4.0 + b * b * cc / 16.0 - 3 * b**4 / 256.0
    # Resolvent cubic 8 m^3 + 8 p m^2 + (2 p^2 - 8 r) m - q^2 = 0: take its root of largest modulus.
    res = np.stack([-q * q, 2 * p * p - 8 * r, 8 * p, np.full_like(p, 8.0)], axis=-1)
    ms = _cubic_roots(res, 1)
    m = np.take_along_axis(ms, np.argmax(np.abs(ms), axis=-1)[..., None], -1)[..., 0]
    s2m = np.sqrt(2 * m)
    with np.errstate(divide="ignore", invalid="ignore"):
        qq = np.where(s2m != 0, q / np.where(s2m != 0, s2m, 1.0), 0.0)
    roots = []
    for s1 in (1.0, -1.0):
        disc = np.sqrt(-(2 * p + 2 * m + s1 * 2 * qq))
        for s2 in (1.0, -1.0):
            roots.append((s1 * s2m + s2 * disc) / 2.0)
    y = np.stack(roots, axis=-1) - b[..., None] / 4.0
    return _polish_roots(c, y, polish) if polish else y


def _unit_roots(c):
    """Real parts of the roots of ascending ``c`` (..., D+1), clipped to [0, 1]; NaN pads.

    Grouped by effective degree (leading coefficients below 1e-13 of the
    largest are dropped), each group solved in closed form. The roots are
    critical points where the caller evaluates the polynomial, so an error
    delta in a root changes the value found by O(delta^2) only: no polishing.
    Real parts of complex roots are kept: they are points in [0, 1]
    where the caller evaluates the polynomial, which can only raise a maximum
    towards the true one, and a near-double root is never lost to a tiny
    imaginary part.
    """
    D = c.shape[-1] - 1
    out = np.full(c.shape[:-1] + (max(D, 1),), np.nan)
    scale = np.max(np.abs(c), axis=-1, keepdims=True)
    big = np.abs(c) > 1e-13 * scale
    deg = np.where(big.any(-1), D - np.argmax(big[..., ::-1], axis=-1), 0)
    for d in range(1, D + 1):
        sel = deg == d
        if not sel.any():
            continue
        cs = c[sel][:, : d + 1]
        if d == 1:
            r = (-cs[:, 0] / cs[:, 1])[:, None]
        elif d == 2:
            a, b, cc = cs[:, 2], cs[:, 1], cs[:, 0]
            disc = np.sqrt((b * b - 4 * a * cc).astype(complex))
            # Numerically stable pair (no cancellation between -b and the root).
            qv = -0.5 * (b + np.where(b >= 0, 1.0, -1.0) * disc)
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.stack([qv / a, np.where(qv != 0, cc / qv, -b / (2 * a))], axis=-1)
        elif d == 3:
            r = _cubic_roots(cs)
        elif d == 4:
            r = _quartic_roots(cs)
        else:
            r = np.linalg.eigvals(_companion(cs))
        sub = np.full((cs.shape[0], out.shape[-1]), np.nan)
        sub[:, :d] = np.clip(np.real(r), 0.0, 1.0)
        out[sel] = sub
    return out


def _piece_range(c, h):
    """(min, max) of the polynomial ``c`` (..., D+1) over local time [0, h] (...), exactly."""
    h = np.asarray(h, dtype=float)
    powers = h[..., None] ** np.arange(c.shape[-1])
    cu = c * powers  # the same polynomial in s = t / h on [0, 1]
    s = _unit_roots(_derivative(cu)[..., :-1])
    s = np.concatenate([np.zeros(s.shape[:-1] + (1,)), np.ones(s.shape[:-1] + (1,)), s], axis=-1)
    v = _horner(cu[..., None, :], s)
    return np.nanmin(v, axis=-1), np.nanmax(v, axis=-1)


def evaluate_pieces(breaks, coeffs, t, order: int = 3):
    """Batched evaluation of per-joint piecewise polynomials with few pieces.

    breaks (..., n, K+1), coeffs (..., n, K, 6), t (..., m) -> (order+1, ..., m, n).
    Pieces are picked by counting the breaks at or before t (K small).
    """
    tt = t[..., :, None, None]  # (..., m, 1, 1)
    br = breaks[..., None, :, :]  # (..., 1, n, K+1)
    K = coeffs.shape[-2]
    idx = np.clip((tt >= br[..., :-1]).sum(-1) - 1, 0, K - 1)  # (..., m, n)
    start = np.take_along_axis(np.broadcast_to(br[..., :-1], idx.shape + (K,)), idx[..., None], -1)[..., 0]
    tau = t[..., :, None] - start
    c = np.take_along_axis(np.broadcast_to(coeffs[..., None, :, :, :], idx.shape + coeffs.shape[-2:]),
                           idx[..., None, None], -2)[..., 0, :]  # (..., m, n, 6)
    out = []
    for _ in range(order + 1):
        out.append(_horner(c, tau))
        c = _derivative(c)
    return np.stack(out)


class Peaks(NamedTuple):
    """Per joint: exact max |q'|, |q''|, |q'''| and the position range over the trajectory."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    q_low: np.ndarray
    q_high: np.ndarray


def _peaks(breaks, coeffs, position: bool = True) -> Peaks:
    """Peaks of piecewise polynomials: breaks (..., K+1), coeffs (..., K, 6).

    ``position=False`` skips the position range (NaN), the costliest part.
    """
    h = np.diff(breaks, axis=-1)
    if position:
        lo, hi = _piece_range(coeffs, h)
        out = [lo.min(-1), hi.max(-1)]
    else:
        out = [np.full(coeffs.shape[:-2], np.nan)] * 2
    peaks = []
    for k in (1, 2, 3):
        lo, hi = _piece_range(_derivative(coeffs, k), h)
        peaks.append(np.maximum(-lo, hi).max(-1))
    return Peaks(*peaks, *out)


# --------------------------------------------------------------------------- trajectories
class Samples(NamedTuple):
    """Absolute position, velocity, acceleration, jerk; each (m, n)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """Per-joint piecewise polynomials on [0, duration].

    ``breaks`` (n, K+1) absolute times (first 0, last ``duration`` for every
    joint), ``coeffs`` (n, K, 6) ascending in local time ``t - breaks[k]``.
    ``knots`` are the times a sampler must include for the samples to carry
    every switch (and, for via-point trajectories, every via time).
    """

    kind: str
    breaks: np.ndarray
    coeffs: np.ndarray
    knots: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.breaks[0, -1])

    @property
    def n(self) -> int:
        return self.breaks.shape[0]

    def derivatives(self, t, order: int = 3) -> np.ndarray:
        """Derivatives 0..order at times ``t`` (m,): shape (order+1, m, n); t is clamped to [0, T]."""
        t = np.clip(np.asarray(t, dtype=float).reshape(-1), 0.0, self.duration)
        out = np.empty((order + 1, t.size, self.n))
        K = self.coeffs.shape[1]
        shared = bool(np.all(self.breaks == self.breaks[:1]))
        for j in range(self.n):  # per joint, not per sample
            if j == 0 or not shared:
                idx = np.clip(np.searchsorted(self.breaks[j], t, side="right") - 1, 0, K - 1)
                tau = t - self.breaks[j, idx]
            c = self.coeffs[j, idx]
            for k in range(order + 1):
                out[k, :, j] = _horner(c, tau)
                c = _derivative(c)
        return out

    def evaluate(self, t) -> Samples:
        return Samples(*self.derivatives(t, 3))

    def sample_times(self, dt: float) -> np.ndarray:
        """0, dt, 2 dt, ..., the duration last, with every knot added."""
        T = self.duration
        if T == 0.0:
            return np.zeros(1)
        m = int(np.ceil(T / dt - 1e-9))
        t = np.arange(m + 1, dtype=float) * dt
        t[-1] = T
        k = self.knots[(self.knots > 0) & (self.knots < T)]
        near = np.abs(t[np.clip(np.searchsorted(t, k), 0, m)] - k) <= 1e-9 * max(T, 1.0)
        near |= np.abs(t[np.clip(np.searchsorted(t, k) - 1, 0, m)] - k) <= 1e-9 * max(T, 1.0)
        return np.union1d(t, k[~near])

    def sample(self, dt: float):
        """(t, Samples) at period ``dt`` with every knot added."""
        t = self.sample_times(dt)
        return t, self.evaluate(t)

    def peaks(self) -> Peaks:
        return _peaks(self.breaks, self.coeffs)

    def end_state(self) -> State:
        d = self.derivatives([self.duration], 2)[:, 0]
        return State(d[0], d[1], d[2])

    def jerk_energy(self) -> np.ndarray:
        """Integral of jerk^2 per joint, exactly (polynomial integration)."""
        j = _derivative(self.coeffs, 3)[..., :3]  # jerk of a quintic is a quadratic
        sq = np.zeros(j.shape[:-1] + (5,))
        for a in range(3):
            for b in range(3):
                sq[..., a + b] += j[..., a] * j[..., b]
        h = np.diff(self.breaks, axis=-1)[..., None]
        k = np.arange(5)
        return np.sum(sq * h ** (k + 1) / (k + 1), axis=(-1, -2))


# --------------------------------------------------------------------------- min_energy
def min_energy_coefficients(x0: State, x1: State, T) -> np.ndarray:
    """Quintic through (q0, q0', q0'') at 0 and (q1, q1', q1'') at T: ascending coefficients (..., n, 6).

    ``T`` has the batch shape of the states without the joint axis (or broadcasts to it).
    """
    T = np.asarray(T, dtype=float)[..., None]
    q0, v0, a0 = (np.asarray(x, dtype=float) for x in x0)
    q1, v1, a1 = (np.asarray(x, dtype=float) for x in x1)
    d = q1 - q0
    with np.errstate(divide="ignore", invalid="ignore"):
        c3 = (20 * d - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T**2) / (2 * T**3)
        c4 = (-30 * d + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T**2) / (2 * T**4)
        c5 = (12 * d - 6 * (v1 + v0) * T + (a1 - a0) * T**2) / (2 * T**5)
    parts = np.broadcast_arrays(q0, v0, 0.5 * a0, c3, c4, c5)
    return np.stack(parts, axis=-1)


def _min_energy_pieces(x0, x1, T):
    c = min_energy_coefficients(x0, x1, T)
    T = np.broadcast_to(np.asarray(T, dtype=float)[..., None], c.shape[:-1])
    breaks = np.stack([np.zeros_like(T), T], axis=-1)
    return breaks, c[..., None, :]


# --------------------------------------------------------------------------- minmax_jerk
def _minmax_quartic(dq, dv, da):
    """Ascending coefficients of the quartic whose roots are the candidate signed jerks m.

    Normalised time (T = 1); ``dq, dv, da`` are the parts of the goal state the
    jerk must produce (goal minus free motion). With u = m on [0, t1), -m on
    [t1, t2), m on [t2, 1] and r_i = 1 - t_i, the end conditions read
    m (1 - 2 M1) = da, m (1/2 - 2 M2) = dv, m (1/6 - 2 M3) = dq with
    M1 = r1 - r2, M2 = (r1^2 - r2^2)/2, M3 = (r1^3 - r2^3)/6. Since
    24 M3 M1 = 12 M2^2 + M1^4 for any r1, r2, substituting the M's gives
    Q(m) = m^2 [(m - da)(m - 6 dq) - 3/4 (m - 2 dv)^2] - (m - da)^4 / 16 = 0.
    """
    return np.stack(
        [
            -(da**4) / 16.0,
            da**3 / 4.0,
            6 * da * dq - 3 * dv**2 - 0.375 * da**2,
            3 * dv - 0.75 * da - 6 * dq,
            np.full_like(dq, 3.0 / 16.0),
        ],
        axis=-1,
    )


def _bang_bang_moments(m, t1, t2):
    """End-state contributions (dq, dv, da) of the unit-time bang-bang jerk and their Jacobian."""
    r1, r2 = 1.0 - t1, 1.0 - t2
    M = np.stack([(r1**3 - r2**3) / 6, (r1**2 - r2**2) / 2, r1 - r2], axis=-1)
    base = np.array([1.0 / 6.0, 0.5, 1.0])
    f = m[..., None] * (base - 2 * M)
    # d/d(m, r1, r2); r_i = 1 - t_i.
    jac = np.stack(
        [base - 2 * M,
         -2 * m[..., None] * np.stack([r1**2 / 2, r1, np.ones_like(r1)], axis=-1),
         2 * m[..., None] * np.stack([r2**2 / 2, r2, np.ones_like(r2)], axis=-1)],
        axis=-1,
    )
    return f, jac


def _minmax_unit(c):
    """Optimal (m, t1, t2) for targets ``c`` = (dq, dv, da) (..., 3) in unit time."""
    scale = np.max(np.abs(c), axis=-1)
    zero = scale <= 1e-300
    s = np.where(zero, 1.0, scale)
    cn = c / s[..., None]
    roots = _quartic_roots(_minmax_quartic(cn[..., 0], cn[..., 1], cn[..., 2]), polish=2)
    m = np.real(roots)  # (..., 4) candidates
    dq, dv, da = (cn[..., k, None] for k in range(3))
    with np.errstate(divide="ignore", invalid="ignore"):
        p = (m - da) / (2 * m)  # t2 - t1
        sm = (m / 2 - dv) / (m * p)  # r1 + r2
    r1, r2 = (sm + p) / 2, (sm - p) / 2
    ok = np.isfinite(r1) & np.isfinite(r2) & (np.abs(m) > 1e-12) & (p > 1e-12)
    t1 = np.clip(1 - r1, 0, 1)
    t2 = np.clip(1 - r2, 0, 1)
    ok &= (r2 > -1e-6) & (r1 < 1 + 1e-6) & (p < 1 + 1e-6)
    # The constant-jerk candidate (t1 = t2: no middle phase) the quartic cannot express.
    base = np.array([1.0 / 6.0, 0.5, 1.0])
    m_c = cn @ base / (base @ base)
    m = np.concatenate([np.where(ok, m, 0.0), m_c[..., None]], axis=-1)
    t1 = np.concatenate([np.where(ok, t1, 0.0), np.zeros_like(m_c)[..., None]], axis=-1)
    t2 = np.concatenate([np.where(ok, t2, 1.0), np.zeros_like(m_c)[..., None]], axis=-1)
    ok = np.concatenate([ok, np.ones_like(m_c, dtype=bool)[..., None]], axis=-1)
    target = np.broadcast_to(cn[..., None, :], m.shape + (3,))
    f, _ = _bang_bang_moments(m, t1, t2)
    # Try the candidates in order of |m| (loose residual first), polishing only those still unsolved:
    # the smallest valid |m| is the optimum; a candidate valid only to rounding fails its polish.
    loose = ok & (np.max(np.abs(f - target), axis=-1) <= 1e-5)
    order = np.argsort(np.where(loose, np.abs(m), np.inf), axis=-1)
    out_m, out_t1, out_t2 = np.zeros(cn.shape[:-1]), np.zeros(cn.shape[:-1]), np.zeros(cn.shape[:-1])
    todo = ~zero
    for rank in range(m.shape[-1]):
        if not todo.any():
            break
        sel = order[todo][:, rank : rank + 1]
        mm, a1, a2 = (np.take_along_axis(x[todo], sel, -1)[:, 0] for x in (m, t1, t2))
        mm, a1, a2, res = _polish(cn[todo], mm, a1, a2)
        done = res <= 1e-9
        where = np.flatnonzero(todo)[done] if todo.ndim == 1 else tuple(ix[done] for ix in np.nonzero(todo))
        out_m[where], out_t1[where], out_t2[where] = mm[done], a1[done], a2[done]
        new_todo = todo.copy()
        new_todo[where] = False
        todo = new_todo
    if todo.any():
        raise ArithmeticError(f"minmax_jerk: no bang-bang solution met the end conditions for targets "
                              f"{c[todo][:3]} (please report)")
    return out_m * s, out_t1, out_t2


def _polish(cn, m, t1, t2):
    """Newton on the three end conditions, switch times kept in order inside [0, 1]; returns residual too."""
    for _ in range(3):
        f, jac = _bang_bang_moments(m, t1, t2)
        step, good = _solve3(jac, cn - f)
        good &= t2 - t1 > 1e-9
        step = np.where(good[..., None], step, 0.0)
        m = m + step[..., 0]
        t1 = np.clip(t1 - step[..., 1], 0, 1)
        t2 = np.maximum(np.clip(t2 - step[..., 2], 0, 1), t1)
    f, _ = _bang_bang_moments(m, t1, t2)
    return m, t1, t2, np.max(np.abs(f - cn), axis=-1)


def _solve3(A, b):
    """Batched 3x3 solve by Cramer's rule: (x, nonsingular)."""
    def det(M):
        return (M[..., 0, 0] * (M[..., 1, 1] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 1])
                - M[..., 0, 1] * (M[..., 1, 0] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 0])
                + M[..., 0, 2] * (M[..., 1, 0] * M[..., 2, 1] - M[..., 1, 1] * M[..., 2, 0]))
    d = det(A)
    good = np.abs(d) > 1e-14 * np.max(np.abs(A), axis=(-1, -2)) ** 3
    ds = np.where(good, d, 1.0)
    x = []
    for k in range(3):
        Ak = A.copy()
        Ak[..., :, k] = b
        x.append(det(Ak) / ds)
    return np.stack(x, axis=-1), good


def _companion(c):
    """Companion matrices (..., D, D) of ascending ``c`` (..., D+1) with a nonzero leading coefficient."""
    D = c.shape[-1] - 1
    comp = np.zeros(c.shape[:-1] + (D, D))
    comp[..., 1:, :-1] = np.eye(D - 1)
    comp[..., :, -1] = -c[..., :D] / c[..., D : D + 1]
    return comp


def minmax_jerk_switches(x0: State, x1: State, T):
    """Optimal bang-bang jerk from x0 to x1 in T, per joint: (jerk of the first phase, t1, t2).

    The jerk is ``m`` on [0, t1), ``-m`` on [t1, t2), ``m`` on [t2, T]; ``|m|`` is the
    minimum of max |jerk| over all controls. Shapes: states (..., n), T (...).
    """
    T = np.asarray(T, dtype=float)[..., None]
    q0, v0, a0 = (np.asarray(x, dtype=float) for x in x0)
    q1, v1, a1 = (np.asarray(x, dtype=float) for x in x1)
    # Goal minus the free motion, in normalised time s = t / T.
    dq = q1 - (q0 + v0 * T + a0 * T**2 / 2)
    dv = (v1 - (v0 + a0 * T)) * T
    da = (a1 - a0) * T**2
    c = np.stack(np.broadcast_arrays(dq, dv, da), axis=-1)
    m, t1, t2 = _minmax_unit(c)
    return m / T**3, t1 * T, t2 * T


def _bang_bang_pieces(x0, m, t1, t2, T):
    """Piecewise cubics (as quintic coefficients) of the bang-bang jerk, (..., n, 4) / (..., n, 3, 6)."""
    q, v, a = (np.broadcast_to(np.asarray(x, dtype=float), m.shape) for x in x0)
    T = np.broadcast_to(np.asarray(T, dtype=float)[..., None], m.shape)
    breaks = np.stack([np.zeros_like(T), t1, t2, T], axis=-1)
    h = np.diff(breaks, axis=-1)
    coeffs = np.zeros(m.shape + (3, DEG + 1))
    for k, u in enumerate((m, -m, m)):
        coeffs[..., k, :4] = np.stack([q, v, a / 2, u / 6], axis=-1)
        dt = h[..., k]
        q, v, a = q + v * dt + a * dt**2 / 2 + u * dt**3 / 6, v + a * dt + u * dt**2 / 2, a + u * dt
    return breaks, coeffs


def _pieces(kind, x0, x1, T):
    if kind == MIN_ENERGY:
        return _min_energy_pieces(x0, x1, T)
    if kind == MINMAX_JERK:
        m, t1, t2 = minmax_jerk_switches(x0, x1, T)
        return _bang_bang_pieces(x0, m, t1, t2, T)
    raise ValueError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")


def profile(kind: str, x0: State, x1: State, T: float) -> Trajectory:
    """The ``kind`` profile from x0 to x1 in exactly ``T`` (no limits checked; see :func:`plan`)."""
    T = float(T)
    if not np.isfinite(T) or T <= 0:
        raise ValueError(f"duration T must be positive and finite, got {T}")
    breaks, coeffs = _pieces(kind, x0, x1, T)
    return Trajectory(kind, breaks, coeffs, np.unique(breaks))


# --------------------------------------------------------------------------- limits, t_min
def _ratios(pk: Peaks, lim: Limits):
    """Per joint: worst of peak / limit - 1 over v, a, j (and position overshoot / range)."""
    r = np.stack([pk.velocity / lim.v_max, pk.acceleration / lim.a_max, pk.jerk / lim.j_max], axis=-1) - 1.0
    if lim.q_min is not None:
        span = lim.q_max - lim.q_min
        r = np.concatenate([r, ((lim.q_min - pk.q_low) / span)[..., None],
                            ((pk.q_high - lim.q_max) / span)[..., None]], axis=-1)
    return r


def _bang_bang_peaks(x0, m, t1, t2, T, position: bool) -> Peaks:
    """Exact peaks of the bang-bang profile from its cubic segments (cheaper than :func:`_peaks`)."""
    q, v, a = (np.broadcast_to(np.asarray(x, dtype=float), m.shape) for x in x0)
    T = np.broadcast_to(np.asarray(T, dtype=float)[..., None], m.shape)
    vpk, apk = np.abs(v), np.abs(a)
    qlo = qhi = q
    for u, h in ((m, t1), (-m, t2 - t1), (m, T - t2)):
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = -a / u  # acceleration zero inside the segment: a velocity extremum
        inside = (ts > 0) & (ts < h)
        vpk = np.maximum(vpk, np.where(inside, np.abs(v - a * a / (2 * u)), 0.0))
        if position:
            disc = np.sqrt(np.maximum(a * a - 2 * u * v, 0.0))
            for sgn in (1.0, -1.0):  # velocity zeros: v + a t + u t^2 / 2 = 0
                with np.errstate(divide="ignore", invalid="ignore"):
                    tz = np.where(u != 0, (-a + sgn * disc) / u, np.where(a != 0, -v / a, 0.0))
                tz = np.clip(np.where(np.isfinite(tz), tz, 0.0), 0.0, h)
                qz = q + v * tz + a * tz**2 / 2 + u * tz**3 / 6
                qlo, qhi = np.minimum(qlo, qz), np.maximum(qhi, qz)
        q, v, a = q + v * h + a * h**2 / 2 + u * h**3 / 6, v + a * h + u * h**2 / 2, a + u * h
        vpk, apk = np.maximum(vpk, np.abs(v)), np.maximum(apk, np.abs(a))
        if position:
            qlo, qhi = np.minimum(qlo, q), np.maximum(qhi, q)
    if not position:
        qlo = qhi = np.full(m.shape, np.nan)
    return Peaks(vpk, apk, np.abs(m), qlo, qhi)


def _margin(kind, x0, x1, T, lim):
    """Worst violation over joints and limits (<= LIMIT_RTOL is feasible); shape of T."""
    with np.errstate(all="ignore"):
        if kind == MINMAX_JERK:
            m, t1, t2 = minmax_jerk_switches(x0, x1, T)
            r = _ratios(_bang_bang_peaks(x0, m, t1, t2, T, lim.q_min is not None), lim)
        else:
            r = _ratios(_peaks(*_pieces(kind, x0, x1, T), position=lim.q_min is not None), lim)
    r = np.where(np.isnan(r), np.inf, r)
    return r.max(axis=(-1, -2))


def check_state(name: str, x: State, lim: Limits) -> None:
    """Refuse a boundary state outside the limits (position, velocity, acceleration)."""
    tol = 1 + LIMIT_RTOL
    for label, val, cap in (("velocity", x.qd, lim.v_max), ("acceleration", x.qdd, lim.a_max)):
        bad = np.argwhere(np.abs(val) > cap * tol)
        if bad.size:
            i = tuple(bad[0])
            raise Infeasible(f"{name} {label} of joint {i[-1] + 1} is {val[i]:.6g}, beyond its limit "
                             f"{cap[i[-1]]:.6g}: no trajectory from or to it stays within the limits")
    if lim.q_min is not None:
        bad = np.argwhere((x.q < lim.q_min) | (x.q > lim.q_max))
        if bad.size:
            i = tuple(bad[0])
            raise Infeasible(f"{name} position of joint {i[-1] + 1} is {x.q[i]:.6g} rad, outside its limits "
                             f"[{lim.q_min[i[-1]]:.6g}, {lim.q_max[i[-1]]:.6g}]")


def _time_scale(x0, x1, lim):
    """A characteristic time per motion (batch shape) to place the search grid."""
    d = np.abs(x1.q - x0.q)
    parts = [d / lim.v_max, np.sqrt(d / lim.a_max), np.cbrt(d / lim.j_max),
             (np.abs(x0.qd) + np.abs(x1.qd)) / lim.a_max, (np.abs(x0.qdd) + np.abs(x1.qdd)) / lim.j_max,
             lim.a_max / lim.j_max + 0 * d]
    return np.max(np.stack(np.broadcast_arrays(*parts)), axis=(0, -1))


def _lower_bound(x0, x1, lim):
    """Below this no trajectory at all can connect the states (per motion)."""
    parts = [np.abs(x1.q - x0.q) / lim.v_max, np.abs(x1.qd - x0.qd) / lim.a_max,
             np.abs(x1.qdd - x0.qdd) / lim.j_max]
    return np.max(np.stack(np.broadcast_arrays(*parts)), axis=(0, -1))


def t_min_batch(kind: str, x0: State, x1: State, lim: Limits, grid: int = 16, fine: int = 16,
                span: float = 1e3):
    """Smallest synchronised feasible T per motion, vectorised over a batch.

    States (B, n) (or (n,)); limits (n,) or one set per motion (B, n);
    returns (T (B,), ok (B,)). ``ok`` is False where
    no T up to ``span`` times the characteristic time is feasible (T is then NaN).
    T is exactly 0 where the goal state equals the start state. The scan runs
    in decades of ``grid`` geometric points from a lower bound upwards, only
    for the motions still without a feasible T; a dip of the worst margin
    between grid points is searched for a feasible window; the first
    feasible step is rescanned finely and its boundary found by k-section
    (16 points per round for a few motions: few, wide numpy calls; bisection
    for many).
    """
    x0 = State(*(np.atleast_2d(np.asarray(x, dtype=float)) for x in x0))
    x1 = State(*(np.atleast_2d(np.asarray(x, dtype=float)) for x in x1))
    B = np.broadcast_shapes(x0.q.shape, x1.q.shape)[0]
    x0 = State(*(np.broadcast_to(x, (B,) + x.shape[1:]) for x in x0))
    x1 = State(*(np.broadcast_to(x, (B,) + x.shape[1:]) for x in x1))
    same = np.all([np.all(a == b, axis=-1) for a, b in zip(x0, x1)], axis=0)
    rest = np.all([np.all(x == 0, axis=-1) for x in (x0.qd, x0.qdd, x1.qd, x1.qdd)], axis=0) & ~same
    tau = _time_scale(x0, x1, lim)
    lo = np.where(same, 1.0, np.maximum(_lower_bound(x0, x1, lim), 1e-3 * tau))
    top = np.where(same, 1.0, span * tau)

    n = x0.q.shape[-1]
    lim_b = Limits(*(None if x is None else np.broadcast_to(x, (B, n)) for x in lim))

    def margins(Ts, idx):  # Ts (G, len(idx)) for the motions idx -> (G, len(idx))
        xs0 = State(*(np.broadcast_to(x[idx], (Ts.shape[0], idx.size) + x.shape[1:]) for x in x0))
        xs1 = State(*(np.broadcast_to(x[idx], (Ts.shape[0], idx.size) + x.shape[1:]) for x in x1))
        return _margin(kind, xs0, xs1, Ts, Limits(*(None if x is None else x[idx] for x in lim_b)))

    a = np.full(B, np.nan)
    b = np.full(B, np.nan)
    if rest.any():
        # Rest to rest: the paper's closed form plus the jerk term (peaks scale as S/T^k, the
        # motion stays between q0 and q1, so position limits hold when the ends are inside).
        cv, ca, cj, _ = PEAK_COEFFICIENTS[kind]
        S = np.abs(x1.q[rest] - x0.q[rest])
        lr = Limits(*(None if x is None else np.broadcast_to(x, (B, x0.q.shape[-1]))[rest] for x in lim))
        Tr = np.max(np.maximum.reduce([cv * S / lr.v_max, np.sqrt(ca * S / lr.a_max), np.cbrt(cj * S / lr.j_max)]),
                    axis=-1) * (1 + 1e-15)
        a[rest] = b[rest] = Tr
    found = same | rest
    start = lo.copy()
    s = np.linspace(0.0, 1.0, grid + 1)[:, None]
    while True:
        idx = np.flatnonzero(~found & (start < top))
        if idx.size == 0:
            break
        stop_ = np.minimum(start[idx] * 10.0, top[idx])
        Tg = start[idx] * (stop_ / start[idx]) ** s
        marg = margins(Tg, idx)
        feas = marg <= LIMIT_RTOL
        hit = feas.any(axis=0)
        k = np.where(hit, np.argmax(feas, axis=0), grid + 1)
        cols = np.arange(idx.size)
        b_new = np.where(hit, Tg[np.minimum(k, grid), cols], np.nan)
        a_new = np.where(k > 0, Tg[np.clip(k - 1, 0, grid), cols], Tg[0, cols])
        # A window narrower than the grid shows as a dip of the margin: minimise it locally.
        for _ in range(2):
            g_dip, T_dip = _refine_dip(lambda T, sub: margins(T, idx[sub]), Tg, marg, k)
            better = np.isfinite(T_dip)
            b_new = np.where(better, T_dip, b_new)
            a_new = np.where(better, Tg[np.maximum(g_dip - 1, 0), cols], a_new)
            k = np.where(better, g_dip, k)
            if not better.any():
                break
        hit = np.isfinite(b_new)
        b[idx[hit]], a[idx[hit]] = b_new[hit], a_new[hit]
        found[idx[hit]] = True
        start[idx] = stop_
    ok = found & ~same
    idx = np.flatnonzero(ok & ~rest & (b > a))
    if idx.size:
        # Rescan the first feasible step finely (a narrow window may open inside it), then bisect.
        ai, bi = a[idx], b[idx]
        Tf = ai * (bi / ai) ** (np.linspace(0.0, 1.0, fine + 1)[1:, None])
        ff = margins(Tf, idx) <= LIMIT_RTOL
        kf = np.argmax(ff, axis=0)
        cols = np.arange(idx.size)
        bi = np.where(ff.any(axis=0), Tf[kf, cols], bi)
        ai = np.where(kf > 0, Tf[np.maximum(kf - 1, 0), cols], ai)
        # k-section of the boundary (a infeasible, b feasible): for a few motions 16 points per round
        # (few numpy calls), for many plain bisection (fewest evaluations).
        sections = 16 if idx.size <= 8 else 2
        for _ in range(int(np.ceil(44 / np.log2(sections)))):
            Tk = ai * (bi / ai) ** (np.arange(1, sections)[:, None] / sections)
            fk = margins(Tk, idx) <= LIMIT_RTOL
            has = fk.any(axis=0)
            kk = np.argmax(fk, axis=0)
            bi = np.where(has, Tk[kk, cols], bi)
            ai = np.where(kk > 0, Tk[np.maximum(kk - 1, 0), cols], np.where(has, ai, Tk[-1, cols]))
        b[idx] = bi
    T = np.where(ok, b, np.nan)
    idx = np.flatnonzero(ok)
    if idx.size:  # the check: exact peaks at the returned T
        ok[idx] = margins(T[idx][None, :], idx)[0] <= LIMIT_RTOL
    T = np.where(same, 0.0, np.where(ok, T, np.nan))
    return T, ok | same


def _refine_dip(margins, Tg, marg, k, depth=0.3, points=33, rounds=3):
    """First local minimum of the margin before grid index ``k`` (per column), minimised by zooming grids.

    Returns (grid index of the dip, a feasible T inside it or NaN). The dip's
    left neighbour is infeasible (it lies before the first feasible grid point).
    """
    G, B = marg.shape
    g = np.arange(G)[:, None]
    dip = np.zeros_like(marg, dtype=bool)
    dip[1:-1] = (marg[1:-1] <= marg[:-2]) & (marg[1:-1] <= marg[2:])
    dip &= (marg > LIMIT_RTOL) & (marg < depth) & (g < k[None, :])
    has = dip.any(axis=0)
    gd = np.argmax(dip, axis=0)
    out = np.full(B, np.nan)
    sub = np.flatnonzero(has)
    if sub.size == 0:
        return gd, out
    lo, hi = np.log(Tg[gd[sub] - 1, sub]), np.log(Tg[gd[sub] + 1, sub])
    best_T = np.exp(lo)
    best_f = np.full(sub.size, np.inf)
    cols = np.arange(sub.size)
    for _ in range(rounds):  # zoom on the lowest point of a dense sub-grid
        x = lo + (hi - lo) * np.linspace(0.0, 1.0, points)[:, None]
        f = margins(np.exp(x), sub)
        i = np.argmin(f, axis=0)
        take = f[i, cols] < best_f
        best_T, best_f = np.where(take, np.exp(x[i, cols]), best_T), np.minimum(best_f, f[i, cols])
        step = (hi - lo) / (points - 1)
        lo, hi = x[i, cols] - step, x[i, cols] + step
    out[sub] = np.where(best_f <= LIMIT_RTOL, best_T, np.nan)
    # a column whose dip did not reach feasibility: try its next dip (the caller loops)
    marg[gd[sub[~(best_f <= LIMIT_RTOL)]], sub[~(best_f <= LIMIT_RTOL)]] = np.inf
    return gd, out


def _explain(kind, x0, x1, lim, span):
    """Why no T works: the joint and limit that stay violated at the least-violating T."""
    tau = float(_time_scale(State(*(np.atleast_2d(x) for x in x0)), State(*(np.atleast_2d(x) for x in x1)),
                            lim)[0])
    Ts = tau * np.geomspace(1e-3, span, 400)
    xs0 = State(*(np.broadcast_to(x, (Ts.size,) + np.shape(x)) for x in x0))
    xs1 = State(*(np.broadcast_to(x, (Ts.size,) + np.shape(x)) for x in x1))
    with np.errstate(all="ignore"):
        r = _ratios(_peaks(*_pieces(kind, xs0, xs1, Ts)), lim)  # (G, n, L)
    r = np.where(np.isnan(r), np.inf, r)
    g = np.argmin(r.max(axis=(-1, -2)))
    j, lidx = np.unravel_index(np.argmax(r[g]), r[g].shape)
    name = (_LIMIT_NAMES + ("lower position", "upper position"))[lidx]
    joint_alone = r.max(axis=-1)  # (G, n)
    alone = [i + 1 for i in range(r.shape[1]) if np.any(joint_alone[:, i] <= LIMIT_RTOL)]
    why = (f"joint {j + 1} exceeds its {name} limit by {100 * r[g, j, lidx]:.3g} % at the best duration "
           f"tried ({Ts[g]:.4g} s)")
    if len(alone) == r.shape[1]:
        why += "; every joint is feasible alone, but their feasible durations do not overlap"
    return why


def t_min(kind: str, x0: State, x1: State, lim: Limits, span: float = 1e3) -> float:
    """Synchronised minimum duration of ``kind`` from x0 to x1 (one motion, states (n,)); raises Infeasible."""
    check_state("start", x0, lim)
    check_state("goal", x1, lim)
    T, ok = t_min_batch(kind, x0, x1, lim, span=span)
    if not ok[0]:
        why = _explain(kind, x0, x1, lim, span)
        if lim.q_min is not None:
            try:
                stop(x0, lim)
            except Infeasible as e:  # the usual root cause from a moving start
                why += f"; the start state itself cannot come to rest in time ({e})"
        raise Infeasible(f"no {kind} duration up to {span:g} times the motion's time scale keeps every joint "
                         f"within its limits: {why}")
    return float(T[0])


def plan(kind: str, x0: State, x1: State, lim: Limits, duration: float | None = None) -> Trajectory:
    """The ``kind`` trajectory from x0 to x1 within the limits: at T_min, or at ``duration`` if feasible."""
    check_state("start", x0, lim)
    check_state("goal", x1, lim)
    if duration is None or duration == 0:
        T = t_min(kind, x0, x1, lim)
        if T == 0.0:  # already in the goal state: a zero-length trajectory holding it
            c = np.zeros((len(x0.q), 1, DEG + 1))
            c[:, 0, :3] = np.stack([x0.q, x0.qd, np.asarray(x0.qdd) / 2], axis=-1)
            return Trajectory(kind, np.zeros((len(x0.q), 2)), c, np.zeros(1))
    else:
        T = float(duration)
        if not np.isfinite(T) or T <= 0:
            raise ValueError(f"duration must be positive and finite (or 0/None for T_min), got {duration}")
    traj = profile(kind, x0, x1, T)
    r = _ratios(traj.peaks(), lim)
    if np.max(r) > LIMIT_RTOL:
        j, lidx = np.unravel_index(np.argmax(r), r.shape)
        name = (_LIMIT_NAMES + ("lower position", "upper position"))[lidx]
        raise Infeasible(f"{kind} in {T:.6g} s exceeds joint {j + 1}'s {name} limit by {100 * r[j, lidx]:.3g} %; "
                         "choose another duration (0 = the shortest feasible)")
    return traj


# --------------------------------------------------------------------------- stop
def stop(x0: State, lim: Limits) -> Trajectory:
    """The shortest stop to rest from (q, q', q'') under the v/a/j limits, per joint.

    Each joint brakes time-optimally (jerk -J until the braking acceleration,
    held at most at -a_max, then +J back to zero acceleration exactly as the
    velocity reaches zero), so the acceleration stays continuous; joints that
    stop early hold still until the last one stops. Refused when the start
    is beyond the limits, when the brake would pass the velocity limit (the
    acceleration already pushes past it) or a position limit.
    """
    q, v, a = (np.asarray(x, dtype=float).reshape(-1) for x in x0)
    check_state("stop start", State(q, v, a), Limits(lim.v_max, lim.a_max, lim.j_max))
    J, A = lim.j_max, lim.a_max
    # Brake downwards (d = -1) when ramping the acceleration to zero at once would leave v > 0.
    v_r = v + a * np.abs(a) / (2 * J)
    d = np.where(v_r > 0, -1.0, 1.0)
    vv, aa = -d * v, -d * a  # mirror so the brake is always downwards
    ap = np.sqrt(np.maximum((2 * J * vv + aa**2) / 2, 0.0))
    sat = ap > A
    ap = np.minimum(ap, A)
    t1 = np.maximum((aa + ap) / J, 0.0)
    t3 = ap / J
    t2 = np.where(sat, np.maximum((vv + (aa**2 - 2 * A**2) / (2 * J)) / A, 0.0), 0.0)
    # Velocity peak while a positive acceleration is ramped down.
    v_peak = np.where(aa > 0, vv + aa**2 / (2 * J), vv)
    bad = np.flatnonzero(np.abs(v_peak) > lim.v_max * (1 + LIMIT_RTOL))
    if bad.size:
        i = bad[0]
        raise Infeasible(f"joint {i + 1} cannot stop within its velocity limit {lim.v_max[i]:.6g}: its "
                         f"acceleration {a[i]:.6g} carries the velocity to {abs(v_peak[i]):.6g} before any "
                         "brake under the jerk limit can turn it")
    T = t1 + t2 + t3
    Tall = float(T.max())
    n = q.size
    breaks = np.stack([np.zeros(n), t1, t1 + t2, T, np.full(n, Tall)], axis=-1)
    coeffs = np.zeros((n, 4, DEG + 1))
    qq, vq, aq = q, v, a
    jerks = (d * J, np.zeros(n), -d * J, np.zeros(n))
    durations = (t1, t2, t3, Tall - T)
    for k, (u, h) in enumerate(zip(jerks, durations)):
        if k == 3:  # at rest: hold the position
            vq = np.zeros(n)
            aq = np.zeros(n)
        coeffs[:, k, :4] = np.stack([qq, vq, aq / 2, u / 6], axis=-1)
        qq, vq, aq = qq + vq * h + aq * h**2 / 2 + u * h**3 / 6, vq + aq * h + u * h**2 / 2, aq + u * h
    traj = Trajectory("stop", breaks, coeffs, np.unique(breaks))
    if lim.q_min is not None:
        lo, hi = _piece_range(coeffs, np.diff(breaks, axis=-1))  # position only: the brake is within v/a/j
        lo, hi = lo.min(-1), hi.max(-1)
        out = np.flatnonzero((lo < lim.q_min) | (hi > lim.q_max))
        if out.size:
            i = out[0]
            raise Infeasible(f"joint {i + 1} cannot stop inside its position limits [{lim.q_min[i]:.6g}, "
                             f"{lim.q_max[i]:.6g}]: the shortest stop reaches [{lo[i]:.6g}, {hi[i]:.6g}]")
    return traj
