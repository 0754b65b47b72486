"""The Cartesian line on a robot with numeric IK: its joint image by continuation from the start.

The tool moves on the segment and slerp of :class:`path.CartesianPath` (``pose(s)``), whose
twist ``X' = [p1 - p0; R0 w]`` is constant in ``s`` (in base_link). The joint image is the
solution of the resolved-rate equation

    g'(s) = J(g)^T (J(g) J(g)^T)^-1 X',   g(0) = q_start,

(Whitney 1969): the least-norm joint motion that moves the tool along the line. For a 6-joint
arm that is the IK of every pose on the start's branch; for a redundant arm it is also the
redundancy resolution (the null-space motion is the one this equation gives, a function of the
request alone). Every point is Newton-corrected onto its pose (least-norm steps, so the
null-space part is kept) to ``NEWTON_TOL``.

Derivatives are analytic, from J and its rates J', J'' along the path (``puma_description.chain``;
``path.CartesianPath._derivatives_at``, shared with the PUMA's closed-form path): no difference
stencil, so g, g', g'', g''' agree to round-off.

Construction integrates the equation with error control (DOP853; each node corrected), then
represents the path between the nodes by the septic Hermite pieces of ``path.CartesianPath``
through (g, g', g'', g''') at them; where a piece leaves the line by more than
``path.HERMITE_TOL`` at its middle, a node is added there. The check grid
(``path.CHECK_INTERVALS`` + 1 points) and every evaluation read the pieces (no IK after
construction). It refuses the path (IKError, with the path parameter, the joint and the value)
where a point leaves the joint limits, where the Jacobian's smallest singular value drops below
``SINGULAR_TOL`` (a singularity), where a correction does not converge (out of reach) or where a
joint jumps between neighbouring grid points.
"""
from __future__ import annotations

import numpy as np

from puma_description.chain import min_norm_solve, pose_error, pose_error_one

from . import kinematics as kin
from .path import CHECK_INTERVALS, MAX_STEP, CartesianPath

# The continuation's longest step (a fraction of the path); its error control takes shorter ones
# where the joint image curves (the pieces' refinement, path.CartesianPath._fit, adds nodes).
NODE_STEP = 0.125
ODE_RTOL = 1e-11
ODE_ATOL = 1e-12
# Joint rate (rad per unit of path parameter) beyond which the continuation stops: a singularity.
RATE_MAX = 1e3
# How far beyond its limits a joint may wander inside an integrator's stage before the
# continuation stops (the nodes themselves are checked exactly).
LIMIT_SLACK = 1e-3
NEWTON_TOL = 1e-13
NEWTON_MAX = 12
# The IK of a pose is converged within this (m and rad), or it is refused.
CONVERGED = 1e-10
# Smallest singular value of the geometric Jacobian (m/rad and rad/rad rows) below which a
# point is at a singularity: the joint rates for a bounded tool speed grow as 1 / sigma_min.
SINGULAR_TOL = 1e-3
NUMERIC_CONFIGURATIONS = ("", "nearest")


def parse_configuration(c) -> str:
    """A numeric-IK robot has no named configurations: '' or 'nearest' (the same thing)."""
    if c is None:
        return ""
    if not isinstance(c, str) or c.strip().lower() not in NUMERIC_CONFIGURATIONS:
        shown = repr(c[:40]) + (f" ({len(c)} characters)" if isinstance(c, str) and len(c) > 40 else "") \
            if isinstance(c, str) else repr(c)
        raise ValueError(f"configuration {shown}: this robot has numeric IK (the solution reached by "
                         "continuation from the start), so configuration must be empty or 'nearest'")
    return ""


class _Blocked(Exception):
    def __init__(self, s, q, what):
        self.s, self.q, self.what = float(s), np.array(q), what


class ContinuationPath(CartesianPath):
    """The line's joint image on a numeric-IK robot (module docstring); same protocol as
    :class:`path.CartesianPath` (``pose``, ``__call__(s, order)``, ``derivatives``, ``grid``,
    ``s_grid``, ``check_joints``, ``line_error``)."""

    _CACHE: "OrderedDict" = None
    CACHE_SIZE = 8

    @classmethod
    def _key(cls, T_start, T_goal, q_start, robot):
        try:
            arrays = [np.asarray(x, dtype=float) for x in (T_start, T_goal, q_start)]
        except (TypeError, ValueError):
            return None
        return (id(robot),) + tuple(a.tobytes() + str(a.shape).encode() for a in arrays)

    @classmethod
    def cached(cls, T_start, T_goal, q_start, robot, configuration=None):
        """The path of this request if one was built (``_ready``: __init__ returns at once), else
        a new instance for __init__ to build (it files itself in the cache when done)."""
        from collections import OrderedDict

        if cls._CACHE is None:
            cls._CACHE = OrderedDict()
        key = cls._key(T_start, T_goal, q_start, robot)
        hit = cls._CACHE.get(key) if key is not None else None
        if hit is not None and hit.robot is robot:
            cls._CACHE.move_to_end(key)
            return hit
        obj = object.__new__(cls)
        obj._cache_key = key
        return obj

    def __init__(self, T_start, T_goal, q_start, robot, configuration=None):
        if getattr(self, "_ready", False):
            parse_configuration(configuration)
            return
        parse_configuration(configuration)
        self.table = robot
        self.robot = robot
        self._kin = robot.kinematics
        n = robot.n
        if n < 6:
            raise kin.IKError(f"robot {robot.name} has {n} joints: a 6-D pose (position and orientation) "
                              "path needs at least 6; plan joint goals with a joint kind")
        T0 = kin.check_pose(T_start, "T_start")
        T1 = kin.check_pose(T_goal, "T_goal")
        q = np.asarray(q_start, dtype=float).reshape(-1)
        if q.shape != (n,):
            raise ValueError(f"q_start must have {n} values, got {q.size}")
        if not np.all(np.isfinite(q)):
            raise ValueError("q_start contains NaN or infinity")
        e = np.abs(pose_error(T0, self._kin.fkine(q)))
        if e[:3].max() > 1e-6 or e[3:].max() > 1e-6:
            raise ValueError(f"q_start does not reach T_start (position error {e[:3].max():.3g} m, "
                             f"rotation error {e[3:].max():.3g} rad); pass the start pose's joint angles")
        if not robot.within_limits(q):
            raise kin.IKError("q_start is outside the joint limits")
        self.q_start, self.configuration = q, ""
        self._set_line(T0, T1, n)
        self._solve_grid()
        self._ready = True
        key = getattr(self, "_cache_key", None)
        if key is not None and ContinuationPath._CACHE is not None:
            ContinuationPath._CACHE[key] = self
            while len(ContinuationPath._CACHE) > self.CACHE_SIZE:
                ContinuationPath._CACHE.popitem(last=False)

    # ------------------------------------------------------------------ solving
    def _refuse_at(self, s, q, err=None):
        """The IKError for the first bad point of ``q`` at ``s`` (or None if all are good)."""
        robot = self.robot
        if err is not None:
            bad = np.flatnonzero(~(err <= CONVERGED))
            if bad.size:
                k = int(bad[0])
                return kin.IKError(f"at {self._where(s[k])}: the pose is out of reach (the IK stops "
                                   f"{err[k]:.3g} from it)")
        sv = np.linalg.svd(self._kin.jacobian(q), compute_uv=False)[..., -1]
        low = np.flatnonzero(sv < SINGULAR_TOL)
        inlim = robot.within_limits(q)
        out = np.flatnonzero(~inlim)
        first = min([int(x[0]) for x in (low, out) if x.size], default=None)
        if first is None:
            return None
        if low.size and int(low[0]) == first:
            return kin.IKError(f"at {self._where(s[first])}: the arm is at a singularity (smallest singular "
                               f"value of the Jacobian {sv[first]:.2g}, tolerance {SINGULAR_TOL:g})")
        qk = q[first]
        bad = np.flatnonzero((qk < robot.q_min - 1e-9) | (qk > robot.q_max + 1e-9))
        return kin.IKError(f"at {self._where(s[first])}: the path leaves the joint limits: " + ", ".join(
            f"{robot.joint_names[j]} = {kin.beyond_limit_text(qk[j], robot.q_min[j], robot.q_max[j])}"
            for j in bad))

    def _correct_one(self, q, s):
        Tt = self.pose(s)
        err = np.inf
        for _ in range(NEWTON_MAX):
            T, J = self._kin.fk_jacobian_one(q)
            e = pose_error_one(Tt, T)
            err = float(np.abs(e).max())
            if err <= NEWTON_TOL:
                break
            q = q + min_norm_solve(J, e)
        return q, err

    def _rk4_one(self, q, h):
        rate = lambda x: min_norm_solve(self._kin.fk_jacobian_one(x)[1], self.twist)  # noqa: E731
        k1 = rate(q)
        k2 = rate(q + 0.5 * h * k1)
        k3 = rate(q + 0.5 * h * k2)
        k4 = rate(q + h * k3)
        return q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _continue_square(self):
        """A 6-joint arm: each node is the IK of its pose on the start's branch, predicted by one
        RK4 step of the resolved-rate equation and made exact by Newton (the result does not
        depend on the steps, so fixed ones do)."""
        K = round(1.0 / NODE_STEP)
        nodes = np.empty((K + 1, self.dof))
        nodes[0] = q = self.q_start
        s_nodes = np.arange(K + 1) / K
        for k in range(K):
            q, err = self._correct_one(self._rk4_one(q, 1.0 / K), s_nodes[k + 1])
            if not err <= CONVERGED or not self.robot.within_limits(q):
                raise self._refuse_at(s_nodes[k + 1:k + 2], q[None], np.atleast_1d(err))
            nodes[k + 1] = q
        self._dense = None  # refinement predicts from the pieces themselves
        return s_nodes, nodes

    def _continue(self):
        """The resolved-rate solution at the nodes of an adaptive 8th-order Runge-Kutta
        (scipy's DOP853, tolerances ``ODE_RTOL``/``ODE_ATOL``, at most ``NODE_STEP`` apart), each
        node corrected onto its pose; one configuration at a time through Pinocchio: the one
        sequential part. For a 6-joint arm each node is the IK of its pose on the start's branch;
        a redundant arm's null-space motion is the integral, the same to ~1e-13 rad whatever the
        step cap and tolerances (measured): a function of the request alone."""
        if self.dof == 6:
            return self._continue_square()
        from scipy.integrate import solve_ivp
        from scipy.linalg.lapack import dposv

        twist = self.twist
        fkj = self._kin.fk_jacobian_one
        robot = self.robot
        lo, hi = robot.q_min - LIMIT_SLACK, robot.q_max + LIMIT_SLACK

        def rate(s, q):
            # Stop at once where the line leaves the limits or the rates blow up (a singularity),
            # rather than let the integrator creep towards it in ever smaller steps.
            if min((q - lo).min(), (hi - q).min()) < 0.0:
                raise _Blocked(s, q, "limits")
            J = fkj(q)[1]
            y, info = dposv(J @ J.T, twist)[1:]  # (J J^T) y = X' by Cholesky: J has full row rank
            if info != 0:
                raise _Blocked(s, q, "rate")
            v = J.T @ y
            if not np.abs(v).max() <= RATE_MAX:
                raise _Blocked(s, q, "rate")
            return v

        try:
            sol = solve_ivp(rate, (0.0, 1.0), self.q_start, method="DOP853", rtol=ODE_RTOL, atol=ODE_ATOL,
                            max_step=NODE_STEP, first_step=NODE_STEP, dense_output=True)
        except _Blocked as b:
            if b.what == "limits":
                raise self._refuse_at(np.array([b.s]), b.q[None]) or kin.IKError(
                    f"at {self._where(b.s)}: the path leaves the joint limits") from None
            raise kin.IKError(f"at {self._where(b.s)}: the arm is at a singularity (joint rates above "
                              f"{RATE_MAX:g} rad per unit of path)") from None
        if sol.status != 0:
            raise kin.IKError(f"at {self._where(float(sol.t[-1]))}: the continuation stops ({sol.message}): "
                              "a singularity")
        self._dense = sol.sol
        s_nodes = sol.t.copy()
        s_nodes[-1] = 1.0
        nodes = sol.y.T.copy()
        for k in range(1, len(s_nodes)):
            q, err = self._correct_one(nodes[k], s_nodes[k])
            if not err <= CONVERGED or not self.robot.within_limits(q):
                raise self._refuse_at(s_nodes[k:k + 1], q[None], np.atleast_1d(err))
            nodes[k] = q
        return s_nodes, nodes

    def _solve_grid(self):
        if self.is_point:
            self._set_rest()
            self.goal_joints = self.q_start.copy()
        else:
            s_nodes, nodes = self._continue()
            e = self._refuse_at(s_nodes, nodes)
            if e is not None:
                raise e
            self.goal_joints = nodes[-1].copy()
            self._fit(s_nodes, self._derivatives_at(nodes, 3), self._correct_nodes)
        s = np.arange(CHECK_INTERVALS + 1) / CHECK_INTERVALS
        self.s_grid = s
        self.grid = self._hermite(s, 3)
        q = self.grid[0]
        if not self.robot.within_limits(q).all():
            raise self._refuse_at(s, q)
        jump = np.abs(np.diff(q, axis=0))
        if jump.size and jump.max() > MAX_STEP:
            j, n = np.unravel_index(np.argmax(jump), jump.shape)
            raise kin.IKError(f"at {self._where(s[j])}: {self.robot.joint_names[n]} jumps "
                              f"{np.rad2deg(jump[j, n]):.1f} deg between neighbouring path points "
                              "(a singularity between them)")

    def _correct_nodes(self, s, guess):
        """New nodes of the refinement: predicted by the integrator's dense output (a redundant
        arm's null-space motion is the integral's) or by the pieces, then corrected onto their poses."""
        if self._dense is not None:
            guess = self._dense(s).T
        return np.array([self._correct_one(g, m)[0] for g, m in zip(guess, s)])

    def _check_points(self, s, q):
        e = self._refuse_at(s, q)
        if e is not None:
            raise e

    # ------------------------------------------------------------------ checks
    def check_joints(self, q, where=None):
        where = where or (lambda k: f"path point {k}")
        q = np.atleast_2d(q)
        sv = np.linalg.svd(self._kin.jacobian(q), compute_uv=False)[..., -1]
        low = np.flatnonzero(sv < SINGULAR_TOL)
        if low.size:
            k = int(low[0])
            raise kin.IKError(f"at {where(k)}: the arm is at a singularity (smallest singular value of the "
                              f"Jacobian {sv[k]:.2g}, tolerance {SINGULAR_TOL:g})")
        inlim = self.robot.within_limits(q)
        if not inlim.all():
            k = int(np.argmin(inlim))
            r = self.robot
            bad = np.flatnonzero((q[k] < r.q_min - 1e-9) | (q[k] > r.q_max + 1e-9))
            raise kin.IKError(f"at {where(k)}: the path leaves the joint limits: " + ", ".join(
                f"{r.joint_names[j]} = {kin.beyond_limit_text(q[k, j], r.q_min[j], r.q_max[j])}" for j in bad))

    def fkine(self, q) -> np.ndarray:
        return self._kin.fkine(q)


def nearest_solution(robot, T, q_near, max_iter: int = 300):
    """The IK of ``T`` reached from ``q_near`` by Levenberg-Marquardt with Sugihara's damping
    (``lambda = |e|^2 / 2 + LM_DAMPING``: large far from the pose, vanishing at it, so the last
    steps are Newton's), each step kept inside the joint limits: the fallback when the straight
    tool path from ``q_near`` is blocked. ``(q, error)``."""
    k = robot.kinematics
    q = np.clip(np.asarray(q_near, dtype=float), robot.q_min, robot.q_max)
    n = q.size
    err = np.inf
    for _ in range(max_iter):
        T_q, J = k.fk_jacobian_one(q)
        e = pose_error_one(T, T_q)
        err = float(np.abs(e).max())
        if err <= NEWTON_TOL:
            break
        lam = 0.5 * float(e @ e) + LM_DAMPING
        dq = np.linalg.solve(J.T @ J + lam * np.eye(n), J.T @ e)
        q = np.clip(q + dq, robot.q_min, robot.q_max)
    return q, err


LM_DAMPING = 1e-9


def ikine(robot, T, q_near, configuration=None):
    """``(q, configuration, note)``: the IK of pose ``T`` on ``robot`` (numeric IK) reached by
    continuation from ``q_near`` along the straight tool path; where that path is blocked, the
    solution nearest ``q_near`` by damped least squares, with ``note`` saying why."""
    parse_configuration(configuration)
    T = kin.check_pose(T)
    q_near = np.asarray(q_near, dtype=float).reshape(-1)
    T0 = robot.kinematics.fkine(q_near)
    try:
        path = CartesianPath(T0, T, q_near, robot)  # the path a Cartesian plan of this line uses
        return path.goal_joints.copy(), "", ""
    except kin.IKError as blocked:
        q, err = nearest_solution(robot, T, q_near)
        if err > CONVERGED:
            raise kin.IKError(f"the goal pose is out of reach: the straight tool path from the start is blocked "
                              f"({blocked}), and the IK from the start stops {err:.3g} from the pose") from None
        if not robot.within_limits(q):
            raise kin.IKError(f"no solution within the joint limits near the start ({blocked})") from None
        note = f"the straight tool path from the start is blocked ({blocked}): solution nearest the start"
        return q, "nearest", note


__all__ = ["ContinuationPath", "ikine", "nearest_solution", "parse_configuration"]
