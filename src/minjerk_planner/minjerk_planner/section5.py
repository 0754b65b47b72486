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
midpoints; the energy is integrated by Simpson's rule per interval. The path
functions g', g'', g''' and the torque coefficients enter the NLP as cubic
B-spline interpolants over ``n_path`` points of sigma; CasADi differentiates
them and IPOPT solves. Where a joint's g' changes sign the Coulomb term of e(s)
jumps; the interpolant spreads the jump over one grid cell, and the verification
below (with the exact jump) covers the difference. Duration 0 = the minimum time under all these limits
(minimise T with the same constraints); at T_min the feasible set shrinks to
one trajectory, which is returned.

Every returned trajectory is resampled on a fine grid with the true path (not
the interpolants) and checked: limits within ``LIMIT_RTOL`` relative, sigma
monotone, rest at both ends. A limit overshoot between the NLP's points (or from
the interpolants) tightens that limit in the NLP by the overshoot and re-solves
(warm) up to ``MAX_BACKOFFS`` times; a trajectory that still fails is an error,
never returned.

Path protocol (the planner's path object implements it): ``path(s, order)`` ->
ndarray (N, n_joints) for s an ndarray (N,) in [0, 1] and order 0..3 (g and its
derivatives with respect to s). ``path.CartesianPath`` (the Section 6 line, the
planner's path object) implements it; :class:`JointLinePath` (a straight line in
joint space, whose answers are known in closed form) is for tests.
"""
from __future__ import annotations

import time as _time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import dynamic_timing
from .cartesian import CARTESIAN_MIN_ENERGY, CARTESIAN_MINMAX_JERK, SECTION5_KINDS  # noqa: F401
from .dynamics import TorqueModel, inverse_dynamics, path_coefficients
from .path import CartesianPath
from .timing import DurationTooShort

N_INTERVALS = 64
N_PATH = 101
LIMIT_RTOL = 1e-6       # verification tolerance on every limit, relative
VERIFY_PER_INTERVAL = 16
MAX_BACKOFFS = 6
IPOPT_OPTIONS = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                 "ipopt.max_iter": 3000, "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8,
                 "ipopt.constr_viol_tol": 1e-10, "expand": True}
# A warm start from a neighbouring solution (primal and multipliers): start near the
# central path instead of IPOPT's default mu = 0.1.
IPOPT_WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-5,
              "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
              "ipopt.warm_start_slack_bound_push": 1e-8}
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
    """

    def __init__(self, path, table, tm: TorqueModel | None = None, n_intervals: int = N_INTERVALS,
                 R=None, n_path: int = N_PATH):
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
        self._check_path(n_path)
        self._build_functions(n_path)
        self._solvers = {}
        self._t_min = None

    # -- set-up

    def _check_path(self, n_path):
        s = np.linspace(0.0, 1.0, 4 * n_path + 1)
        q = self.path(s, 0)
        if q.shape != (s.size, self.n) or not np.all(np.isfinite(q)):
            raise ValueError(f"path(s, 0) must return finite (N, {self.n}) joint angles, got {q.shape}")
        out = (q < self.table.q_min - 1e-9) | (q > self.table.q_max + 1e-9)
        if out.any():
            k, j = np.argwhere(out)[0]
            raise ValueError(f"the path leaves joint {j + 1}'s position limits at sigma = {s[k]:.4f} "
                             f"({np.rad2deg(q[k, j]):.2f} deg): no timing can fix that")
        if self.tm is not None:
            e = path_coefficients(self.tm, q, self.path(s, 1), self.path(s, 2))[3]
            bad = np.abs(e) >= self.lim.tau
            if bad.any():
                k, j = np.argwhere(bad)[0]
                raise ValueError(f"joint {j + 1} needs {abs(e[k, j]):.4g} N m > tau_max {self.lim.tau[j]:.4g} "
                                 f"for gravity and Coulomb friction at rest at sigma = {s[k]:.4f}")

    def _build_functions(self, n_path):
        n = self.n
        grid = np.linspace(0.0, 1.0, n_path)
        g1, g2, g3 = (self.path(grid, k) for k in (1, 2, 3))

        def interp(name, vals):
            return ca.interpolant(name, "bspline", [grid], np.ascontiguousarray(vals).ravel())

        G1, G2, G3 = interp("g1", g1), interp("g2", g2), interp("g3", g3)
        s, v, a, u = (ca.MX.sym(x) for x in "svau")
        lim = self.lim
        qd = G1(s) * v
        qdd = G1(s) * a + G2(s) * v**2
        qddd = G1(s) * u + 3 * G2(s) * v * a + G3(s) * v**3
        outs = [qd / lim.v, qdd / lim.a]
        if self.tm is not None:
            mm, cc, dd, ee = path_coefficients(self.tm, self.path(grid, 0), g1, g2)
            M, C, D, E = (interp(k, x) for k, x in zip("mcde", (mm, cc, dd, ee)))
            outs.append((M(s) * a + C(s) * v**2 + D(s) * v + E(s)) / lim.tau)
        # Normalised by the limits: each entry must lie in [-1, 1] (times the back-off).
        # Expanded to SX per point (faster to evaluate and differentiate than MX), then
        # mapped over the points in the NLP.
        self._F_state = ca.Function("state", [s, v, a], [ca.vertcat(*outs)]).expand()
        self._F_jerk = ca.Function("jerk", [s, v, a, u], [qddd]).expand()
        self._n_state = len(outs) * n

    def _build(self, kind, warm):
        """NLP for ``kind`` (a Section 5 kind, or "min_time"), T a parameter unless min_time."""
        N, n = self.N, self.n
        free_T = kind == "min_time"
        T = ca.MX.sym("T")
        sig, v, a = (ca.MX.sym(x, 1, N + 1) for x in ("sig", "v", "a"))
        u = ca.MX.sym("u", 1, N)
        scale = ca.MX.sym("scale", self._n_state + n)  # back-off per limit entry
        h = T / N
        x = [sig, v, a, u]
        g = [
            sig[1:] - (sig[:-1] + h * v[:-1] + h**2 / 2 * a[:-1] + h**3 / 6 * u),
            v[1:] - (v[:-1] + h * a[:-1] + h**2 / 2 * u),
            a[1:] - (a[:-1] + h * u),
        ]
        lbg, ubg = [0.0] * (3 * N), [0.0] * (3 * N)
        # Midpoint states (exact for constant jerk).
        hm = h / 2
        sm = sig[:-1] + hm * v[:-1] + hm**2 / 2 * a[:-1] + hm**3 / 6 * u
        vm = v[:-1] + hm * a[:-1] + hm**2 / 2 * u
        am = a[:-1] + hm * u
        ss, vs, as_ = ca.horzcat(sig, sm), ca.horzcat(v, vm), ca.horzcat(a, am)
        state = self._F_state.map(2 * N + 1)(ss, vs, as_)          # (n_state, 2N+1)
        sc_state = ca.repmat(scale[:self._n_state], 1, 2 * N + 1)
        g.append(ca.vec(state / sc_state).T)
        m_state = self._n_state * (2 * N + 1)
        lbg += [-1.0] * m_state
        ubg += [1.0] * m_state
        # Jerk at the left and right end of each interval and at its midpoint.
        js = ca.horzcat(sig[:-1], sig[1:], sm)
        jv = ca.horzcat(v[:-1], v[1:], vm)
        ja = ca.horzcat(a[:-1], a[1:], am)
        ju = ca.horzcat(u, u, u)
        jerk = self._F_jerk.map(3 * N)(js, jv, ja, ju)             # (n, 3N)
        jlim = ca.repmat(ca.DM(self.lim.j) * scale[self._n_state:], 1, 3 * N)
        if kind != CARTESIAN_MINMAX_JERK:  # minmax: |jerk| <= w <= j_max instead (fewer rows)
            g.append(ca.vec(jerk / jlim).T)
            lbg += [-1.0] * (n * 3 * N)
            ubg += [1.0] * (n * 3 * N)
        if kind == CARTESIAN_MIN_ENERGY:
            R = ca.DM(self.R)
            e = ca.sum1(jerk**2 * ca.repmat(R, 1, 3 * N))  # (1, 3N): left | right | mid
            f = ca.sum2(h / 6 * (e[:N] + e[N:2 * N] + 4 * e[2 * N:]))
        elif kind == CARTESIAN_MINMAX_JERK:
            z = ca.MX.sym("z")
            w = ca.MX.sym("w", n, 3 * N)
            x += [ca.vec(w).T, z]
            wn = w / jlim  # in units of the (backed-off) jerk limit
            g += [ca.vec(wn - jerk / jlim).T, ca.vec(wn + jerk / jlim).T, ca.sum1(w) - z]
            lbg += [0.0] * (2 * n * 3 * N) + [-np.inf] * (3 * N)
            ubg += [np.inf] * (2 * n * 3 * N) + [0.0] * (3 * N)
            f = z
        else:
            f = T
        if free_T:
            x = [T] + x
            p = scale
        else:
            p = ca.vertcat(T, scale)
        nlp = {"x": ca.horzcat(*x).T, "p": p, "f": f, "g": ca.horzcat(*g).T}
        opts = {**IPOPT_OPTIONS, **(IPOPT_WARM if warm else {})}
        solver = ca.nlpsol(f"section5_{kind}", "ipopt", nlp, opts)
        return solver, np.array(lbg), np.array(ubg)

    def _solver(self, kind, warm=False):
        if (kind, warm) not in self._solvers:
            self._solvers[kind, warm] = self._build(kind, warm)
        return self._solvers[kind, warm]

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
            # |jerk_i| <= w_i <= j_max_i (backed off): the jerk limit as a bound, not a row.
            lbx += [np.zeros(n * 3 * N), [0.0]]
            ubx += [np.tile(self.lim.j * scale[self._n_state:], 3 * N), [inf]]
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
        if kind == CARTESIAN_MINMAX_JERK:
            jv = [self._jerk_values(s[:-1], v[:-1], a[:-1], u), self._jerk_values(s[1:], v[1:], a[1:], u)]
            sm, vm, am, _ = _advance(s[:-1], v[:-1], a[:-1], u, T / N / 2)
            jv.append(self._jerk_values(sm, vm, am, u))
            w = np.abs(np.concatenate(jv, axis=1))  # (n, 3N)
            x += [w.ravel(order="F"), [w.sum(axis=0).max()]]
        if kind == "min_time":
            x = [[T]] + x
        return np.concatenate([np.ravel(xx) for xx in x])

    def _jerk_values(self, s, v, a, u):
        return np.asarray(self._F_jerk.map(s.size)(s[None], v[None], a[None], u[None]))

    def _unpack(self, kind, x, T):
        N = self.N
        off = 0
        if kind == "min_time":
            T, off = float(x[0]), 1
        s, v, a = (x[off + i * (N + 1): off + (i + 1) * (N + 1)] for i in range(3))
        u = x[off + 3 * (N + 1): off + 3 * (N + 1) + N]
        return T, np.clip(s, 0.0, 1.0), np.maximum(v, 0.0), a.copy(), u.copy()

    # -- solving

    def _run(self, kind, T, warm, scale):
        # Multipliers carry over only from a solve of the same NLP (same kind).
        hot = warm is not None and warm.ipopt.get("kind") == kind and warm.jerk.size == self.N
        solver, lbg, ubg = self._solver(kind, hot)
        lbx, ubx = self._bounds(kind, scale)
        if kind == "min_time" and warm is not None:
            T = warm.duration  # T is a variable: start from the previous one
        x0 = self._initial(kind, T, warm)
        p = scale if kind == "min_time" else np.concatenate([[T], scale])
        args = dict(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=p)
        if hot:
            args.update(lam_x0=warm.ipopt["lam_x"], lam_g0=warm.ipopt["lam_g"])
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
            sol, status, it, el = self._run(kind, T, warm, scale)
            total += el
            iters += it
            if status not in _SUCCESS:
                return None, status, iters, total
            Tk, s, v, a, u = self._unpack(kind, np.asarray(sol["x"]).ravel(), T)
            traj = Section5Trajectory(kind, Tk, np.linspace(0.0, Tk, self.N + 1), s, v, a, u,
                                      status=status, iterations=iters, solve_time=total, backoffs=backoff,
                                      ipopt={"kind": kind, "lam_x": np.asarray(sol["lam_x"]).ravel(),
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
