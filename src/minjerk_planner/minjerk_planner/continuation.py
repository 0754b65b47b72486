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

Derivatives are analytic: with ``A = J J^T``, ``A y = X'``, differentiating ``g' = J^T y``
along the path gives ``g''`` from ``J'`` and ``g'''`` from ``J''`` (``puma_description.chain``);
no difference stencil, so g, g', g'', g''' agree to round-off.

Construction integrates the equation on ``coarse_steps(line)`` RK4 steps (each node corrected;
their number grows with the line's length and turn, so it is a function of the request),
then fills the check grid (``path.CHECK_INTERVALS`` + 1 points) and any evaluation point by
one RK4 step from the nearest node plus the correction, all points at once. It refuses the
path (IKError, with the path parameter, the joint and the value) where a point leaves the
joint limits, where the Jacobian's smallest singular value drops below ``SINGULAR_TOL`` (a
singularity), where a correction does not converge (out of reach) or where a joint jumps
between neighbouring grid points.
"""
from __future__ import annotations

import numpy as np

from puma_description.chain import min_norm_solve, pose_error, pose_error_one

from . import kinematics as kin
from .path import CHECK_INTERVALS, CHUNK, MAX_STEP, CartesianPath

# RK4 steps of the continuation: one per STEP_LENGTH of the tool's travel or STEP_ANGLE of its
# turn, at least MIN_STEPS, at most COARSE_STEPS.
COARSE_STEPS = 120
MIN_STEPS = 8
STEP_LENGTH = 0.005
STEP_ANGLE = 0.01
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


class ContinuationPath(CartesianPath):
    """The line's joint image on a numeric-IK robot (module docstring); same protocol as
    :class:`path.CartesianPath` (``pose``, ``__call__(s, order)``, ``derivatives``, ``grid``,
    ``s_grid``, ``check_joints``, ``line_error``)."""

    def __init__(self, T_start, T_goal, q_start, robot, configuration=None, grid=True):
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
        self.twist = np.concatenate([self.p1 - self.p0, self._R0m @ self._w])
        self._solve_grid(grid)

    # ------------------------------------------------------------------ solving
    def _rate(self, q):
        return min_norm_solve(self._kin.jacobian(q), np.broadcast_to(self.twist, q.shape[:-1] + (6,)))

    def _rk4(self, q, h):
        """One RK4 step of the resolved-rate equation from ``q`` by ``h`` (arrays: one h per point)."""
        h = np.asarray(h, dtype=float)[..., None]
        k1 = self._rate(q)
        k2 = self._rate(q + 0.5 * h * k1)
        k3 = self._rate(q + 0.5 * h * k2)
        k4 = self._rate(q + h * k3)
        return q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

    def _correct(self, q, s):
        """Newton (least-norm steps) from ``q`` onto ``pose(s)``; returns ``(q, error)``."""
        Tt = self.pose(s)
        err = np.full(q.shape[:-1], np.inf)
        for _ in range(NEWTON_MAX):
            T, z, p = self._kin.frames(q)
            e = pose_error(Tt, T)
            err = np.abs(e).max(axis=-1)
            if err.max() <= NEWTON_TOL:
                break
            q = q + min_norm_solve(self._kin._jacobian(T, z, p), e)
        return q, err

    def _where(self, s):
        p = self.p0 + s * (self.p1 - self.p0)
        return f"sigma = {s:.4f} of the line (p = ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}))"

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

    def _rk4_one(self, q, h):
        rate = lambda x: min_norm_solve(self._kin.fk_jacobian_one(x)[1], self.twist)  # noqa: E731
        k1 = rate(q)
        k2 = rate(q + 0.5 * h * k1)
        k3 = rate(q + 0.5 * h * k2)
        k4 = rate(q + h * k3)
        return q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)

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

    def coarse_steps(self) -> int:
        return int(np.clip(np.ceil(max(self.path_length / STEP_LENGTH, self.rotation_angle / STEP_ANGLE)),
                           MIN_STEPS, COARSE_STEPS))

    def _solve_grid(self, grid=True):
        K = self.coarse_steps()
        nodes = np.empty((K + 1, self.dof))
        nodes[0] = q = self.q_start
        s_nodes = np.arange(K + 1) / K
        if not self.is_point:
            # The one sequential part (each node starts the next), one configuration at a time
            # through Pinocchio; singularities are checked on the whole grid below.
            for k in range(K):
                q, err = self._correct_one(self._rk4_one(q, 1.0 / K), s_nodes[k + 1])
                if not err <= CONVERGED or not self.robot.within_limits(q):
                    raise self._refuse_at(s_nodes[k + 1:k + 2], q[None], np.atleast_1d(err))
                nodes[k + 1] = q
        else:
            nodes[:] = q
        self._nodes, self._s_nodes = nodes, s_nodes
        if not grid:  # the goal IK alone: the nodes, checked for singularities
            e = self._refuse_at(s_nodes, nodes)
            if e is not None:
                raise e
            self.goal_joints = nodes[-1].copy()
            return
        s = np.arange(CHECK_INTERVALS + 1) / CHECK_INTERVALS
        q = self._fill(s)
        e = self._refuse_at(s, q)
        if e is not None:
            raise e
        jump = np.abs(np.diff(q, axis=0))
        if jump.size and jump.max() > MAX_STEP:
            j, n = np.unravel_index(np.argmax(jump), jump.shape)
            raise kin.IKError(f"at {self._where(s[j])}: {self.robot.joint_names[n]} jumps "
                              f"{np.rad2deg(jump[j, n]):.1f} deg between neighbouring path points "
                              "(a singularity between them)")
        self.s_grid = s
        self.grid = self._derivatives_at(q, 3)

    def _fill(self, s):
        """Joint angles at ``s`` (N,) in [0, 1]: one RK4 step from the nearest node, corrected."""
        if self.is_point:
            return np.broadcast_to(self.q_start, s.shape + (self.dof,)).copy()
        K = len(self._s_nodes) - 1
        c = np.clip(np.rint(s * K).astype(int), 0, K)
        h = s - self._s_nodes[c]
        q = self._nodes[c]
        move = h != 0.0
        if move.any():
            q = q.copy()
            q[move] = self._rk4(q[move], h[move])
        q, err = self._correct(q, s)
        bad = ~(err <= CONVERGED)
        if bad.any():
            raise self._refuse_at(s, q, err)
        return q

    # ------------------------------------------------------------------ derivatives
    def _derivatives_at(self, q, order):
        """``(order + 1, N, n)``: g and its analytic derivatives at the path points ``q`` (N, n)."""
        out = np.zeros((order + 1,) + q.shape)
        out[0] = q
        if order == 0 or self.is_point:
            return out
        kin_ = self._kin
        frames = kin_.frames(q)
        J = kin_._jacobian(*frames)
        Jt = np.swapaxes(J, -1, -2)
        A = J @ Jt
        X1 = np.broadcast_to(self.twist, q.shape[:-1] + (6,))[..., None]
        y = np.linalg.solve(A, X1)
        g1 = (Jt @ y)[..., 0]
        out[1] = g1
        if order == 1:
            return out
        J1, _ = kin_.rates(frames, g1)
        J1t = np.swapaxes(J1, -1, -2)
        dA = J1 @ Jt + J @ J1t
        y1 = np.linalg.solve(A, -(dA @ y))
        g2 = (J1t @ y + Jt @ y1)[..., 0]
        out[2] = g2
        if order == 2:
            return out
        _, J2 = kin_.rates(frames, g1, g2)
        J2t = np.swapaxes(J2, -1, -2)
        ddA = J2 @ Jt + 2.0 * (J1 @ J1t) + J @ J2t
        y2 = np.linalg.solve(A, -(ddA @ y) - 2.0 * (dA @ y1))
        out[3] = (J2t @ y + 2.0 * (J1t @ y1) + Jt @ y2)[..., 0]
        return out

    def _evaluate(self, s, order):
        q = self._fill_from_grid(s)
        return self._derivatives_at(q, order)

    def _fill_from_grid(self, s):
        # From the nearest check-grid point (1/1200 apart): a short RK4 step, then the correction.
        if self.is_point:
            return np.broadcast_to(self.q_start, s.shape + (self.dof,)).copy()
        M = CHECK_INTERVALS
        c = np.clip(np.rint(s * M).astype(int), 0, M)
        h = s - self.s_grid[c]
        q = self.grid[0, c].copy()
        move = h != 0.0
        if move.any():
            q[move] = self._rk4(q[move], h[move])
            qm, err = self._correct(q[move], s[move])
            if not np.all(err <= CONVERGED):
                raise self._refuse_at(s[move], qm, err)
            q[move] = qm
        return q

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
        path = ContinuationPath(T0, T, q_near, robot, grid=False)
        return path.goal_joints, "", ""
    except kin.IKError as blocked:
        q, err = nearest_solution(robot, T, q_near)
        if err > CONVERGED:
            raise kin.IKError(f"the goal pose is out of reach: the straight tool path from the start is blocked "
                              f"({blocked}), and the IK from the start stops {err:.3g} from the pose") from None
        if not robot.within_limits(q):
            raise kin.IKError(f"no solution within the joint limits near the start ({blocked})") from None
        note = f"the straight tool path from the start is blocked ({blocked}): solution nearest the start"
        return q, "nearest", note


__all__ = ["ContinuationPath", "ikine", "nearest_solution", "parse_configuration", "CHUNK"]
