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

Direct transcription: N intervals of equal length h = T / N, sigma''' constant
on each (so sigma is a piecewise cubic, integrated exactly, and the triangular
profile, the warm start, is exactly representable when N is a multiple of 4).
Limits are imposed at the knots (with both one-sided jerks) and at the interval
midpoints (minimum time: its jerk limit at the knots only); the energy is integrated
by Simpson's rule per interval. minmax's |jerk| enters as w+ + w- with jerk = w+ - w-.

The path enters the NLP as parameters, not constants, so one NLP per structure
(kind, N, number of joints, torque model or not, series degree, warm-start
options) serves every path: it is built once per process (``shared_solver``;
``prebuild`` does it ahead of the first request) and a new path costs a fit, not
a new NLP. The path functions g', g'', g''' and the torque coefficients m, c and
the gravity part of e are Chebyshev series in sigma, interpolated at the
Chebyshev points of the lowest degree in ``CHEB_DEGREES`` whose error on a
uniform check grid meets ``FIT_RTOL`` (``fit_path``), evaluated in the NLP by the
three-term recurrence with the coefficients as parameters. A path that no degree
fits gets its own NLP with B-spline interpolants of its functions (the per-path
build, slower but not worse). The Coulomb term of e jumps where a joint's g'
changes sign: it is kept out of the fit and enters as mean + half-span times a
smooth sign of the fitted g' (width ``COULOMB_WIDTH``); the verification below
applies the exact jump. Duration 0 = the minimum time under all these limits
(minimise T with the same constraints); at T_min the feasible set shrinks to
one trajectory, which is returned.

Every returned trajectory is resampled on a fine grid with the true path (not
the fit) and checked: limits within ``LIMIT_RTOL`` relative, sigma
monotone, rest at both ends. A limit overshoot between the NLP's points (or from
the fit) tightens that limit in the NLP by the overshoot and re-solves
(warm) up to ``MAX_BACKOFFS`` times; a trajectory that still fails is an error,
never returned.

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
from .dynamics import TorqueModel, coulomb, inverse_dynamics, path_coefficients
from .path import CartesianPath
from .timing import DurationTooShort

N_INTERVALS = 64
N_PATH = 101            # B-spline points of the fallback (a path no Chebyshev degree fits)
# Chebyshev degrees tried in turn for the path functions; each is one shared NLP per kind.
CHEB_DEGREES = (24, 48, 96)
# Fit tolerance, relative per joint: g', g'', m, c, gravity; and g''' (the path's own g'''
# is a finite difference whose round-off is near 1e-6 of it: the check cannot resolve less).
FIT_RTOL = 1e-6
FIT_RTOL_G3 = 1e-5
FIT_FLOOR = 1e-3        # a joint whose function is below this share of the largest joint's
FIT_CHECK_POINTS = 401  # uniform sigma points where the fit is checked
COULOMB_WIDTH = 1e-2    # smooth sign of g': width as a share of the joint's max |g'|
LIMIT_RTOL = 1e-6       # verification tolerance on every limit, relative
VERIFY_PER_INTERVAL = 16
MAX_BACKOFFS = 6
# NLP kinds with jerk rows at the interval midpoints too: minmax's |jerk| rows sample its
# objective, whose peak can lie inside an interval (without them its cost came out 0.2 %
# worse); min_energy keeps them too (not shown to pay there). Minimum time has the jerk limit
# at the knots only (both one-sided values): fewer rows; the verification backs off an
# overshoot in between.
JERK_MIDPOINT_KINDS = (CARTESIAN_MINMAX_JERK, CARTESIAN_MIN_ENERGY)
# Kinds whose back-off re-solves start from the previous primal only (IPOPT's default barrier):
# with its multipliers and mu near 0, minmax stalled for thousands of iterations.
BACKOFF_COLD_KINDS = (CARTESIAN_MINMAX_JERK,)
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.max_iter": 3000, "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
                 "ipopt.constr_viol_tol": 1e-10, "expand": True,
                 # No multipliers of the parameters (the path's coefficients): nobody uses them,
                 # and their gradient is a large part of each build and of each solve's end.
                 "calc_lam_p": False,
                 # MUMPS's permuting scaling buys nothing on these well-scaled KKT systems but time.
                 "ipopt.mumps_permuting_scaling": 0}
# Per NLP kind: minimum time's objective T is O(1) against thousands of barrier terms;
# scaled up, the central path at IPOPT's first barrier parameters lies nearer the optimum.
IPOPT_KIND = {"min_time": {"ipopt.obj_scaling_factor": 100.0}}
# A warm start from a neighbouring solution (primal and multipliers): start near the
# central path instead of IPOPT's default mu = 0.1.
IPOPT_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
              "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
              "ipopt.warm_start_slack_bound_push": 1e-8}
# minmax, from the triangular profile: w+- start this share of j_max above max(+-jerk, 0)
# (at most half the way to j_max).
W_MARGIN = 0.1
_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
_INFEASIBLE = ("Infeasible_Problem_Detected",)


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
    """sigma(t): piecewise cubic on the knots ``knots`` (N + 1,), states
    ``sigma, sigma_d, sigma_dd`` at the knots and the constant ``jerk`` (N,) per interval."""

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

    def path_parameter(self, t):
        """``(sigma, sigma', sigma'', sigma''')`` at times t (right-continuous jerk)."""
        t = np.clip(np.asarray(t, float).reshape(-1), 0.0, self.duration)
        h = self.duration / self.jerk.size
        k = np.minimum((t / h).astype(int), self.jerk.size - 1)
        dt = t - self.knots[k]
        u = self.jerk[k]
        a = self.sigma_dd[k] + u * dt
        v = self.sigma_d[k] + self.sigma_dd[k] * dt + u * dt**2 / 2
        s = self.sigma[k] + self.sigma_d[k] * dt + self.sigma_dd[k] * dt**2 / 2 + u * dt**3 / 6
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


# ---------------------------------------------------------------- the path as NLP parameters


@dataclass
class PathFit:
    """Chebyshev series in ``x = 2 sigma - 1`` of the path functions of one path.

    ``coef`` (degree + 1, families * n): the columns are g', g'', g''' and, with a
    torque model, m, c and the gravity part of e (``FAMILIES``), joint by joint.
    ``error`` (families,): the largest fit error on the check grid, relative to
    each joint's largest |value| (floored at ``FIT_FLOOR`` of the family's largest);
    ``tolerance`` what it must meet.
    """

    degree: int
    coef: np.ndarray
    error: np.ndarray
    tolerance: np.ndarray

    @property
    def ok(self) -> bool:
        return bool(np.all(self.error <= self.tolerance))


FAMILIES = ("g1", "g2", "g3", "m", "c", "gravity")


def _cheb_nodes(degree):
    """The degree + 1 Chebyshev points of the first kind, as sigma in (0, 1), and their angles."""
    theta = np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1)
    return (1.0 + np.cos(theta)) / 2.0, theta


def _path_families(path, tm, s):
    """The fitted functions at ``s``: list of (m, n) arrays in ``FAMILIES`` order."""
    g0, g1, g2, g3 = (path(s, k) for k in range(4))
    out = [g1, g2, g3]
    if tm is not None:
        m, c, _, e = path_coefficients(tm, g0, g1, g2)
        out += [m, c, e - coulomb(tm, g1)]
    return out


def chebyshev_basis(x, degree):
    """T_0..T_degree at x (m,) -> (m, degree + 1), by the three-term recurrence."""
    x = np.asarray(x, float).reshape(-1)
    B = np.empty((x.size, degree + 1))
    B[:, 0] = 1.0
    if degree:
        B[:, 1] = x
    for k in range(2, degree + 1):
        B[:, k] = 2.0 * x * B[:, k - 1] - B[:, k - 2]
    return B


def fit_path(path, tm, degree, check_s, check_values) -> PathFit:
    """Interpolate the path functions at the Chebyshev points of ``degree`` and measure
    the error against ``check_values`` (``_path_families`` at ``check_s``)."""
    nodes, theta = _cheb_nodes(degree)
    vals = np.hstack(_path_families(path, tm, nodes))                 # (K + 1, F n)
    # Discrete Chebyshev transform: exact interpolation at the nodes.
    basis = np.cos(np.outer(np.arange(degree + 1), theta))             # (K + 1, K + 1)
    coef = 2.0 / (degree + 1) * basis @ vals
    coef[0] /= 2.0
    fitted = chebyshev_basis(2.0 * check_s - 1.0, degree) @ coef
    nf = len(check_values)
    err, tol = np.empty(nf), np.empty(nf)
    for f, true in enumerate(check_values):
        n = true.shape[1]
        peak = np.abs(true).max(axis=0)
        scale = np.maximum(peak, max(FIT_FLOOR * peak.max(), 1e-300))
        err[f] = (np.abs(fitted[:, f * n:(f + 1) * n] - true).max(axis=0) / scale).max()
        tol[f] = FIT_RTOL_G3 if FAMILIES[f] == "g3" else FIT_RTOL
    return PathFit(degree, coef, err, tol)


def _sx_chebyshev(S, degree, n_columns):
    """SX: the series with parameter coefficients (degree + 1, n_columns) at points S (P, 1)."""
    coef = ca.SX.sym("path", degree + 1, n_columns)
    x = 2 * S - 1
    cols = [ca.SX.ones(S.shape[0], 1), x]
    for _ in range(2, degree + 1):
        cols.append(2 * x * cols[-1] - cols[-2])
    return ca.mtimes(ca.horzcat(*cols[:degree + 1]), coef), ca.vec(coef)


def _sx_spline(S, grid, values):
    """SX: cubic B-spline interpolants (constants of the NLP) of ``values`` (len(grid), k) at S (P, 1)."""
    f = ca.interpolant("path", "bspline", [grid], np.ascontiguousarray(values).ravel())
    return f.map(S.shape[0])(S.T).T


# ---------------------------------------------------------------- the transcription

# NLP solvers shared by every problem with the same structure: the path enters as
# parameters, so a new path costs no new NLP. Keyed by _nlp_key.
_NLP_CACHE: dict = {}
_NLP_LOCK = threading.Lock()
_BUILD_LOCKS: dict = {}


def _options(kind, warm):
    return {**IPOPT_OPTIONS, **IPOPT_KIND.get(kind, {}), **(IPOPT_WARM if warm else {})}


def _nlp_key(kind, N, n, degree, torque, warm):
    opts = _options(kind, warm)
    return (kind, int(N), int(n), int(degree), bool(torque), bool(warm), _jerk_rows(kind, N),
            tuple(sorted(opts.items())))


def _jerk_rows(kind, N):
    """Points with jerk rows: the knots from the left and the right (2N) [and the midpoints]."""
    return (3 if kind in JERK_MIDPOINT_KINDS else 2) * N


def _transcribe(kind, N, n, torque, path_functions, X=ca.SX):
    """The NLP dict of ``kind`` ("min_time" or a Section 5 kind) on N intervals.

    ``path_functions(S)`` -> ((g1, g2, g3[, m, c, gravity]) each SX (P, n) at the
    points S (P, 1), path parameter symbols (an SX column, possibly empty)).
    Parameters: [T,] 1/v, 1/a, 1/j[, 1/tau], R[, viscous, Coulomb mean, half-span,
    sign width], path parameters (Section5Problem._params packs them).
    """
    free_T = kind == "min_time"
    T = X.sym("T")
    sig, v, a = (X.sym(x, N + 1) for x in ("sig", "v", "a"))
    u = X.sym("u", N)
    iv, ia, ij, R = (X.sym(x, 1, n) for x in ("iv", "ia", "ij", "R"))
    par = [iv, ia, ij]
    if torque:
        itau, visc, cmid, chalf, cwidth = (X.sym(x, 1, n) for x in ("itau", "visc", "cmid", "chalf", "cw"))
        par.append(itau)
    par.append(R)
    if torque:
        par += [visc, cmid, chalf, cwidth]
    h = T / N
    x = [sig, v, a, u]
    g = [
        sig[1:] - (sig[:-1] + h * v[:-1] + h**2 / 2 * a[:-1] + h**3 / 6 * u),
        v[1:] - (v[:-1] + h * a[:-1] + h**2 / 2 * u),
        a[1:] - (a[:-1] + h * u),
    ]
    lbg, ubg = [np.zeros(3 * N)], [np.zeros(3 * N)]
    # Knots, then interval midpoints (exact for constant jerk): P = 2N + 1 points.
    hm = h / 2
    sm = sig[:-1] + hm * v[:-1] + hm**2 / 2 * a[:-1] + hm**3 / 6 * u
    vm = v[:-1] + hm * a[:-1] + hm**2 / 2 * u
    am = a[:-1] + hm * u
    S, V, Ac = ca.vertcat(sig, sm), ca.vertcat(v, vm), ca.vertcat(a, am)
    funcs, ppath = path_functions(S)
    g1, g2, g3 = funcs[:3]
    P = 2 * N + 1
    rep = lambda col: ca.repmat(col, 1, n)  # noqa: E731  (P, 1) -> (P, n)
    row = lambda r: ca.repmat(r, P, 1)      # noqa: E731  (1, n) -> (P, n)
    Vn, An = rep(V), rep(Ac)
    state = [g1 * Vn * row(iv), (g1 * An + g2 * Vn**2) * row(ia)]
    if torque:
        m, c, grav = funcs[3:]
        # Coulomb's sign is that of g' (sigma' >= 0); a smooth sign of the fitted g' keeps
        # the NLP differentiable; the verification applies the exact jump.
        w = row(cwidth)
        coul = row(cmid) + row(chalf) * g1 / ca.sqrt(g1**2 + w**2)
        tau = m * An + c * Vn**2 + row(visc) * g1 * Vn + grav + coul
        state.append(tau * row(itau))
    for st in state:
        g.append(ca.vec(st))
        lbg.append(-np.ones(P * n))
        ubg.append(np.ones(P * n))
    # Jerk at the left and right end of each interval (knots k, k + 1) and at its midpoint.
    jerk = []
    for ii in (np.arange(N), np.arange(1, N + 1), np.arange(N + 1, P)):
        Vi, Ai, Ui = rep(V[ii]), rep(Ac[ii]), rep(u)
        jerk.append(g1[ii, :] * Ui + 3 * g2[ii, :] * Vi * Ai + g3[ii, :] * Vi**3)
    jerk = ca.vertcat(*jerk)  # (3N, n): left | right | mid
    J = _jerk_rows(kind, N)  # jerk rows: left | right [| mid]
    jn = jerk[:J, :] * ca.repmat(ij, J, 1)
    if kind == CARTESIAN_MIN_ENERGY:
        e = ca.sum2(jerk**2 * ca.repmat(R, 3 * N, 1))  # (3N, 1)
        f = ca.sum1(h / 6 * (e[:N] + e[N:2 * N] + 4 * e[2 * N:]))
    elif kind == CARTESIAN_MINMAX_JERK:
        z = X.sym("z")
        # |jerk| = w+ + w- with jerk = w+ - w-, 0 <= w+- <= j_max (bounds): one equality row per
        # point and joint instead of two inequality rows, each with an IPOPT slack (a smaller
        # KKT system). Rows in units of the (backed-off) jerk limit.
        wp, wm = X.sym("wp", J, n), X.sym("wm", J, n)
        x += [ca.vec(wp), ca.vec(wm), z]
        g += [ca.vec((wp - wm) * ca.repmat(ij, J, 1) - jn), ca.sum2(wp + wm) - z]
        lbg += [np.zeros(J * n), np.full(J, -np.inf)]
        ubg += [np.zeros(J * n), np.zeros(J)]
        f = z
    else:
        f = T
    if kind != CARTESIAN_MINMAX_JERK:  # minmax: 0 <= w+- <= j_max instead
        g.append(ca.vec(jn))
        lbg.append(-np.ones(J * n))
        ubg.append(np.ones(J * n))
    if free_T:
        x = [T] + x
    else:
        par = [T] + par
    p = ca.vertcat(*[ca.vec(q) for q in par], ppath)
    nlp = {"x": ca.vertcat(*x), "p": p, "f": f, "g": ca.vertcat(*g)}
    return nlp, np.concatenate(lbg), np.concatenate(ubg)


def _new_solver(kind, N, n, torque, warm, path_functions, name, like=None):
    """A :class:`_Solver`; ``like``, one of the same NLP with other IPOPT
    options, lends its NLP and its derivative functions (the costly part of a build)."""
    opts = _options(kind, warm)
    if like is not None:
        nlp, lbg, ubg, solver = like.nlp, like.lbg, like.ubg, like.solver
        opts.update(grad_f=solver.get_function("nlp_grad_f"), jac_g=solver.get_function("nlp_jac_g"))
        if opts.get("ipopt.hessian_approximation", "exact") == "exact":
            opts["hess_lag"] = solver.get_function("nlp_hess_l")
    else:
        nlp, lbg, ubg = _transcribe(kind, N, n, torque, path_functions)
    return _Solver(ca.nlpsol(name, "ipopt", nlp, opts), lbg, ubg, nlp)


@dataclass
class _Solver:
    """An IPOPT solver with its row bounds; ``lock``: one call (and its stats) at a time."""

    solver: ca.Function
    lbg: np.ndarray
    ubg: np.ndarray
    nlp: dict
    lock: threading.Lock = field(default_factory=threading.Lock)


def shared_solver(kind, n_intervals, n_joints, degree, torque, warm=False):
    """The process-wide solver of this structure (built on first use, then reused for
    every path), a :class:`_Solver`. Thread-safe; one build per key."""
    key = _nlp_key(kind, n_intervals, n_joints, degree, torque, warm)
    with _NLP_LOCK:
        if key in _NLP_CACHE:
            return _NLP_CACHE[key]
        lock = _BUILD_LOCKS.setdefault(key, threading.Lock())
    with lock:  # a second caller waits for the first build instead of repeating it
        with _NLP_LOCK:
            if key in _NLP_CACHE:
                return _NLP_CACHE[key]
        nf = len(FAMILIES) if torque else 3

        def cheb(S):
            F, coef = _sx_chebyshev(S, degree, nf * n_joints)
            return [F[:, k * n_joints:(k + 1) * n_joints] for k in range(nf)], coef

        like = shared_solver(kind, n_intervals, n_joints, degree, torque, False) if warm else None
        built = _new_solver(kind, n_intervals, n_joints, torque, warm, cheb,
                            f"section5_{kind}_N{n_intervals}_K{degree}{'_warm' if warm else ''}", like)
        with _NLP_LOCK:
            _NLP_CACHE[key] = built
        return built


SOLVER_KINDS = SECTION5_KINDS + ("min_time",)


def prebuild(n_joints=6, n_intervals=N_INTERVALS, torque=True, kinds=SOLVER_KINDS, warm=(False, True),
             degree=None):
    """Build the shared NLP solvers now (e.g. at a planner's start-up, in a thread) so that
    the first request of the process does not pay for them. ``degree`` defaults to the
    first of ``CHEB_DEGREES`` (the one almost every path fits). Returns the seconds spent."""
    t0 = _time.perf_counter()
    degree = CHEB_DEGREES[0] if degree is None else int(degree)
    for kind in kinds:
        if kind not in SOLVER_KINDS:
            raise ValueError(f"unknown solver kind {kind!r}; known: {', '.join(SOLVER_KINDS)}")
        for w in warm:
            shared_solver(kind, n_intervals, n_joints, degree, torque, w)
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
    model (None: no torque limits); ``R`` the energy weights (n,), default ones.
    The path is fitted by Chebyshev series (the lowest of ``degrees``, default
    ``CHEB_DEGREES``, that meets ``FIT_RTOL``) and enters the shared NLP as
    parameters; a path that no degree fits gets its own NLP with B-spline
    interpolants on ``n_path`` points (``fit`` is then None).
    """

    def __init__(self, path, table, tm: TorqueModel | None = None, n_intervals: int = N_INTERVALS,
                 R=None, n_path: int = N_PATH, degrees=None):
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
        self.n_path = int(n_path)
        check_s, check_values = self._check_path()
        self.fit, self.fit_tried = None, []
        for degree in (CHEB_DEGREES if degrees is None else degrees):
            fit = fit_path(path, tm, degree, check_s, check_values)
            self.fit_tried.append(fit)
            if fit.ok:
                self.fit = fit
                break
        self._path_par = self._fixed_params(check_values[0])
        self._solvers = {}
        self._t_min = None

    # -- set-up

    def _check_path(self):
        s = np.linspace(0.0, 1.0, FIT_CHECK_POINTS)
        q = self.path(s, 0)
        if q.shape != (s.size, self.n) or not np.all(np.isfinite(q)):
            raise ValueError(f"path(s, 0) must return finite (N, {self.n}) joint angles, got {q.shape}")
        out = (q < self.table.q_min - 1e-9) | (q > self.table.q_max + 1e-9)
        if out.any():
            k, j = np.argwhere(out)[0]
            raise ValueError(f"the path leaves joint {j + 1}'s position limits at sigma = {s[k]:.4f} "
                             f"({np.rad2deg(q[k, j]):.2f} deg): no timing can fix that")
        values = _path_families(self.path, self.tm, s)
        if self.tm is not None:
            e = values[5] + coulomb(self.tm, values[0])
            bad = np.abs(e) >= self.lim.tau
            if bad.any():
                k, j = np.argwhere(bad)[0]
                raise ValueError(f"joint {j + 1} needs {abs(e[k, j]):.4g} N m > tau_max {self.lim.tau[j]:.4g} "
                                 f"for gravity and Coulomb friction at rest at sigma = {s[k]:.4f}")
        return s, values

    def _fixed_params(self, g1):
        """The parameters that do not change with T or the back-off: R, friction, the path."""
        par = [self.R]
        if self.tm is not None:
            tm = self.tm
            # Coulomb as mean + half-span * sign(g'); the smooth sign's width per joint.
            width = COULOMB_WIDTH * np.abs(g1).max(axis=0) + 1e-12
            par += [tm.viscous, (tm.coulomb_pos - tm.coulomb_neg) / 2, (tm.coulomb_pos + tm.coulomb_neg) / 2, width]
        if self.fit is not None:
            par.append(self.fit.coef.ravel(order="F"))
        return np.concatenate(par)

    def _spline_functions(self):
        grid = np.linspace(0.0, 1.0, self.n_path)
        vals = _path_families(self.path, self.tm, grid)

        def functions(S):
            return [_sx_spline(S, grid, v) for v in vals], ca.SX(0, 1)

        return functions

    def _solver(self, kind, warm=False):
        if self.fit is not None:
            return shared_solver(kind, self.N, self.n, self.fit.degree, self.tm is not None, warm)
        if (kind, warm) not in self._solvers:  # this path's own NLP (no degree fits it)
            like = self._solver(kind, False) if warm else None
            self._solvers[kind, warm] = _new_solver(kind, self.N, self.n, self.tm is not None, warm,
                                                    self._spline_functions(), f"section5_{kind}_spline", like)
        return self._solvers[kind, warm]

    def _params(self, kind, T, scale):
        lim, ns, n = self.lim, self._n_state, self.n
        inv = [1 / (lim.v * scale[:n]), 1 / (lim.a * scale[n:2 * n]), 1 / (lim.j * scale[ns:])]
        if self.tm is not None:
            inv.append(1 / (lim.tau * scale[2 * n:3 * n]))
        head = [] if kind == "min_time" else [[T]]
        return np.concatenate(head + inv + [self._path_par])

    # -- variables

    def _bounds(self, kind, scale):
        N, n = self.N, self.n
        inf = np.inf
        lb_s, ub_s = np.zeros(N + 1), np.ones(N + 1)
        lb_v, ub_v = np.zeros(N + 1), np.full(N + 1, inf)
        lb_a, ub_a = np.full(N + 1, -inf), np.full(N + 1, inf)
        ub_s[0] = 0.0
        lb_s[-1] = 1.0
        ub_v[[0, -1]] = 0.0
        lb_a[[0, -1]] = ub_a[[0, -1]] = 0.0
        lbx = [lb_s, lb_v, lb_a, np.full(N, -inf)]
        ubx = [ub_s, ub_v, ub_a, np.full(N, inf)]
        if kind == CARTESIAN_MINMAX_JERK:
            # 0 <= w+-_i <= j_max_i (backed off): the jerk limit as bounds, not rows.
            J = _jerk_rows(kind, N)  # w+, then w-, each (J, n) by joint
            lbx += [np.zeros(2 * n * J), [0.0]]
            ubx += [np.tile(np.repeat(self.lim.j * scale[self._n_state:], J), 2), [inf]]
        if kind == "min_time":
            lbx, ubx = [[1e-3]] + lbx, [[1e3]] + ubx
        return np.concatenate(lbx), np.concatenate(ubx)

    def _initial(self, kind, T, traj: Section5Trajectory | None):
        """Warm start: ``traj`` (rescaled to T) or the triangular profile at T."""
        N, n = self.N, self.n
        tk = np.linspace(0.0, T, N + 1)
        if traj is None:
            s, v, a, _ = shape_trajectory(dynamic_timing.triangular_shape, T, tk)
            tm_ = (tk[:-1] + tk[1:]) / 2
            u = shape_trajectory(dynamic_timing.triangular_shape, T, tm_)[3]
        else:  # time-scaled to T and resampled on this problem's knots
            r = traj.duration / T
            s, v, a, _ = traj.path_parameter(tk * r)
            v, a = v * r, a * r**2
            u = traj.path_parameter((tk[:-1] + tk[1:]) / 2 * r)[3] * r**3
        x = [s, v, a, u]
        if kind == CARTESIAN_MINMAX_JERK:  # |jerk| at left | right | mid of each interval, true path
            sm, vm, am, _ = _advance(s[:-1], v[:-1], a[:-1], u, T / N / 2)
            pts = [np.concatenate(z) for z in ((s[:-1], s[1:], sm), (v[:-1], v[1:], vm), (a[:-1], a[1:], am))]
            J = _jerk_rows(kind, N)
            if traj is not None and traj.ipopt.get("kind") == kind and traj.jerk.size == N:  # the neighbour's own w+-, time-scaled like its jerks (they match its multipliers)
                w = traj.ipopt["x"][4 * N + 3:-1].reshape(2, n, J) * r**3
                wp, wm = w[0].T, w[1].T
            else:  # w+- = max(+-jerk, 0) + a margin: inside their bounds where |jerk| < j_max
                jk = joint_samples(self.path, *pts, np.tile(u, 3))[3][:J]  # (J, n)
                d = np.clip(np.minimum(W_MARGIN * self.lim.j, (self.lim.j - np.abs(jk)) / 2), 1e-6 * self.lim.j, None)
                wp, wm = np.maximum(jk, 0) + d, np.maximum(-jk, 0) + d
            w, z = np.concatenate([wp.ravel(order="F"), wm.ravel(order="F")]), (wp + wm).sum(axis=1).max()
            x += [w, [z]]
        if kind == "min_time":
            x = [[T]] + x
        return np.concatenate([np.ravel(xx) for xx in x])

    def _unpack(self, kind, x, T):
        N = self.N
        off = 0
        if kind == "min_time":
            T, off = float(x[0]), 1
        s, v, a = (x[off + i * (N + 1): off + (i + 1) * (N + 1)] for i in range(3))
        u = x[off + 3 * (N + 1): off + 3 * (N + 1) + N]
        return T, np.clip(s, 0.0, 1.0), np.maximum(v, 0.0), a.copy(), u.copy()

    # -- solving

    def _run(self, kind, T, warm, scale, multipliers=True):
        # Multipliers carry over only from a solve of the same NLP (same kind).
        hot = multipliers and warm is not None and warm.ipopt.get("kind") == kind and warm.jerk.size == self.N
        entry = self._solver(kind, hot)
        solver, lbg, ubg = entry.solver, entry.lbg, entry.ubg
        lbx, ubx = self._bounds(kind, scale)
        if kind == "min_time" and warm is not None:
            T = warm.duration  # T is a variable: start from the previous one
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
        total, iters = 0.0, 0
        for backoff in range(MAX_BACKOFFS + 1):
            # A back-off moves limits under the previous solution: its multipliers and IPOPT's warm
            # start (mu near 0, on the bounds) would stall; its primal is still a good start.
            sol, status, it, el = self._run(kind, T, warm, scale, backoff == 0 or kind not in BACKOFF_COLD_KINDS)
            total += el
            iters += it
            if status not in _SUCCESS:
                return None, status, iters, total
            Tk, s, v, a, u = self._unpack(kind, np.asarray(sol["x"]).ravel(), T)
            traj = Section5Trajectory(kind, Tk, np.linspace(0.0, Tk, self.N + 1), s, v, a, u,
                                      status=status, iterations=iters, solve_time=total, backoffs=backoff,
                                      ipopt={"kind": kind, "x": np.asarray(sol["x"]).ravel(),
                                             "lam_x": np.asarray(sol["lam_x"]).ravel(),
                                             "lam_g": np.asarray(sol["lam_g"]).ravel()})
            ratio = self.verify(traj)
            over = self._overshoot(ratio)
            if over.max() <= 1.0 + LIMIT_RTOL:
                return traj, status, iters, total
            scale = np.where(over > 1.0 + LIMIT_RTOL, scale / over * (1 - 1e-7), scale)
            warm = traj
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
            T0 = self.triangular_t_min().t_min
            traj, status, it, el = self._solve_verified("min_time", T0, None)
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
        h = traj.duration / self.N
        inner = (np.arange(self.N)[:, None] + np.linspace(0, 1, per_interval + 1)[None, 1:-1]).ravel() * h
        left = traj.knots[1:] - 1e-12 * traj.duration
        return np.sort(np.concatenate([traj.knots, inner, left]))

    def samples(self, traj, t):
        """``(q, q', q'', q''')`` of ``traj`` at times t, with the true path."""
        return joint_samples(self.path, *traj.path_parameter(t))

    def verify(self, traj):
        """Peak |x_i| / limit_i per limit kind on the fine resampling; raises on
        broken boundary conditions or sigma' < 0."""
        t = self.fine_times(traj)
        s, sd, sdd, _ = traj.path_parameter(t)
        scale = max(np.abs(sd).max(), 1e-300)
        if sd.min() < -LIMIT_RTOL * scale:
            raise SolverError(f"sigma' = {sd.min():.3g} < 0: the solution runs backwards along the path")
        end = traj.path_parameter(np.array([0.0, traj.duration]))
        bc = np.abs(np.array([end[0][0], end[0][1] - 1, end[1][0], end[1][1], end[2][0], end[2][1]]))
        if bc.max() > 1e-9:
            raise SolverError(f"boundary conditions broken by {bc.max():.3g} (rest to rest, sigma 0 -> 1)")
        q, qd, qdd, qddd = joint_samples(self.path, s, sd, sdd, traj.path_parameter(t)[3])
        ratio = {"velocity": np.abs(qd).max(0) / self.lim.v, "acceleration": np.abs(qdd).max(0) / self.lim.a,
                 "jerk": np.abs(qddd).max(0) / self.lim.j}
        if self.tm is not None:
            tau = inverse_dynamics(self.tm, q, qd, qdd, direction=self.path(s, 1))
            ratio["effort"] = np.abs(tau).max(0) / self.lim.tau
        traj.peak_ratio = ratio
        return ratio

    def cost(self, traj, kind=None):
        kind = kind or traj.kind
        t = self.fine_times(traj)
        return jerk_cost(kind, t, self.samples(traj, t)[3], self.R)


def _advance(s, v, a, u, dt):
    return (s + v * dt + a * dt**2 / 2 + u * dt**3 / 6, v + a * dt + u * dt**2 / 2, a + u * dt, u)
