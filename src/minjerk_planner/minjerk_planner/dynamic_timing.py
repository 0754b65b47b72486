"""Exact minimum duration of a fixed-shape profile under velocity, acceleration,
jerk and torque limits (issue 11, section 2).

A rest-to-rest profile of fixed shape is time-scaled by its duration T: with
s = t / T and x = 1 / T, every quantity at a given s is a polynomial in x,

    q'   = V(s) x          q''  = A(s) x^2          q''' = J(s) x^3
    tau  = a(s) x^2 + b(s) x + c(s)

(``a`` the inertial and centrifugal/Coriolis part, ``b`` viscous friction,
``c`` gravity plus Coulomb friction, whose sign is the direction of motion and
does not depend on T). Each limit is therefore an inequality in x per sample
with a closed-form largest admissible x: ``v / |V|``, ``sqrt(a / |A|)``,
``cbrt(j / |J|)`` and, for ``|tau_i| <= tau_max_i``, the smallest positive root
of two quadratics. T_min = 1 / min over samples, joints and limits, and the
arg-min names the binding joint, the limit and the normalised time s where it
binds.

Two shapes are covered: joint profiles ``q = q0 + S f(s)`` (``minmax_jerk``,
``min_energy``) and a path ``q = g(sigma(s))`` with a fixed path-parameter
shape (``cartesian_triangular``: sigma is the bang-bang profile with S = 1;
``path`` follows the protocol of :mod:`minjerk_planner.section5`).

Between samples: the admissible x(s) is minimised on a coarse grid, then every
local minimum within ``REFINE_BAND`` of the best is zoomed into ``REFINE_ZOOMS``
times (``REFINE_POINTS`` points over the two neighbouring intervals each time),
so the binding point is located to ``2 / (n_samples - 1) / ((REFINE_POINTS - 1) / 2)
** REFINE_ZOOMS`` in s. A local minimum missed by the coarse grid would have to
lie more than ``REFINE_BAND`` below both of its neighbouring samples;
test_dynamic_timing checks against brute-force grids 200 times denser that
none is. A sampled minimum can only overestimate min_s x(s), so T_min is low by
the zoom's residual (about ``x'' delta^2 / 2`` for the final half-spacing delta,
far below the 1e-6 the verification allows).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import profiles
from .dynamics import TorqueModel, coulomb, rigid_and_gravity, path_coefficients

VELOCITY, ACCELERATION, JERK, EFFORT = "velocity", "acceleration", "jerk", "effort"
LIMIT_KINDS = (VELOCITY, ACCELERATION, JERK, EFFORT)
# Timing "dynamic" of the issue: the kinematic limits of (3.16) plus the torque.
DYNAMIC_LIMITS = (VELOCITY, ACCELERATION, EFFORT)

N_SAMPLES = 101
REFINE_BAND = 0.01
REFINE_POINTS = 25
REFINE_ZOOMS = 2
# The bang-bang jerk jumps at s = 1/4, 3/4: both one-sided values are sampled.
_JUMP_EPS = 1e-12


class InfeasibleAtRest(ValueError):
    """A torque limit is exceeded even at rest (gravity plus Coulomb friction): no T helps."""


@dataclass(frozen=True)
class TimingBound:
    """The minimum duration and where it comes from.

    ``joint`` index into the table's joints, ``limit`` one of LIMIT_KINDS, ``s`` the
    normalised time t / T of the binding sample; ``t_min_per_limit`` and
    ``t_min_per_joint`` the minimum for each limit kind / joint alone;
    ``peak_effort`` the largest |tau| per joint at ``t_min`` over the samples
    (coarse and zoomed; exact for the binding joint, within the coarse grid's
    resolution for the others).
    """

    t_min: float
    joint: int
    limit: str
    s: float
    t_min_per_limit: dict = field(default_factory=dict)
    t_min_per_joint: np.ndarray = None
    peak_effort: np.ndarray = None

    def describe(self, joint_names=None) -> str:
        name = joint_names[self.joint] if joint_names else f"joint {self.joint + 1}"
        return (f"T_min = {self.t_min:.6g} s, bound by the {self.limit} limit of {name} "
                f"at t/T = {self.s:.4f}")


def _check_limits(limits):
    limits = tuple(limits)
    bad = [k for k in limits if k not in LIMIT_KINDS]
    if bad or not limits:
        raise ValueError(f"unknown limit kinds {bad or limits}; known: {', '.join(LIMIT_KINDS)}")
    return limits


def _torque_x_max(a, b, c, tau_max):
    """Largest x >= 0 with |a x^2 + b x + c| <= tau_max on [0, x] (elementwise, inf if
    unbounded). ``c`` must be within the limit (checked by the caller)."""
    best = np.full(np.broadcast(a, b, c).shape, np.inf)
    for sign in (1.0, -1.0):
        A, B, C = sign * a, sign * b, sign * c - tau_max  # C < 0: feasible at x = 0
        D = B * B - 4.0 * A * C
        den = -B - np.sqrt(np.maximum(D, 0.0))
        # Smallest positive root of A x^2 + B x + C, in the cancellation-free form
        # 2C / (-B - sqrt D); none when D < 0 or den >= 0 (both roots <= 0).
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where((D >= 0) & (den < 0), 2.0 * C / den, np.inf)
        best = np.minimum(best, x)
    return best


def _power_x_max(coef, limit, power):
    with np.errstate(divide="ignore"):
        return (limit / np.abs(coef)) ** (1.0 / power)


def _x_max(terms, lim, limits, joint_names):
    """Admissible x per (sample, limit kind, joint); inf where a limit kind is not asked."""
    m, n = terms["c"].shape
    out = np.full((m, len(LIMIT_KINDS), n), np.inf)
    if VELOCITY in limits:
        out[:, 0] = _power_x_max(terms["V"], lim[VELOCITY], 1)
    if ACCELERATION in limits:
        out[:, 1] = _power_x_max(terms["A"], lim[ACCELERATION], 2)
    if JERK in limits:
        out[:, 2] = _power_x_max(terms["J"], lim[JERK], 3)
    if EFFORT in limits:
        rest = np.abs(terms["c"]) >= lim[EFFORT]
        if rest.any():
            k, j = np.argwhere(rest)[0]
            name = joint_names[j] if joint_names else f"joint {j + 1}"
            raise InfeasibleAtRest(
                f"{name} needs |tau| = {abs(terms['c'][k, j]):.4g} N m > tau_max = {lim[EFFORT][j]:.4g} N m "
                f"for gravity plus Coulomb friction alone at t/T = {terms['s'][k]:.4f}: "
                "no duration keeps it within its torque limit")
        out[:, 3] = _torque_x_max(terms["a"], terms["b"], terms["c"], lim[EFFORT])
    return out


def _minimise(evaluate, lim, limits, n_samples, joint_names, jumps=()):
    """Coarse grid plus zoom (module docstring). ``evaluate(s)`` -> terms dict at exactly s."""
    if n_samples < 5:
        raise ValueError(f"n_samples must be >= 5, got {n_samples}")
    terms = evaluate(_with_jump_sides(np.linspace(0.0, 1.0, n_samples), jumps))
    s = terms["s"]
    x = _x_max(terms, lim, limits, joint_names)  # (m, 4, n)
    xs = x.min(axis=(1, 2))
    x_best = xs.min()
    if not np.isfinite(x_best):
        raise ValueError("no limit bounds the duration (the motion is zero?)")
    # Candidates: local minima in s of each (limit, joint) x within the band of that
    # joint's best over all limits (so the per-joint minima are exact too), ends
    # included; a plateau counts once, at its right end.
    x_joint = x.min(axis=(0, 1))  # (n,)
    padded = np.concatenate([np.full((1,) + x.shape[1:], np.inf), x, np.full((1,) + x.shape[1:], np.inf)])
    local = (padded[1:-1] <= padded[:-2]) & (padded[1:-1] < padded[2:])
    near = np.isfinite(x) & (x <= x_joint * (1.0 + REFINE_BAND))
    cand, cand_lim, cand_joint = np.nonzero(local & near)
    h = 1.0 / (n_samples - 1)
    best = (x_best, s[int(np.argmin(xs))])
    per_lim_joint = x.min(axis=0)  # (4, n)
    seen = [terms]
    # Kinematic candidates zoom without the (costly) dynamics.
    for dyn in (False, True):
        pick = (cand_lim == LIMIT_KINDS.index(EFFORT)) == dyn
        if not pick.any():
            continue
        centres, w = s[cand[pick]], h
        li, jj = cand_lim[pick], cand_joint[pick]
        sub_limits = (EFFORT,) if dyn else tuple(k for k in limits if k != EFFORT)
        for _ in range(REFINE_ZOOMS):  # all candidates in one evaluation per zoom
            grid = np.clip(centres[:, None] + np.linspace(-w, w, REFINE_POINTS), 0.0, 1.0)
            tsub = evaluate(grid.ravel(), dyn)
            if dyn:
                seen.append(tsub)
            xsub = _x_max(tsub, lim, sub_limits, joint_names).reshape(grid.shape + x.shape[1:])
            own = xsub[np.arange(grid.shape[0]), :, li, jj]  # (candidates, points)
            k = np.argmin(own, axis=1)
            vals = own[np.arange(grid.shape[0]), k]
            centres = grid[np.arange(grid.shape[0]), k]
            np.minimum.at(per_lim_joint, (li, jj), vals)
            i = int(np.argmin(vals))
            if vals[i] < best[0]:
                best = (vals[i], centres[i])
            w = 2.0 * w / (REFINE_POINTS - 1)
    x_best, s_best = best
    li, j = np.unravel_index(np.argmin(per_lim_joint), per_lim_joint.shape)
    t_min = 1.0 / x_best
    y = 1.0 / t_min
    tau = np.vstack([t["a"] * y**2 + t["b"] * y + t["c"] for t in seen])
    return TimingBound(
        t_min=float(t_min), joint=int(j), limit=LIMIT_KINDS[li], s=float(s_best),
        t_min_per_limit={k: float(1.0 / per_lim_joint[LIMIT_KINDS.index(k)].min()) for k in limits},
        t_min_per_joint=1.0 / per_lim_joint.min(axis=0),
        peak_effort=np.abs(tau).max(axis=0))


def _limit_vectors(table, tm):
    return {VELOCITY: np.asarray(table.v_max, float), ACCELERATION: np.asarray(table.a_max, float),
            JERK: np.asarray(table.j_max, float), EFFORT: np.asarray(tm.tau_max, float)}


def _with_jump_sides(s, jumps):
    # Sample the left side of each jerk jump too (the profile's phases are closed on the right).
    return np.union1d(s, [j - _JUMP_EPS for j in jumps if s.min() < j <= s.max()])


_JUMPS = {profiles.MINMAX_JERK: (0.25, 0.75), profiles.MIN_ENERGY: ()}


def joint_shape(kind: str, s):
    """``(f, f', f'', f''')`` of the joint profile ``kind`` at normalised times s (S = T = 1)."""
    r = profiles.evaluate(kind, np.ones(1), 1.0, np.asarray(s, float))
    return r.q[:, 0], r.qd[:, 0], r.qdd[:, 0], r.qddd[:, 0]


def joint_t_min(kind: str, q0, qf, table, tm: TorqueModel, limits=DYNAMIC_LIMITS,
                n_samples: int = N_SAMPLES) -> TimingBound:
    """Minimum duration of the joint profile ``kind`` from ``q0`` to ``qf`` (n,) under
    ``limits`` (subset of LIMIT_KINDS; the table's v_max, a_max, j_max, the model's
    tau_max). With ``(velocity, acceleration)`` this is the paper's (3.15)/(4.8)."""
    if kind not in _JUMPS:
        raise ValueError(f"unknown joint profile {kind!r}; known: {', '.join(_JUMPS)}")
    limits = _check_limits(limits)
    q0 = np.asarray(q0, float).reshape(-1)
    S = np.asarray(qf, float).reshape(-1) - q0
    if q0.shape != (tm.n,) or not np.all(np.isfinite(S)):
        raise ValueError(f"q0 and qf must be {tm.n} finite joint angles")
    need_dyn = EFFORT in limits
    direction = np.sign(S)

    def evaluate(s, dyn=True):
        f0, f1, f2, f3 = joint_shape(kind, s)
        t = {"s": s, "V": f1[:, None] * S, "A": f2[:, None] * S, "J": f3[:, None] * S}
        if need_dyn and dyn:
            inertial, grav = rigid_and_gravity(tm, q0 + f0[:, None] * S, t["V"], t["A"])
            t.update(a=inertial, b=tm.viscous * t["V"], c=grav + coulomb(tm, direction))
        else:
            z = np.zeros((s.size, tm.n))
            t.update(a=z, b=z, c=z)
        return t

    return _minimise(evaluate, _limit_vectors(table, tm), limits, n_samples, tm.joint_names, _JUMPS[kind])


def triangular_shape(s):
    """The path-parameter shape of ``cartesian_triangular``: bang-bang jerk with S = T = 1."""
    return joint_shape(profiles.MINMAX_JERK, s)


def path_t_min(path, table, tm: TorqueModel | None, shape=triangular_shape, jumps=(0.25, 0.75),
               limits=LIMIT_KINDS, n_samples: int = N_SAMPLES) -> TimingBound:
    """Minimum duration of ``q = g(sigma(t / T))`` with the fixed path-parameter ``shape``
    (callable s -> (sigma, sigma', sigma'', sigma''') at T = 1; jerk jumps at ``jumps``)
    on ``path`` (``path(s, order)``, section5's protocol) under ``limits``.

    Chain rule: V = g' sigma', A = g' sigma'' + g'' sigma'^2,
    J = g' sigma''' + 3 g'' sigma' sigma'' + g''' sigma'^3, and the torque's
    a = m sigma'' + c sigma'^2, b = d sigma', c = e (path form, dynamics.path_coefficients).
    """
    limits = _check_limits(limits)
    if EFFORT in limits and tm is None:
        raise ValueError("the effort limit needs a torque model (tm)")

    def evaluate(s, dyn=True):
        sg, s1, s2, s3 = (np.asarray(v, float)[:, None] for v in shape(s))
        sig = sg[:, 0]
        g0, g1, g2, g3 = (path(sig, k) for k in range(4))
        t = {"s": s, "V": g1 * s1, "A": g1 * s2 + g2 * s1**2,
             "J": g1 * s3 + 3 * g2 * s1 * s2 + g3 * s1**3}
        if EFFORT in limits and dyn:
            mm, cc, dd, ee = path_coefficients(tm, g0, g1, g2)
            t.update(a=mm * s2 + cc * s1**2, b=dd * s1, c=ee)
        else:
            z = np.zeros_like(g1)
            t.update(a=z, b=z, c=z)
        return t

    return _minimise(evaluate, _limit_vectors(table, tm if tm is not None else _NoTorque(table)),
                     limits, n_samples, tuple(table.joint_names), jumps)


class _NoTorque:
    def __init__(self, table):
        self.tau_max = np.asarray(table.tau_max, float)
