"""The paper's Section 5, solved: minimum-jerk timing along a fixed path under
joint position, velocity, acceleration, jerk and torque limits.

The path is fixed, ``q = g(sigma)``, sigma in [0, 1]; the free function is the
path parameter sigma(t), rest to rest (sigma' = sigma'' = 0 at both ends) and
monotone (sigma' >= 0). By the chain rule

    q'   = g' s'
    q''  = g' s'' + g'' s'^2
    q''' = g' s''' + 3 g'' s' s'' + g''' s'^3
    tau  = m(s) s'' + c(s) s'^2 + d(s) s' + e(s)        (dynamics.path_coefficients)

Two kinds (the paper's 5.1 and 5.2):

- ``cartesian_minmax_jerk``: minimise max_t sum_i |q_i'''(t)|;
- ``cartesian_min_energy``: minimise integral q'''^T R q''' dt, R diagonal (default I).

Direct transcription on a fixed sigma grid (as TOPP-RA grids the path; here the
time law between the grid points is free): N intervals between fixed path
points 0 = sigma_0 < sigma_1 < ... < sigma_N = 1, each with its own duration
h_k (a variable) and a constant jerk s''' on it, so sigma(t) is a piecewise
cubic, integrated exactly, and T = sum h_k. The path functions g', g'', g'''
and the torque coefficients m, c, d, e are then numbers at the knots (NLP
parameters evaluated on the true path), not functions of a decision variable:
every row is a low-order polynomial in (s', s'', s''', h), and the NLP's
derivatives cost next to nothing (a time grid put sigma in the NLP, and the
path functions with it: their Hessian was most of each IPOPT iteration). The
grid is the triangular profile's sigma at N equal times: that profile, the
cold start, is exactly representable when N is a multiple of 4 (its jerk
switches at T/4 and 3T/4), and the grid is dense where the motion is slow
(sigma ~ t^3 at the ends). Limits are imposed at the knots, the jerk from the
left and from the right of each (s''' jumps there); the energy is the
trapezoid of each interval's two end jerks; minmax's |jerk| enters as
w+ + w- with jerk = w+ - w-. Coulomb friction enters with the exact sign of g'
at each knot. Duration 0 = the minimum time under all these limits (minimise
sum h_k); at T_min the feasible set shrinks to one trajectory, which is
returned.

One NLP per structure (kind, N, number of joints, torque model or not,
warm-start options) serves every path: it is built once per process
(``shared_solver``; ``prebuild`` does it ahead of the first request) and a new
path costs its functions at N + 1 points.

Every returned trajectory is resampled on a fine grid with the true path and
checked: limits within ``LIMIT_RTOL`` relative, sigma monotone, rest at both
ends. A limit overshoot between the knots tightens that limit in the NLP by the
overshoot and re-solves (warm) up to ``MAX_BACKOFFS`` times; a trajectory that
still fails is an error, never returned.

Path protocol (the planner's path object implements it): ``path(s, order)`` ->
ndarray (N, n_joints) for s an ndarray (N,) in [0, 1] and order 0..3 (g and its
derivatives with respect to s). ``path.CartesianPath`` (the Section 6 line, the
planner's path object) implements it; :class:`JointLinePath` (a straight line in
joint space, whose answers are known in closed form) is for tests.
"""
from __future__ import annotations

import threading
import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import dynamic_timing
from .cartesian import CARTESIAN_MIN_ENERGY, CARTESIAN_MINMAX_JERK, SECTION5_KINDS  # noqa: F401
from .dynamics import TorqueModel, inverse_dynamics, path_coefficients
from .path import CartesianPath
from .timing import DurationTooShort
from .trajectory import neighbour_zoom

N_INTERVALS = 48        # the planner's default (planning.SECTION5_INTERVALS)
LIMIT_RTOL = 1e-6       # verification tolerance on every limit, relative
VERIFY_PER_INTERVAL = 16
ZOOM_WITHIN = 1e-3      # peaks within this share of their limit are zoomed into ...
ZOOM_POINTS = 17        # ... on this many points between the neighbours of their sample
MAX_BACKOFFS = 6
# A solve (minimum_time or solve) tries no further IPOPT run once this much wall time is spent
# (each run is also bounded by IPOPT_OPTIONS' max_wall_time): a bounded cost per request.
REQUEST_WALL_LIMIT = 15.0
BACKOFF_GAIN = 1.1      # a violated limit is tightened by this multiple of its overshoot
# NLP kinds with jerk rows at the inner points too: minmax's |jerk| rows sample its objective,
# whose peak can lie inside an interval (without them its cost came out 1.4 % worse at N = 32).
JERK_INNER_KINDS = (CARTESIAN_MINMAX_JERK,)
H_MIN = 1e-9            # s, the shortest interval the NLP may choose (h > 0 keeps sigma monotone)
# Kinds whose back-off re-solves start from the previous primal only (IPOPT's default barrier):
# with its multipliers and mu near 0, minmax stalled for thousands of iterations.
BACKOFF_COLD_KINDS = (CARTESIAN_MINMAX_JERK,)
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.max_iter": 3000, "ipopt.max_wall_time": 5.0,
                 "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
                 "ipopt.constr_viol_tol": 1e-10, "expand": True,
                 # No multipliers of the parameters (the path's functions): nobody uses them.
                 "calc_lam_p": False,
                 # MUMPS's scalings and IPOPT's always-one refinement step buy nothing on these
                 # well-scaled KKT systems but time (measured: the same iterates, ~15 % faster).
                 "ipopt.mumps_permuting_scaling": 0, "ipopt.mumps_scaling": 0,
                 "ipopt.min_refinement_steps": 0}
# Per NLP kind: minimum time's objective T is O(1) against thousands of barrier terms;
# scaled up (x 1000), the central path at IPOPT's first barrier parameters lies nearer the
# optimum; its barrier parameter adaptive (from the triangular start on the Section 6 line,
# N = 48: 26 -> 23 iterations with the back-off re-solve; x 300 and LOQO's oracle were as
# fast there but called a joint line infeasible). The fixed-T kinds start from the triangular
# profile, which is feasible: a smaller first barrier parameter than IPOPT's 0.1 (minmax
# 23 -> 22, energy 12 -> 9 at N = 64).
IPOPT_KIND = {"min_time": {"ipopt.obj_scaling_factor": 1000.0, "ipopt.mu_strategy": "adaptive"},
              CARTESIAN_MINMAX_JERK: {"ipopt.mu_init": 0.01}, CARTESIAN_MIN_ENERGY: {"ipopt.mu_init": 0.01}}
# The last try when a solve fails from the triangular profile: IPOPT's monotone barrier
# (slower, but it solved every line of the sweeps in bench/README.md).
IPOPT_FALLBACK = {"min_time": {"ipopt.obj_scaling_factor": 100.0}}
# A warm start from a neighbouring solution (primal and multipliers): start near the
# central path instead of IPOPT's default mu = 0.1.
IPOPT_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
              "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
              "ipopt.warm_start_slack_bound_push": 1e-8}
# minmax, from the triangular profile: w+- start this share of j_max above max(+-jerk, 0)
# (at most half the way to j_max).
W_MARGIN = 0.1
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class SolverError(RuntimeError):
    """IPOPT did not solve the problem; the message carries its status."""


# ---------------------------------------------------------------- paths


class JointLinePath:
    """A straight line in joint space, ``g(s) = q0 + s (qf - q0)``: g' constant, g'' = g''' = 0."""

    def __init__(self, q0, qf):
        self.q0 = np.asarray(q0, float).reshape(-1)
        self.S = np.asarray(qf, float).reshape(-1) - self.q0

    def __call__(self, s, order):
        s = np.asarray(s, float).reshape(-1, 1)
        if order == 0:
            return self.q0 + s * self.S
        if order == 1:
            return np.broadcast_to(self.S, (s.shape[0], self.S.size)).copy()
        return np.zeros((s.shape[0], self.S.size))


# The Section 6 line (tool point on the segment, orientation by slerp, closed-form IK in
# one configuration) is the planner's own geometric path; the name is kept for callers.
CartesianLinePath = CartesianPath


# ---------------------------------------------------------------- trajectory


@dataclass
class Section5Trajectory:
    """sigma(t): piecewise cubic on the knots ``knots`` (N + 1,) (times, not equally
    spaced), states ``sigma, sigma_d, sigma_dd`` at the knots and the constant ``jerk``
    (N,) per interval."""

    kind: str
    duration: float
    knots: np.ndarray
    sigma: np.ndarray
    sigma_d: np.ndarray
    sigma_dd: np.ndarray
    jerk: np.ndarray
    cost: float = float("nan")            # the kind's cost, on the fine resampling
    t_min: float | None = None            # the minimum feasible T, when computed
    status: str = ""                      # IPOPT's return status
    iterations: int = 0
    solve_time: float = 0.0               # s of wall time in IPOPT (all rounds)
    backoffs: int = 0
    peak_ratio: dict = field(default_factory=dict)   # limit kind -> max_t |x_i| / limit_i (n,)
    ipopt: dict = field(default_factory=dict, repr=False)  # x, lam_x, lam_g of the last solve (warm starts)
    fine: tuple | None = field(default=None, repr=False)  # (path, t, q''') of the verification, for the cost

    def path_parameter(self, t):
        """``(sigma, sigma', sigma'', sigma''')`` at times t (right-continuous jerk)."""
        t = np.clip(np.asarray(t, float).reshape(-1), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, self.jerk.size - 1)
        return advance(self.sigma[k], self.sigma_d[k], self.sigma_dd[k], self.jerk[k], t - self.knots[k])


def advance(s, v, a, u, dt):
    """The state (sigma, s', s'') after ``dt`` of constant jerk ``u``, and ``u`` (numpy or CasADi)."""
    return s + v * dt + a * dt**2 / 2 + u * dt**3 / 6, v + a * dt + u * dt**2 / 2, a + u * dt, u


def exact_law(knots, u):
    """``(sigma, s', s'', s''')`` at the knots of the constant jerks ``u`` on ``knots``, integrated
    exactly from rest at sigma = 0, after the least correction of ``u`` that ends exactly at
    rest at sigma = 1. IPOPT meets its integration rows to ~1e-10 only: a piecewise cubic
    built from its knot states would jump by that much at every knot, and a controller that
    interpolates samples 0.2 ms apart reads a jump of 1e-10 rad as hundreds of rad/s^3."""
    knots, u = np.asarray(knots, float), np.asarray(u, float)
    h = np.diff(knots)
    R = knots[-1] - knots[1:]  # time left after each interval
    # The end state (sigma, s', s'') is linear in u: each u_k's share.
    M = np.vstack([h**3 / 6 + h**2 / 2 * R + h * R**2 / 2, h**2 / 2 + h * R, h])
    u = u + M.T @ np.linalg.solve(M @ M.T, np.array([1.0, 0.0, 0.0]) - M @ u)
    a = np.concatenate([[0.0], np.cumsum(u * h)])
    v = np.concatenate([[0.0], np.cumsum(a[:-1] * h + u * h**2 / 2)])
    s = np.concatenate([[0.0], np.cumsum(v[:-1] * h + a[:-1] * h**2 / 2 + u * h**3 / 6)])
    return s, v, a, u


def joint_samples(path, sigma, sd, sdd, sddd):
    """``(q, q', q'', q''')`` (m, n) of ``q = g(sigma(t))`` by the chain rule."""
    sigma = np.clip(sigma, 0.0, 1.0)
    g0, g1, g2, g3 = (path(sigma, k) for k in range(4))
    sd, sdd, sddd = sd[:, None], sdd[:, None], sddd[:, None]
    return g0, g1 * sd, g1 * sdd + g2 * sd**2, g1 * sddd + 3 * g2 * sd * sdd + g3 * sd**3


def jerk_cost(kind, t, qddd, R=None):
    """The kind's cost of sampled jerks ``qddd`` (m, n) at times ``t`` (m,):
    max_t sum_i |q_i'''| or the trapezoid integral of q'''^T R q'''."""
    if kind == CARTESIAN_MINMAX_JERK:
        return float(np.abs(qddd).sum(axis=1).max())
    if kind == CARTESIAN_MIN_ENERGY:
        R = np.ones(qddd.shape[1]) if R is None else np.asarray(R, float)
        return float(np.trapezoid((qddd**2 * R).sum(axis=1), t))
    raise ValueError(f"unknown Section 5 kind {kind!r}; known: {', '.join(SECTION5_KINDS)}")


def shape_trajectory(shape, T, t):
    """``(sigma, sigma', sigma'', sigma''')`` at times t of a fixed shape (T = 1) scaled to T."""
    s = np.clip(np.asarray(t, float) / T, 0.0, 1.0)
    f0, f1, f2, f3 = shape(s)
    return f0, f1 / T, f2 / T**2, f3 / T**3


def triangular_grid(n_intervals):
    """The triangular profile (sigma, s', s'', s''' at T = 1) at N + 1 equal times and at the
    N times halfway between: its sigma there are the fixed path points, the knots and one
    row point inside each interval; its s''' halfway is each interval's constant jerk."""
    N = int(n_intervals)
    return (dynamic_timing.triangular_shape(np.linspace(0.0, 1.0, N + 1)),
            dynamic_timing.triangular_shape((np.arange(N) + 0.5) / N))


# ---------------------------------------------------------------- the path at the knots

FAMILIES = ("g1", "g2", "g3", "m", "c", "d", "e")


def _path_families(path, tm, s):
    """The path's functions at ``s``: list of (m, n) arrays in ``FAMILIES`` order (without
    a torque model: g', g'', g''' only); e with Coulomb at the sign of g' there."""
    g0, g1, g2, g3 = (path(s, k) for k in range(4))
    out = [g1, g2, g3]
    if tm is not None:
        out += list(path_coefficients(tm, g0, g1, g2))
    return out


# ---------------------------------------------------------------- the transcription

# NLP solvers shared by every problem with the same structure: the path enters as
# parameters, so a new path costs no new NLP. Keyed by _nlp_key.
_NLP_CACHE: dict = {}
_NLP_LOCK = threading.Lock()
_BUILD_LOCKS: dict = {}


# A solver's IPOPT options: "cold" (from the triangular profile or a primal), "warm" (a
# neighbour's primal and multipliers), "fallback" (the last try after a failure).
VARIANTS = ("cold", "warm", "fallback")


def _options(kind, variant):
    if variant == "fallback":
        return {**IPOPT_OPTIONS, **IPOPT_FALLBACK.get(kind, {})}
    return {**IPOPT_OPTIONS, **IPOPT_KIND.get(kind, {}), **(IPOPT_WARM if variant == "warm" else {})}


def _nlp_key(kind, N, n, torque, variant):
    return (kind, int(N), int(n), bool(torque), variant, tuple(sorted(_options(kind, variant).items())))


def _jerk_rows(kind, N):
    """Points with jerk rows: both ends of each interval (2N) [and the inner points]."""
    return (3 if kind in JERK_INNER_KINDS else 2) * N


def _transcribe(kind, N, n, torque, X=ca.SX):
    """The NLP dict of ``kind`` ("min_time" or a Section 5 kind) on N sigma intervals.

    Variables: s' and s'' at the knots (N + 1 each), s''', h and the time tm of the inner
    point per interval (N each) [, minmax: w+, w- (2N, n) each and the bound z].
    The velocity limit is one row per point, max_i |g_i'| / v_i s' <= 1 (the joints share
    s' >= 0). Parameters: [T,] max_i |g_i'| / v_i at the knots (N + 1,) and at the inner
    points (N,), 1/a, 1/j [, 1/tau], R (1, n) each, the sigma steps to the next
    knot and to the inner point (N each), then the path functions at the knots (N + 1, n)
    and at the inner points (N, n), each in ``FAMILIES`` order (Section5Problem._params
    packs them).
    """
    P = N + 1
    v, a = X.sym("v", P), X.sym("a", P)
    u, h, tm = X.sym("u", N), X.sym("h", N), X.sym("tm", N)
    T = X.sym("T")
    ivk, ivm = X.sym("ivk", P), X.sym("ivm", N)
    ia, ij, R = (X.sym(x, 1, n) for x in ("ia", "ij", "R"))
    par = [ivk, ivm, ia, ij]
    if torque:
        itau = X.sym("itau", 1, n)
        par.append(itau)
    ds, dsm = X.sym("ds", N), X.sym("dsm", N)
    par += [R, ds, dsm]
    names = FAMILIES if torque else FAMILIES[:3]
    fam = [X.sym(f, P, n) for f in names]
    fam_m = [X.sym(f + "_m", N, n) for f in names]
    par += fam + fam_m
    g1, g2, g3 = fam[:3]
    x = [v, a, u, h, tm]
    # Exact integration of the constant jerk to the next knot and to the inner point, whose
    # sigma is fixed too: its time tm is a variable, its path functions are numbers.
    s1, v1, a1, _ = advance(0, v[:-1], a[:-1], u, h)
    sm, vm, am, _ = advance(0, v[:-1], a[:-1], u, tm)
    g = [ds - s1, v[1:] - v1, a[1:] - a1, dsm - sm,
         tm - h]  # the inner point inside its interval
    lbg, ubg = [np.zeros(4 * N), np.full(N, -np.inf)], [np.zeros(5 * N)]
    if kind != "min_time":
        g.append(ca.sum1(h) - T)
        lbg.append([0.0])
        ubg.append([0.0])
    col = lambda c_: ca.repmat(c_, 1, n)          # noqa: E731  (m, 1) -> (m, n)
    row = lambda r, m: ca.repmat(r, m, 1)         # noqa: E731  (1, n) -> (m, n)
    state = [v * ivk, vm * ivm]
    for F, V, Ac, k in ((fam, col(v), col(a), P), (fam_m, col(vm), col(am), N)):
        state.append((F[0] * Ac + F[1] * V**2) * row(ia, k))
        if torque:
            m, c, d, e = F[3:]
            state.append((m * Ac + c * V**2 + d * V + e) * row(itau, k))
    for st in state:
        g.append(ca.vec(st))
        lbg.append(-np.ones(st.numel()))
        ubg.append(np.ones(st.numel()))
    # The jerk at both ends of each interval (its s''' with the knots' states and path).
    U = col(u)
    ends = [g1[k, :] * U + 3 * g2[k, :] * col(v[k] * a[k]) + g3[k, :] * col(v[k]**3)
            for k in (slice(0, N), slice(1, P))]  # left ends | right ends
    J = _jerk_rows(kind, N)
    if J > 2 * N:  # and the inner points (minmax: its objective's peak can lie inside an interval)
        ends.append(fam_m[0] * U + 3 * fam_m[1] * col(vm * am) + fam_m[2] * col(vm**3))
    jerk = ca.vertcat(*ends)  # (J, n)
    jn = jerk * row(ij, J)
    if kind == CARTESIAN_MIN_ENERGY:
        en = ca.sum2(jerk**2 * row(R, J))
        f = ca.sum1(h / 2 * (en[:N] + en[N:2 * N]))
    elif kind == CARTESIAN_MINMAX_JERK:
        z = X.sym("z")
        # |jerk| = w+ + w- with jerk = w+ - w-, 0 <= w+- <= j_max (bounds): one equality row per
        # point and joint instead of two inequality rows, each with an IPOPT slack (a smaller
        # KKT system). Rows in units of the (backed-off) jerk limit.
        wp, wm = X.sym("wp", J, n), X.sym("wm", J, n)
        x += [ca.vec(wp), ca.vec(wm), z]
        g += [ca.vec((wp - wm) * row(ij, J) - jn), ca.sum2(wp + wm) - z]
        lbg += [np.zeros(J * n), np.full(J, -np.inf)]
        ubg += [np.zeros(J * n), np.zeros(J)]
        f = z
    else:
        f = ca.sum1(h)
    if kind != CARTESIAN_MINMAX_JERK:  # minmax: 0 <= w+- <= j_max instead
        g.append(ca.vec(jn))
        lbg.append(-np.ones(J * n))
        ubg.append(np.ones(J * n))
    if kind != "min_time":
        par = [T] + par
    p = ca.vertcat(*[ca.vec(q) for q in par])
    nlp = {"x": ca.vertcat(*x), "p": p, "f": f, "g": ca.vertcat(*g)}
    return nlp, np.concatenate(lbg), np.concatenate(ubg)


def _new_solver(kind, N, n, torque, variant, name, like=None):
    """A :class:`_Solver`; ``like``, one of the same NLP with other IPOPT
    options, lends its NLP and its derivative functions."""
    opts = _options(kind, variant)
    if like is not None:
        nlp, lbg, ubg, solver = like.nlp, like.lbg, like.ubg, like.solver
        opts.update(grad_f=solver.get_function("nlp_grad_f"), jac_g=solver.get_function("nlp_jac_g"),
                    hess_lag=solver.get_function("nlp_hess_l"))
    else:
        nlp, lbg, ubg = _transcribe(kind, N, n, torque)
    return _Solver(ca.nlpsol(name, "ipopt", nlp, opts), lbg, ubg, nlp)


@dataclass
class _Solver:
    """An IPOPT solver with its row bounds; ``lock``: one call (and its stats) at a time."""

    solver: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    nlp: dict
    lock: threading.Lock = field(default_factory=threading.Lock)


def shared_solver(kind, n_intervals, n_joints, torque, variant="cold"):
    """The process-wide solver of this structure and ``variant`` (``VARIANTS``; built on
    first use, then reused for every path), a :class:`_Solver`. Thread-safe; one build per key."""
    if variant not in VARIANTS:
        raise ValueError(f"unknown solver variant {variant!r}; known: {', '.join(VARIANTS)}")
    key = _nlp_key(kind, n_intervals, n_joints, torque, variant)
    with _NLP_LOCK:
        if key in _NLP_CACHE:
            return _NLP_CACHE[key]
        lock = _BUILD_LOCKS.setdefault(key, threading.Lock())
    with lock:  # a second caller waits for the first build instead of repeating it
        with _NLP_LOCK:
            if key in _NLP_CACHE:
                return _NLP_CACHE[key]
        like = shared_solver(kind, n_intervals, n_joints, torque) if variant != "cold" else None
        built = _new_solver(kind, n_intervals, n_joints, torque, variant,
                            f"section5_{kind}_N{n_intervals}_{variant}", like)
        with _NLP_LOCK:
            _NLP_CACHE[key] = built
        return built


SOLVER_KINDS = SECTION5_KINDS + ("min_time",)


def prebuild(n_joints=6, n_intervals=N_INTERVALS, torque=True, kinds=SOLVER_KINDS, variants=("cold", "warm")):
    """Build the shared NLP solvers now (e.g. at a planner's start-up, in a thread) so that
    the first request of the process does not pay for them. Returns the seconds spent."""
    t0 = _time.perf_counter()
    for kind in kinds:
        if kind not in SOLVER_KINDS:
            raise ValueError(f"unknown solver kind {kind!r}; known: {', '.join(SOLVER_KINDS)}")
        for v in variants:
            shared_solver(kind, n_intervals, n_joints, torque, v)
    return _time.perf_counter() - t0


# ---------------------------------------------------------------- the problem


@dataclass
class _Limits:
    v: np.ndarray
    a: np.ndarray
    j: np.ndarray
    tau: np.ndarray | None


class Section5Problem:
    """The transcribed problem on one path; build once, solve for many T.

    ``table`` gives v_max, a_max, j_max and the joint limits; ``tm`` the torque
    model (None: no torque limits); ``R`` the energy weights (n,), default ones;
    ``n_intervals`` the sigma intervals N (a multiple of 4). The path's functions at
    the N + 1 fixed path points (``sigma``) are the NLP's parameters.
    """

    def __init__(self, path, table, tm: TorqueModel | None = None, n_intervals: int = N_INTERVALS, R=None):
        if n_intervals < 4 or n_intervals % 4:
            raise ValueError(f"n_intervals must be a positive multiple of 4 (the triangular warm start "
                             f"switches at T/4, 3T/4), got {n_intervals}")
        self.path, self.table, self.tm, self.N = path, table, tm, int(n_intervals)
        n = self.n = len(table.joint_names)
        self.R = np.ones(n) if R is None else np.asarray(R, float).reshape(-1)
        if self.R.shape != (n,) or np.any(self.R < 0) or not np.all(np.isfinite(self.R)):
            raise ValueError(f"R must be {n} finite weights >= 0 (the diagonal), got {R}")
        self.lim = _Limits(np.asarray(table.v_max, float), np.asarray(table.a_max, float),
                           np.asarray(table.j_max, float), None if tm is None else np.asarray(tm.tau_max, float))
        self._n_state = (3 if tm is not None else 2) * n
        self._shape, self._shape_inner = triangular_grid(self.N)
        self.sigma, self.sigma_inner = self._shape[0], self._shape_inner[0]
        self._check_path()
        # The path's functions at the knots and at the inner points, FAMILIES order.
        both = _path_families(path, tm, np.concatenate([self.sigma, self.sigma_inner]))
        self._check_rest(both)
        self.functions = [f[:self.N + 1] for f in both]
        self.functions_inner = [f[self.N + 1:] for f in both]
        self._path_par = np.concatenate([self.R, np.diff(self.sigma), self.sigma_inner - self.sigma[:-1]]
                                        + [f.ravel(order="F") for f in self.functions + self.functions_inner])
        self._t_min = None

    # -- set-up

    def _check_path(self, n_check: int = 401):
        s = np.linspace(0.0, 1.0, n_check)
        q = self.path(s, 0)
        if q.shape != (s.size, self.n) or not np.all(np.isfinite(q)):
            raise ValueError(f"path(s, 0) must return finite (N, {self.n}) joint angles, got {q.shape}")
        out = (q < self.table.q_min - 1e-9) | (q > self.table.q_max + 1e-9)
        if out.any():
            k, j = np.argwhere(out)[0]
            raise ValueError(f"the path leaves joint {j + 1}'s position limits at sigma = {s[k]:.4f} "
                             f"({np.rad2deg(q[k, j]):.2f} deg): no timing can fix that")

    def _check_rest(self, functions):
        """Gravity and Coulomb friction alone within the torque limits at the NLP's points
        (the verification checks the rest of the path)."""
        if self.tm is None:
            return
        s = np.concatenate([self.sigma, self.sigma_inner])
        e = functions[6]
        bad = np.abs(e) >= self.lim.tau
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise ValueError(f"joint {j + 1} needs {abs(e[k, j]):.4g} N m > tau_max {self.lim.tau[j]:.4g} "
                             f"for gravity and Coulomb friction at rest at sigma = {s[k]:.4f}")

    def start_duration(self):
        """The shortest T at which the triangular profile (the cold start) meets every limit
        at the NLP's points: where the minimum-time solve starts (cheap: no resampling; the
        triangular T_min on the whole path, ``triangular_t_min``, is above it)."""
        _, f1, f2, _ = (np.concatenate([a, b])[:, None] for a, b in zip(self._shape, self._shape_inner))
        # The knots' jerk from both sides: the interval's own constant s''' (T = 1).
        mid3 = self._shape_inner[3]
        sides = [np.r_[mid3, mid3[-1]], np.r_[mid3[0], mid3]]
        g1, g2, g3 = (np.vstack([a, b]) for a, b in zip(self.functions[:3], self.functions_inner[:3]))
        lim = self.lim
        x = [dynamic_timing._power_x_max(g1 * f1, lim.v, 1),
             dynamic_timing._power_x_max(g1 * f2 + g2 * f1**2, lim.a, 2)]
        for f3k in sides:
            f3p = np.concatenate([f3k, mid3])[:, None]
            x.append(dynamic_timing._power_x_max(g1 * f3p + 3 * g2 * f1 * f2 + g3 * f1**3, lim.j, 3))
        if self.tm is not None:
            m, c, d, e = (np.vstack([a, b]) for a, b in zip(self.functions[3:], self.functions_inner[3:]))
            x.append(dynamic_timing._torque_x_max(m * f2 + c * f1**2, d * f1, e, lim.tau))
        return float(1.0 / min(np.min(xx) for xx in x))

    def _solver(self, kind, variant="cold"):
        return shared_solver(kind, self.N, self.n, self.tm is not None, variant)

    def _velocity_share(self, functions, scale):
        """max_i |g_i'| / v_i (backed off) per point: s' times it is the binding velocity ratio."""
        return (np.abs(functions[0]) / (self.lim.v * scale[:self.n])).max(axis=1)

    def _params(self, kind, T, scale):
        lim, ns, n = self.lim, self._n_state, self.n
        inv = [self._velocity_share(self.functions, scale), self._velocity_share(self.functions_inner, scale),
               1 / (lim.a * scale[n:2 * n]),
               1 / (lim.j * scale[ns:])]
        if self.tm is not None:
            inv.append(1 / (lim.tau * scale[2 * n:3 * n]))
        head = [] if kind == "min_time" else [[T]]
        return np.concatenate(head + inv + [self._path_par])

    # -- variables

    def _bounds(self, kind, scale):
        N, n = self.N, self.n
        inf = np.inf
        lb_v, ub_v = np.zeros(N + 1), np.full(N + 1, inf)
        lb_a, ub_a = np.full(N + 1, -inf), np.full(N + 1, inf)
        ub_v[[0, -1]] = 0.0
        lb_a[[0, -1]] = ub_a[[0, -1]] = 0.0
        lbx = [lb_v, lb_a, np.full(N, -inf), np.full(N, H_MIN), np.zeros(N)]
        ubx = [ub_v, ub_a, np.full(N, inf), np.full(N, inf), np.full(N, inf)]
        if kind == CARTESIAN_MINMAX_JERK:
            # 0 <= w+-_i <= j_max_i (backed off): the jerk limit as bounds, not rows.
            J = _jerk_rows(kind, N)  # w+, then w-, each (J, n) by joint
            lbx += [np.zeros(2 * n * J), [0.0]]
            ubx += [np.tile(np.repeat(self.lim.j * scale[self._n_state:], J), 2), [inf]]
        return np.concatenate(lbx), np.concatenate(ubx)

    def _row_jerks(self, kind, v, a, u, tm):
        """The joint jerks (J, n) at the NLP's jerk rows: left | right end of each interval
        [| inner point]."""
        g1, g2, g3 = self.functions[:3]
        out = []
        for k in (slice(0, self.N), slice(1, self.N + 1)):
            out.append(g1[k] * u[:, None] + 3 * g2[k] * (v[k] * a[k])[:, None] + g3[k] * (v[k]**3)[:, None])
        if _jerk_rows(kind, self.N) > 2 * self.N:
            _, vm, am, _ = advance(0, v[:-1], a[:-1], u, tm)
            f1, f2, f3 = self.functions_inner[:3]
            out.append(f1 * u[:, None] + 3 * f2 * (vm * am)[:, None] + f3 * (vm**3)[:, None])
        return np.vstack(out)

    def _same_grid(self, traj):
        # A solution's knots are this grid's to IPOPT's tolerance (exact_law).
        return traj is not None and traj.sigma.shape == self.sigma.shape and \
            bool(np.allclose(traj.sigma, self.sigma, rtol=0, atol=1e-7))

    def _initial(self, kind, T, traj: Section5Trajectory | None):
        """Warm start: ``traj`` (time-scaled to T) or the triangular profile at T."""
        N, n = self.N, self.n
        same = self._same_grid(traj) and "x" in traj.ipopt
        if traj is None:
            _, f1, f2, _ = self._shape
            v, a, u, h = f1 / T, f2 / T**2, self._shape_inner[3] / T**3, np.full(N, T / N)
            tm = h / 2
        else:
            r = traj.duration / T
            if same:  # the same knots: time-scaled
                tk = traj.knots / r
                v, a, u = traj.sigma_d * r, traj.sigma_dd * r**2, traj.jerk * r**3
                h, tm = np.diff(tk), traj.ipopt["x"][4 * N + 2:5 * N + 2] / r
            else:  # another grid: the times at which it passes this problem's knots
                tf = np.linspace(0.0, traj.duration, 64 * N + 1)
                sf = np.maximum.accumulate(traj.path_parameter(tf)[0])
                keep = np.r_[True, np.diff(sf) > 0]
                tk, ti = (np.interp(sg, sf[keep], tf[keep]) for sg in (self.sigma, self.sigma_inner))
                tk[0], tk[-1] = 0.0, traj.duration
                _, v, a, _ = traj.path_parameter(tk)
                tk, ti, v, a = tk / r, ti / r, v * r, a * r**2
                v[[0, -1]], a[[0, -1]] = 0.0, 0.0
                h = np.maximum(np.diff(tk), 10 * H_MIN)
                u = np.diff(a) / h
                tm = np.clip(ti - tk[:-1], 0.0, h)
        x = [v, a, u, h, tm]
        if kind == CARTESIAN_MINMAX_JERK:
            J = _jerk_rows(kind, N)
            if same and traj.ipopt.get("kind") == kind:  # the neighbour's own w+-, time-scaled like its jerks
                w = traj.ipopt["x"][5 * N + 2:-1].reshape(2, n, J) * r**3
                wp, wm = w[0].T, w[1].T
            else:  # w+- = max(+-jerk, 0) + a margin: inside their bounds where |jerk| < j_max
                jk = self._row_jerks(kind, v, a, u, tm)
                d = np.clip(np.minimum(W_MARGIN * self.lim.j, (self.lim.j - np.abs(jk)) / 2), 1e-6 * self.lim.j, None)
                wp, wm = np.maximum(jk, 0) + d, np.maximum(-jk, 0) + d
            x += [wp.ravel(order="F"), wm.ravel(order="F"), [(wp + wm).sum(axis=1).max()]]
        return np.concatenate([np.ravel(xx) for xx in x])

    def _unpack(self, kind, x, T):
        """(T, knots, sigma, s', s'', s''') of a solution: a fixed T is the last knot exactly,
        and the states at the knots are the exact integral of the jerks (``exact_law``)."""
        N = self.N
        u, h = x[2 * N + 2:3 * N + 2], x[3 * N + 2:4 * N + 2]
        knots = np.concatenate([[0.0], np.cumsum(h)])
        if kind == "min_time":
            T = float(knots[-1])
        else:
            knots[-1] = T  # sum h = T to IPOPT's tolerance
        return (T, knots, *exact_law(knots, u))

    # -- solving

    def _run(self, kind, T, warm, scale, multipliers=True, fallback=False):
        # Multipliers carry over only from a solve of the same NLP on this problem (same kind,
        # path and R): another R's multipliers sent IPOPT's warm start to 'infeasible'.
        hot = multipliers and warm is not None and warm.ipopt.get("owner") is self and warm.ipopt.get("kind") == kind
        hot = hot and not fallback
        entry = self._solver(kind, "fallback" if fallback else "warm" if hot else "cold")
        solver, lbg, ubg = entry.solver, entry.lbg, entry.ubg
        lbx, ubx = self._bounds(kind, scale)
        if kind == "min_time" and warm is not None:
            T = warm.duration  # T is free: start from the previous one
        x0 = self._initial(kind, T, warm)
        p = self._params(kind, T, scale)
        args = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p)
        if hot:
            args.update(lam_x0=warm.ipopt["lam_x"], lam_g0=warm.ipopt["lam_g"])
        with entry.lock:  # shared by every problem of this structure
            t0 = _time.perf_counter()
            sol = solver(**args)
            elapsed = _time.perf_counter() - t0
            st = solver.stats()
        return sol, st["return_status"], int(st.get("iter_count", 0)), elapsed

    def _solve_verified(self, kind, T, warm):
        """Solve, verify on the fine resampling, back off violated limits and re-solve."""
        scale = np.ones(self._n_state + self.n)
        gain = np.full(scale.shape, BACKOFF_GAIN)
        total, iters = 0.0, 0
        for backoff in range(MAX_BACKOFFS + 1):
            # A back-off moves limits under the previous solution: its multipliers and IPOPT's warm
            # start (mu near 0, on the bounds) would stall; its primal is still a good start.
            hot = backoff == 0 or kind not in BACKOFF_COLD_KINDS
            # A warm start that fails (IPOPT can call a feasible problem infeasible from a
            # neighbour's optimum: measured with another R) is tried again with its primal only,
            # then from the triangular profile; that with IPOPT_FALLBACK's options last.
            tries = [(warm, hot, False)] + ([(warm, False, False)] if hot and warm is not None else []) + \
                ([(None, False, False)] if warm is not None else []) + [(None, False, True)]
            for start, mult, fallback in tries:
                sol, status, it, el = self._run(kind, T, start, scale, mult, fallback)
                total += el
                iters += it
                if status in _SUCCESS or total >= REQUEST_WALL_LIMIT:
                    break
            if status not in _SUCCESS:
                if total >= REQUEST_WALL_LIMIT:
                    status = (f"{status}; no further try: {total:.1f} s spent "
                              f"(REQUEST_WALL_LIMIT {REQUEST_WALL_LIMIT:g} s)")
                return None, status, iters, total
            x = np.asarray(sol["x"]).ravel()
            Tk, knots, sg, v, a, u = self._unpack(kind, x, T)
            traj = Section5Trajectory(kind, Tk, knots, sg, v, a, u,
                                      status=status, iterations=iters, solve_time=total, backoffs=backoff,
                                      ipopt={"kind": kind, "owner": self, "x": x,
                                             "lam_x": np.asarray(sol["lam_x"]).ravel(),
                                             "lam_g": np.asarray(sol["lam_g"]).ravel()})
            ratio = self.verify(traj)
            over = self._overshoot(ratio)
            if over.max() <= 1.0 + LIMIT_RTOL:
                return traj, status, iters, total
            # Back off a little more than the overshoot: the next solution moves the peak
            # (measured: the overshoot shrank to ~3 % of itself, and a second round followed).
            bad = over > 1.0 + LIMIT_RTOL
            scale = np.where(bad, scale / (1.0 + gain * (over - 1.0)), scale)
            # A limit that overshoots again is tightened twice as hard the next time (measured: a
            # minimum time's acceleration overshoot shrank only 2.5x per round at the same gain).
            gain = np.where(bad, gain * 2.0, gain)
            warm = traj
            if total >= REQUEST_WALL_LIMIT:
                raise SolverError(f"{kind}: the solution exceeds a limit by {over.max() - 1:.3g} (relative) on the "
                                  f"fine resampling and {total:.1f} s are spent (REQUEST_WALL_LIMIT): no further "
                                  "back-off")
        raise SolverError(f"{kind}: the solution still exceeds a limit by {over.max() - 1:.3g} (relative) "
                          f"on the fine resampling after {MAX_BACKOFFS} back-offs (IPOPT status {status})")

    def _overshoot(self, ratio):
        parts = [ratio["velocity"], ratio["acceleration"]]
        if self.tm is not None:
            parts.append(ratio["effort"])
        return np.concatenate(parts + [ratio["jerk"]])

    def triangular_t_min(self):
        """T_min of ``cartesian_triangular`` on this path under the same limits (a feasible T)."""
        limits = dynamic_timing.LIMIT_KINDS if self.tm is not None else \
            (dynamic_timing.VELOCITY, dynamic_timing.ACCELERATION, dynamic_timing.JERK)
        return dynamic_timing.path_t_min(self.path, self.table, self.tm, limits=limits)

    def minimum_time(self) -> Section5Trajectory:
        """The minimum-time trajectory under all limits (jerk included), verified."""
        if self._t_min is None:
            traj, status, it, el = self._solve_verified("min_time", self.start_duration(), None)
            if traj is None:
                raise SolverError(f"minimum time: IPOPT failed with status {status!r} after {it} iterations")
            traj.t_min = traj.duration
            traj.cost = float("nan")
            self._t_min = traj
        return self._t_min

    def solve(self, kind, duration=0.0, warm: Section5Trajectory | None = None) -> Section5Trajectory:
        """The Section 5 trajectory of ``kind`` with ``duration`` (0 = the minimum time).

        Raises DurationTooShort (with T_min) for an infeasible duration and
        SolverError (with IPOPT's status) when IPOPT fails on a feasible one.
        """
        if kind not in SECTION5_KINDS:
            raise ValueError(f"unknown Section 5 kind {kind!r}; known: {', '.join(SECTION5_KINDS)}")
        if not np.isfinite(duration) or duration < 0:
            raise ValueError(f"duration must be a finite number >= 0 (0 = T_min), got {duration}")
        if duration == 0:
            best = self.minimum_time()
            traj = Section5Trajectory(**{**best.__dict__, "kind": kind})
            traj.cost = self.cost(traj)
            return traj
        traj, status, it, el = self._solve_verified(kind, float(duration), warm)
        if traj is None:
            tmin = self.minimum_time().t_min
            if duration < tmin:
                raise DurationTooShort(
                    f"duration {duration:.6g} s is below T_min = {tmin:.6g} s, the shortest time that keeps "
                    "every joint within its velocity, acceleration, jerk and torque limits on this path")
            raise SolverError(f"{kind} at T = {duration:.6g} s (>= T_min = {tmin:.6g} s): IPOPT failed with "
                              f"status {status!r} after {it} iterations")
        traj.cost = self.cost(traj)
        return traj

    # -- checking

    def fine_times(self, traj, per_interval=VERIFY_PER_INTERVAL):
        """Knots, both sides of each, and ``per_interval`` points inside each interval."""
        k = np.asarray(traj.knots, float)
        inner = (k[:-1, None] + np.diff(k)[:, None] * np.linspace(0, 1, per_interval + 1)[None, 1:-1]).ravel()
        left = k[1:] - 1e-12 * traj.duration
        return np.sort(np.concatenate([k, inner, left]))

    def samples(self, traj, t):
        """``(q, q', q'', q''')`` of ``traj`` at times t, with the true path."""
        return joint_samples(self.path, *traj.path_parameter(t))

    def verify(self, traj):
        """Peak |x_i| / limit_i per limit kind on the fine resampling; raises on
        broken boundary conditions or sigma' < 0."""
        t = self.fine_times(traj)
        s, sd, sdd, sddd = traj.path_parameter(t)
        scale = max(np.abs(sd).max(), 1e-300)
        if sd.min() < -LIMIT_RTOL * scale:
            raise SolverError(f"sigma' = {sd.min():.3g} < 0: the solution runs backwards along the path")
        end = traj.path_parameter(np.array([0.0, traj.duration]))
        bc = np.abs(np.array([end[0][0], end[0][1] - 1, end[1][0], end[1][1], end[2][0], end[2][1]]))
        if bc.max() > 1e-9:
            raise SolverError(f"boundary conditions broken by {bc.max():.3g} (rest to rest, sigma 0 -> 1)")
        values = self._limit_values(s, sd, sdd, sddd)
        traj.fine = (self.path, t, values["jerk"])
        # Zoom into every peak near its limit: ZOOM_POINTS between the neighbours of its sample
        # (the planner resamples finer and refuses what overshoots between these points).
        lims = self._limit_vectors()
        near = [(np.argmax(np.abs(x), axis=0), np.abs(x).max(0) / lims[k] > 1.0 - ZOOM_WITHIN)
                for k, x in values.items()]
        ks = np.unique(np.concatenate([k[m] for k, m in near]))
        ratio = {k: np.abs(x).max(0) / lims[k] for k, x in values.items()}
        if ks.size:
            for k, x in self._limit_values(*traj.path_parameter(neighbour_zoom(t, ks, ZOOM_POINTS))).items():
                ratio[k] = np.maximum(ratio[k], np.abs(x).max(0) / lims[k])
        traj.peak_ratio = ratio
        return ratio

    def _limit_vectors(self):
        lims = {"velocity": self.lim.v, "acceleration": self.lim.a, "jerk": self.lim.j}
        if self.tm is not None:
            lims["effort"] = self.lim.tau
        return lims

    def _limit_values(self, s, sd, sdd, sddd):
        """q', q'', q''' [and the torque] at the path parameter's values, with the true path."""
        s = np.clip(s, 0.0, 1.0)  # as joint_samples has it: the path's last evaluation serves the torque too
        q, qd, qdd, qddd = joint_samples(self.path, s, sd, sdd, sddd)
        out = {"velocity": qd, "acceleration": qdd, "jerk": qddd}
        if self.tm is not None:
            out["effort"] = inverse_dynamics(self.tm, q, qd, qdd, direction=self.path(s, 1))
        return out

    def cost(self, traj, kind=None):
        """The kind's cost of ``traj`` on the fine resampling (the verification's samples when
        it has them)."""
        kind = kind or traj.kind
        if traj.fine is not None and traj.fine[0] is self.path:
            _, t, qddd = traj.fine
        else:
            t = self.fine_times(traj)
            qddd = self.samples(traj, t)[3]
        return jerk_cost(kind, t, qddd, self.R)
