"""Plans as trajectory objects: what defines a motion, and its values at any time.

A trajectory keeps what defines it (kind, start, displacement or geometric
path, duration) and answers ``at_time(t)`` (q, q', q'', q''' at any times,
vectorised over times and joints, in bounded chunks), ``peaks()`` and
``jerk_energy()`` (the integral of jerk^2 per joint).

- :class:`ProfileTrajectory`: the joint-space profiles (``minmax_jerk``,
  ``min_energy``); peaks and the jerk integral in closed form
  (``alpha^2 T`` with ``alpha = 32 S / T^3`` for ``minmax_jerk``,
  ``720 S^2 / T^5`` for ``min_energy``).
- :class:`PathTrajectory`: a geometric path ``g(s)`` (``path.CartesianPath``
  or any object with its protocol) driven by a time law ``sigma(t)``. The two
  are separate: the path never sees time and the law never sees joints;
  :func:`chain_rule` joins them, in this one place.

Time laws (``sigma`` from 0 to 1 over ``[0, T]``): :class:`TriangularLaw`
(the bang-bang jerk profile of Section 3 with S = 1: the triangular path
acceleration of ``cartesian_triangular``) and :class:`ConstantVelocityLaw`
(``cartesian_constant_velocity``). A law has ``T``, ``__call__(t)`` (the
sampled values the plan carries), ``smooth(t)`` (the continuous part, values
right of a jump at a jump), ``time_of(sigma)``, ``kinks`` (times where
``sigma'''`` jumps, as fractions of T) and ``acceleration_bounded`` (False if
its acceleration is an impulse, so only velocity limits can bind). Another
law with these members can drive the same path: :class:`KnotLaw` is the
Section 5 solver's sigma(t). :class:`PiecewiseTrajectory` puts the per-joint
piecewise polynomials of ``boundary`` / ``vias`` (moving starts, via points)
behind the same interface.
"""
from __future__ import annotations

import numpy as np

from . import profiles
from .profiles import Peaks, Samples

# Times per batch in at_time (bounds the temporaries for any number of samples).
CHUNK = 4096
# Hermite steps of each peak in path_unit_peaks (then one parabolic step on exact values).
REFINE_STEPS = 1


def chain_rule(g, g1, g2, g3, sd, sdd, sddd):
    """Joint derivatives from the path's ``g^(k)(s)`` ``(N, n)`` and the law's ``s^(k)(t)`` ``(N,)``:
    ``q' = g' s'``, ``q'' = g' s'' + g'' s'^2``, ``q''' = g' s''' + 3 g'' s' s'' + g''' s'^3``."""
    sd, sdd, sddd = (np.asarray(x, dtype=float)[:, None] for x in (sd, sdd, sddd))
    return g1 * sd, g2 * sd**2 + g1 * sdd, g3 * sd**3 + 3 * g2 * sd * sdd + g1 * sddd


# ---------------------------------------------------------------------------------------- time laws
def _check_T(T):
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"duration T must be a positive number, got {T}")
    return float(T)


class TriangularLaw:
    """``sigma = profiles.minmax_jerk(1, T, t)``: rest to rest, jerk +-32/T^3, switches at T/4, 3T/4."""

    kinks = (0.25, 0.75)
    acceleration_bounded = True

    def __init__(self, T):
        self.T = _check_T(T)

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        s = profiles.minmax_jerk(np.ones(1), self.T, t)
        # Exact ends (phase III's polynomial gives 1 - 1e-15 at t = T).
        sigma = np.where(t >= self.T, 1.0, np.where(t <= 0, 0.0, np.clip(s.q[:, 0], 0.0, 1.0)))
        return sigma, s.qd[:, 0], s.qdd[:, 0], s.qddd[:, 0]

    smooth = __call__

    def time_of(self, sigma):
        """The time at which ``sigma`` (in [0, 1]) is reached."""
        sigma = np.clip(np.asarray(sigma, dtype=float), 0.0, 1.0)
        lo = np.minimum(sigma, 1.0 - sigma)  # by symmetry sigma(T - t) = 1 - sigma(t)
        # Phase I: sigma = 16/3 u^3 up to 1/12 (u = t/T); phase II (u in [1/4, 1/2]) by Newton,
        # where sigma' >= 1 (u = 1/4) so it converges in a few steps.
        u = np.cbrt(3.0 * lo / 16.0)
        two = lo > 1.0 / 12.0
        if two.any():
            x, v = 0.25 + (lo[two] - 1.0 / 12.0) * 0.5, lo[two]
            for _ in range(8):
                f = -16.0 / 3.0 * x**3 + 8.0 * x**2 - 2.0 * x + 1.0 / 6.0 - v
                x = np.clip(x - f / (-16.0 * x**2 + 16.0 * x - 2.0), 0.25, 0.5)
            u[two] = x
        return self.T * np.where(sigma <= 0.5, u, 1.0 - u)


class ConstantVelocityLaw:
    """``sigma = clip(t / T, 0, 1)``, speed ``1 / T``; the velocity steps at both ends.

    ``__call__(t)``: ``sigma' = 1 / T`` for 0 < t < T and 0 at and outside the
    ends (the samples at t = 0 and t = T are at rest). The acceleration and
    jerk are Dirac impulses; on the sample grid they are the backward
    differences over one sample interval: ``sigma''`` is ``+1 / (T dt)`` at
    the first sample after 0 and ``-1 / (T dt)`` at the sample t = T (zero
    elsewhere; each has the area 1/T of the velocity step), and ``sigma'''``
    is the backward difference of that (a +/- doublet). ``t`` must then be
    strictly increasing. ``smooth(t)``: the constant-speed part alone.
    """

    kinks = ()
    acceleration_bounded = False

    def __init__(self, T):
        self.T = _check_T(T)

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if np.any(np.diff(t) <= 0):
            raise ValueError("cartesian_constant_velocity needs strictly increasing sample times t")
        sigma = np.clip(t / self.T, 0.0, 1.0)
        sd = np.where((t > 0) & (t < self.T), 1.0 / self.T, 0.0)
        sdd = _backward_difference(sd, t)
        return sigma, sd, sdd, _backward_difference(sdd, t)

    def smooth(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        z = np.zeros_like(t)
        return np.clip(t / self.T, 0.0, 1.0), np.full_like(t, 1.0 / self.T), z, z.copy()

    def time_of(self, sigma):
        return self.T * np.clip(np.asarray(sigma, dtype=float), 0.0, 1.0)


class KnotLaw:
    """A time law given by a solver on knots: ``source.path_parameter(t)`` (sigma and its
    derivatives, a piecewise cubic with constant jerk between ``source.knots``, e.g. a
    ``section5.Section5Trajectory``), time-scaled to ``T`` (default the source's duration).

    The knots are its kinks (the jerk of sigma jumps there); ``time_of`` inverts the
    monotone sigma by interpolation on ``TIME_OF_POINTS`` points per interval (it only
    places the peak search, whose values are then evaluated exactly).
    """

    acceleration_bounded = True
    TIME_OF_POINTS = 16

    def __init__(self, source, T=None):
        self.source = source
        self.T = _check_T(source.duration if T is None else T)
        self._r = source.duration / self.T  # source time per time of this law
        knots = np.asarray(source.knots, dtype=float)
        self.kinks = tuple(knots[1:-1] / source.duration)
        self._grid = None

    def at_duration(self, T):
        return KnotLaw(self.source, T)

    def __call__(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        r = self._r
        s, v, a, u = self.source.path_parameter(np.clip(t, 0.0, self.T) * r)
        # Exact ends (the cubic's rounding), then derivatives in this law's time.
        sigma = np.where(t >= self.T, 1.0, np.where(t <= 0, 0.0, np.clip(s, 0.0, 1.0)))
        return sigma, v * r, a * r**2, u * r**3

    smooth = __call__

    def time_of(self, sigma):
        if self._grid is None:
            m = self.TIME_OF_POINTS * (len(self.kinks) + 1)
            tt = np.union1d(np.linspace(0.0, self.T, m + 1), np.asarray(self.kinks) * self.T)
            ss = np.maximum.accumulate(self(tt)[0])
            self._grid = (ss, tt)
        ss, tt = self._grid
        return np.interp(np.clip(np.asarray(sigma, dtype=float), 0.0, 1.0), ss, tt)


def _backward_difference(x, t):
    # Rest before the first sample, then (x_k - x_{k-1}) / (t_k - t_{k-1}).
    out = np.zeros_like(x)
    out[1:] = np.diff(x) / np.diff(t)
    return out


# ---------------------------------------------------------------------------------------- trajectories
def _times(t):
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError("times t must be a finite 1-D array")
    return t


class ProfileTrajectory:
    """A joint-space profile: ``q_start + profiles.evaluate(kind, S, T, t)``; ``T = 0`` is rest."""

    def __init__(self, kind, q_start, S, T):
        if kind not in profiles.JOINT_KINDS:
            raise ValueError(f"unknown joint profile {kind!r}; known: {', '.join(profiles.JOINT_KINDS)}")
        self.kind, self.T = kind, float(T)
        self.q_start = np.asarray(q_start, dtype=float).copy()
        self.S = np.asarray(S, dtype=float).copy()
        self.n = self.q_start.size

    def at_time(self, t) -> Samples:
        t = _times(t)
        out = [np.empty((t.size, self.n)) for _ in range(4)]
        for a in range(0, t.size, CHUNK):
            if self.T > 0:
                r = profiles.evaluate(self.kind, self.S, self.T, t[a:a + CHUNK])
                vals = (self.q_start + r.q, r.qd, r.qdd, r.qddd)
            else:
                vals = (self.q_start, 0.0, 0.0, 0.0)
            for o, v in zip(out, vals):
                o[a:a + CHUNK] = v
        return Samples(*out)

    def peaks(self) -> Peaks:
        if self.T == 0:
            z = np.zeros(self.n)
            return Peaks(z, z.copy(), z.copy(), z.copy())
        return profiles.peaks(self.kind, self.S, self.T)

    def jerk_energy(self) -> np.ndarray:
        """Integral of jerk^2 over [0, T] per joint, in closed form."""
        return self.peaks().jerk_energy


class RestTrajectory:
    """No motion (the start is the goal): ``q`` held, every derivative zero, ``T = 0``."""

    def __init__(self, kind, q):
        self.kind, self.T = kind, 0.0
        self.q_start = np.asarray(q, dtype=float).copy()
        self.n = self.q_start.size

    def at_time(self, t) -> Samples:
        t = _times(t)
        z = np.zeros((t.size, self.n))
        return Samples(np.broadcast_to(self.q_start, z.shape).copy(), z, z.copy(), z.copy())

    def peaks(self, jerk_energy=True) -> Peaks:
        z = np.zeros(self.n)
        return Peaks(z, z.copy(), z.copy(), z.copy())

    def jerk_energy(self) -> np.ndarray:
        return np.zeros(self.n)


class PiecewiseTrajectory:
    """A per-joint piecewise polynomial (``boundary.Trajectory``: moving boundary states,
    via-point splines) behind the same interface; ``knots`` are its switch and via times."""

    def __init__(self, kind, poly):
        self.kind, self.poly, self.T = kind, poly, float(poly.duration)
        self.knots = np.asarray(poly.knots, dtype=float)
        self.q_start = poly.derivatives([0.0], 0)[0, 0].copy()
        self.n = poly.n

    def at_time(self, t) -> Samples:
        t = _times(t)
        out = [np.empty((t.size, self.n)) for _ in range(4)]
        for a in range(0, t.size, CHUNK):
            d = self.poly.derivatives(t[a:a + CHUNK], 3)
            for o, v in zip(out, d):
                o[a:a + CHUNK] = v
        return Samples(*out)

    def peaks(self) -> Peaks:
        """Exact peaks (roots of the pieces' derivatives) and the exact jerk integral."""
        pk = self.poly.peaks()
        return Peaks(pk.velocity, pk.acceleration, pk.jerk, self.poly.jerk_energy())

    def jerk_energy(self) -> np.ndarray:
        return self.poly.jerk_energy()


class PathTrajectory:
    """A geometric path ``path(s, order)`` driven by a time law ``law``.

    ``unit_peaks`` (from :func:`path_unit_peaks` with the law at T = 1; computed
    on first use if not given) give the peaks at any T by exact time scaling
    (velocity / T, acceleration / T^2, jerk / T^3): the law is fixed in t / T.
    """

    def __init__(self, kind, path, law, unit_peaks: Peaks | None = None):
        self.kind, self.path, self.law, self.T = kind, path, law, law.T
        self.q_start = np.asarray(path.q_start, dtype=float).copy()
        self.n = path.dof
        self._unit = unit_peaks
        self._energy = {}  # points -> integral

    def at_time(self, t) -> Samples:
        """Samples at ``t``; for a law with impulses (constant velocity) they are spread over the
        intervals of ``t`` itself (see the law), so pass the whole increasing sample grid at once."""
        t = _times(t)
        sigma, sd, sdd, sddd = self.law(t)
        out = [np.empty((t.size, self.n)) for _ in range(4)]
        for a in range(0, t.size, CHUNK):
            b = slice(a, a + CHUNK)
            g = self.path.derivatives(sigma[b], 3)
            out[0][b] = g[0]
            out[1][b], out[2][b], out[3][b] = chain_rule(g[0], g[1], g[2], g[3], sd[b], sdd[b], sddd[b])
        return Samples(*out)

    def peaks(self, jerk_energy=True) -> Peaks:
        """Peak |q'|, |q''|, |q'''| per joint over [0, T] (the law's continuous part: no impulses),
        and the jerk integral (NaN with ``jerk_energy=False``, which skips its evaluation)."""
        if self._unit is None:
            unit = self.law.at_duration(1.0) if hasattr(self.law, "at_duration") else type(self.law)(1.0)
            self._unit = path_unit_peaks(self.path, unit)
        u, T = self._unit, self.T
        energy = self.jerk_energy() if jerk_energy else np.full(self.n, np.nan)
        return Peaks(u.velocity / T, u.acceleration / T**2, u.jerk / T**3, energy)

    def jerk_energy(self, points=2000) -> np.ndarray:
        """Integral of jerk^2 over [0, T] per joint, numerically: composite Simpson on each
        smooth piece of the law (between its kinks) with ``points`` intervals in all.
        A law with impulses has no finite integral: ``inf`` where the path moves the joint."""
        if not self.law.acceleration_bounded:
            moves = np.abs(self.path.grid[1]).max(0) > 0
            return np.where(moves, np.inf, 0.0)
        if points not in self._energy:
            edges = np.concatenate([[0.0], self.law.kinks, [1.0]]) * self.T
            total = np.zeros(self.n)
            for lo, hi in zip(edges[:-1], edges[1:]):
                m = 2 * max(1, int(round(points * (hi - lo) / self.T / 2)))
                t = np.linspace(lo, hi, m + 1)
                # Inside the piece: right of a kink at its start, left of one at its end.
                t_in = t.copy()
                t_in[-1] = np.nextafter(hi, lo)
                j = self.at_time(t_in).qddd ** 2
                w = np.ones(m + 1)
                w[1:-1:2], w[2:-1:2] = 4.0, 2.0
                total += (hi - lo) / (3 * m) * (w @ j)
            self._energy[points] = total
        return self._energy[points]


def path_unit_peaks(path, law) -> Peaks:
    """Peaks of |q'|, |q''|, |q'''| per joint of ``path`` driven by ``law`` (its T; usually 1).

    Coarse maxima from the derivatives cached on the path's check grid (timed
    by ``law.time_of``), then for velocity and (if the law bounds it)
    acceleration each joint's peak is refined between its grid neighbours:
    ``REFINE_STEPS`` safeguarded Hermite steps (the quantity and its time
    derivative at a bracket's ends give a cubic whose maximum is then
    evaluated exactly on the path), then one parabolic step through exact
    values alone. The law's kinks are grid points and brackets never straddle
    one. The results are values of the trajectory at some time (the grid's, at
    a kink or an end), so they never exceed the true maxima and converge to
    them. The jerk peak is the maximum on the grid (both sides of each kink).
    A law with impulsive acceleration gets ``inf`` there; ``jerk_energy`` is
    NaN (see PathTrajectory.jerk_energy).
    """
    T = law.T
    s = path.s_grid
    t = law.time_of(s)
    for k in law.kinks:  # the kinks are grid points (sigma(T/4) = 1/12 = 100/1200): snap them exactly
        j = int(np.argmin(np.abs(t - k * T)))
        if abs(t[j] - k * T) < 1e-9 * T:
            t[j] = k * T
    g = path.grid
    _, sd, sdd, sddd = law.smooth(t)
    qd, qdd, qddd = chain_rule(g[0], g[1], g[2], g[3], sd, sdd, sddd)
    _, sd_, sdd_, sddd_ = law.smooth(np.nextafter(t, -np.inf))  # left of each kink
    qddd_left = chain_rule(g[0], g[1], g[2], g[3], sd_, sdd_, sddd_)[2]
    jerk = np.maximum(np.abs(qddd).max(0), np.abs(qddd_left).max(0))

    def evaluate(tc):  # exact q', q'', q''' at times tc (C,), stacked (3, C, n)
        sigma, a, b, c = law.smooth(tc)
        G = path.derivatives(sigma, 3)
        return np.stack(chain_rule(G[0], G[1], G[2], G[3], a, b, c))

    n = path.dof
    orders = (1, 2) if law.acceleration_bounded else (1,)
    # One candidate per (order, joint): f its order-o derivative, d = f's time derivative.
    f = np.concatenate([(qd, qdd)[o - 1] for o in orders], axis=1)
    d_right = np.concatenate([(qdd, qddd)[o - 1] for o in orders], axis=1)
    d_left = np.concatenate([(qdd, qddd_left)[o - 1] for o in orders], axis=1)
    order = np.repeat(orders, n)
    best = _refine_peaks(t, f, d_right, d_left, evaluate, order, np.tile(np.arange(n), len(orders)))
    vel = best[:n]
    acc = best[n:] if law.acceleration_bounded else np.full(n, np.inf)
    return Peaks(vel, acc, jerk, np.full(n, np.nan))


def _refine_peaks(t, f, d_right, d_left, evaluate, order, joint):
    """For each candidate c (column of f: the order-``order[c]`` derivative of joint ``joint[c]`` on
    the grid times t; d its time derivative right and left of each time), the maximum of |f| near
    its grid maximum, by safeguarded cubic Hermite steps with exact evaluations."""
    C = f.shape[1]
    cols = np.arange(C)

    def values(tc):  # f and d at tc (C,) or (2 C,) for each candidate, exact
        V = evaluate(tc)
        c = np.arange(tc.size)
        jj = np.resize(joint, tc.size)
        oo = np.resize(order, tc.size)
        return V[oo - 1, c, jj], V[oo, c, jj]

    k = np.argmax(np.abs(f), axis=0)
    sign = np.where(f[k, cols] >= 0, 1.0, -1.0)
    tk = t[k]
    # The grid's values there (the path's pieces at the grid points: an exact evaluation).
    fk, dk = sign * f[k, cols], sign * d_right[k, cols]
    best = np.abs(fk)
    # A bracket on the side where |f| still rises (none at a maximum on a kink or an end).
    right = (dk > 0) & (k < t.size - 1)
    left = ~right & (sign * d_left[k, cols] < 0) & (k > 0)
    active = right | left
    if not active.any():
        return best
    kk = np.where(right, np.minimum(k + 1, t.size - 1), np.maximum(k - 1, 0))
    of = sign * f[kk, cols]
    od = sign * np.where(right, d_left[kk, cols], d_right[kk, cols])
    a, fa, da = np.where(right, tk, t[kk]), np.where(right, fk, of), np.where(right, dk, od)
    b, fb, db = np.where(right, t[kk], tk), np.where(right, of, fk), np.where(right, od, sign * d_left[k, cols])
    t_best, width, refinable = tk.copy(), b - a, active.copy()
    for _ in range(REFINE_STEPS):
        u = _hermite_argmax(fa, da, fb, db, b - a)
        inner = active & (u > 0) & (u < 1)
        if not inner.any():
            break
        tc = np.where(inner, a + u * (b - a), tk)
        fc, dc = values(tc)
        fc, dc = fc * sign, dc * sign
        better = inner & (fc > best)
        best, t_best = np.where(better, fc, best), np.where(better, tc, t_best)
        go_right = inner & (dc > 0)
        go_left = inner & ~(dc > 0)
        a, fa, da = np.where(go_right, tc, a), np.where(go_right, fc, fa), np.where(go_right, dc, da)
        b, fb, db = np.where(go_left, tc, b), np.where(go_left, fc, fb), np.where(go_left, dc, db)
        active = inner
    # A derivative consistent with f only to a truncation error (the difference stencils the
    # PUMA's path had before its analytic derivatives) moves the Hermite maximum a little on a
    # strongly curved path: finish with one parabolic (Newton) step on values of f alone, at
    # t_best +- w (where d is exact, as now, it only confirms the maximum).
    w = 1e-2 * width
    tl, tr = np.clip(t_best - w, t[0], t[-1]), np.clip(t_best + w, t[0], t[-1])
    flr, _ = values(np.concatenate([tl, tr]))
    fl, fr = flr[:C] * sign, flr[C:] * sign
    curv = fl - 2 * best + fr
    with np.errstate(divide="ignore", invalid="ignore"):
        step = np.where(curv < 0, w * (fl - fr) / (2 * curv), 0.0)
    use = refinable & (curv < 0) & (np.abs(step) <= w) & (tr - tl > 1.5 * w)
    best = np.where(refinable, np.maximum(best, np.maximum(fl, fr)), best)
    if use.any():
        fv, _ = values(np.where(use, t_best + step, t_best))
        best = np.where(use, np.maximum(best, fv * sign), best)
    return best


def _hermite_argmax(fa, da, fb, db, h):
    """Where in [0, 1] the cubic Hermite interpolant of (f, f') at both ends is largest."""
    c1 = h * da
    c2 = 3 * (fb - fa) - 2 * h * da - h * db
    c3 = 2 * (fa - fb) + h * da + h * db
    # Critical points of fa + c1 u + c2 u^2 + c3 u^3: c1 + 2 c2 u + 3 c3 u^2 = 0.
    A, B, C = 3 * c3, 2 * c2, c1
    disc = np.sqrt(np.maximum(B * B - 4 * A * C, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = np.where(B != 0, -C / B, 0.0)
        r1 = np.where(np.abs(A) > 1e-300, (-B + disc) / (2 * A), lin)
        r2 = np.where(np.abs(A) > 1e-300, (-B - disc) / (2 * A), lin)
    cand = np.stack([np.zeros_like(fa), np.ones_like(fa), np.clip(np.nan_to_num(r1), 0, 1),
                     np.clip(np.nan_to_num(r2), 0, 1)])
    p = fa + c1 * cand + c2 * cand**2 + c3 * cand**3
    return np.take_along_axis(cand, np.argmax(p, axis=0)[None], 0)[0]


def neighbour_zoom(t, k, points):
    """``points`` times between the neighbours of each sample ``t[k]`` (k any int array), one
    sorted array: where a peak found on the samples t is looked for exactly."""
    k = np.asarray(k)
    lo, hi = t[np.maximum(k - 1, 0)], t[np.minimum(k + 1, t.size - 1)]
    return np.sort((lo[..., None] + (hi - lo)[..., None] * np.linspace(0.0, 1.0, points)).ravel())
