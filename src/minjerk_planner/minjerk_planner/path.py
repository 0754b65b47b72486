"""The geometric path of the Cartesian baselines: joint angles g(s) along a line and a slerp.

The tool point moves on the segment from the start pose's position to the
goal's while the orientation follows the slerp between the two rotations;
``s`` in [0, 1] is the normalised path parameter. ``g(s)`` is the
closed-form IK of that pose in ONE configuration (the start's), so the path
depends on the two poses only, never on the duration or on how ``s`` is timed:
it is built once per request and any time law ``sigma(t)`` can drive it
(``trajectory.py`` has the laws and the chain rule).

The protocol follows TOPP-RA's ``AbstractGeometricPath``: ``path(s, order)``
with ``s`` an array ``(N,)`` in ``path_interval`` = [0, 1] and ``order``
0..3 returns ``(N, dof)`` joint-space ``g, g', g'', g'''`` (derivatives with
respect to ``s``); a scalar ``s`` gives ``(dof,)``.

Construction solves the IK once on a check grid of the whole segment
(``CHECK_INTERVALS`` + 1 points) and refuses the path (IKError, naming where,
the joint and the value) if a point is out of reach, outside the joint limits,
near a singularity (``kinematics.SINGULAR_TOL``) or if the IK jumps between
neighbouring grid points (a singularity crossed between them).

Derivatives are analytic, from the Jacobian J and its rates J', J'' along the path
(``puma_description.chain``; for the PUMA the closed form's own DH chain,
``kinematics.chain_kinematics``). The tool's twist along the line is the constant
``X' = [p1 - p0; R0 w]`` (``X'' = X''' = 0``), so ``J g' = X'``, ``J g'' = -J' g'`` and
``J g''' = -J'' g' - 2 J' g''`` (a redundant arm: the least-norm version, ``_derivatives_at``).
The path is a chain of septic Hermite pieces through (g, g', g'', g''') at nodes (for the
PUMA every ``NODE_GRID_STEPS``-th grid point); where a piece misses its pose by more than
``HERMITE_TOL`` at its middle, or (the PUMA: its closed form is cheap at every middle) where
its g^(k) there differ from the IK's and their analytic derivatives by more than
``PIECE_TOL`` / h^k, a node is added there. So g, g', g'', g''' are the derivatives of one
polynomial per piece and agree to round-off (a controller that interpolates (q, q', q'')
samples a fraction of a millisecond apart reads any disagreement as jerk; the difference
stencils used before were off by up to 2e-3 of the peak g''' on the hardest-curving of
test_path's random lines), and no IK is
solved after construction. ``continuation.ContinuationPath`` (numeric IK) shares the
derivatives, the pieces and their refinement. Evaluation works in chunks of ``CHUNK``
points so the working memory stays bounded for any number of points.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from puma_description.chain import pose_error

from . import kinematics as kin

# Check grid: s = k / CHECK_INTERVALS, k = 0..CHECK_INTERVALS (the PUMA's first nodes).
CHECK_INTERVALS = 1200
# No joint may move more than this between neighbouring grid points (else the
# fixed-configuration IK went through a singularity between them).
MAX_STEP = 0.1
# A line shorter than this (m) turning by less than this (rad) is the start itself: at rest.
POINT_TOL = 1e-12
# Rounding of a time law's sigma beyond [0, 1] that is accepted (and clipped).
S_TOL = 1e-12
# Path points per evaluation batch: bounds the temporaries for any N.
CHUNK = 4096
# The interpolant between nodes must reach its pose within this (m and rad) at every
# interval's middle, else a node is added there; nodes are at least 1 / COARSE_STEPS_MAX apart.
HERMITE_TOL = 1e-11
COARSE_STEPS_MAX = 4800
# With an exact IK at the middles (the PUMA's closed form): the pieces' g^(k) h^k there within this
# of the IK's (rad): ten times the nodes' round-off as the pieces carry it (measured 1e-13).
PIECE_TOL = 1e-12
# The PUMA's first nodes are every this many grid points (h = 1/100 of the path): between the
# pieces' interpolation error (~h^(8-k) in g^(k)) and the nodes' round-off that they amplify
# (~1e-16 rad / h^k), about the spacing where g, g', g'', g''' are nearest the closed form's
# (measured on the Section 6 line: 2e-15 rad, 3e-13, 1e-10 and 6e-8 of a peak of 31; at h = 1/8
# 4e-12, 2e-10, 3e-8 and 6e-6).
NODE_GRID_STEPS = 12
assert CHECK_INTERVALS % NODE_GRID_STEPS == 0 and NODE_GRID_STEPS % 2 == 0


def _hermite_inverse():
    """The 8x8 map from (p, p', p'', p''') at t = 0 and t = 1 to the coefficients of the
    degree-7 polynomial in t that has them."""
    M = np.zeros((8, 8))
    for j in range(4):
        for i in range(j, 8):
            fall = float(np.prod(np.arange(i - j + 1, i + 1)))
            M[4 + j, i] = fall  # the j-th derivative at t = 1
        M[j, j] = float(np.prod(np.arange(1, j + 1)))  # at t = 0
    return np.linalg.inv(M)


_HERMITE_INV = _hermite_inverse()
# _FALLING[j, i] = i! / (i - j)! for i >= j (else 0)
_FALLING = np.array([[float(np.prod(np.arange(i - j + 1, i + 1))) if i >= j else 0.0 for i in range(8)]
                     for j in range(4)])


def check_start(T_start, T_goal, q_start, table, configuration=None):
    """Validated ``(T_start, T_goal, q_start (6,), configuration)``; ``q_start`` must reach
    ``T_start`` in ``configuration`` (default: its own) within the joint limits."""
    T0 = kin.check_pose(T_start, "T_start")
    T1 = kin.check_pose(T_goal, "T_goal")
    q_start = np.asarray(q_start, dtype=float).reshape(6)
    if not np.all(np.isfinite(q_start)):
        raise ValueError("q_start contains NaN or infinity")
    conf = (kin.configuration_of(q_start, table) if configuration is None
            else kin.parse_configuration(configuration))
    Tq = kin.fkine(q_start, table)
    e_p = np.linalg.norm(Tq[:3, 3] - T0[:3, 3])
    e_R = np.abs(Tq[:3, :3] - T0[:3, :3]).max()
    if e_p > 1e-6 or e_R > 1e-6:
        raise ValueError(f"q_start does not reach T_start (position error {e_p:.3g} m, "
                         f"rotation error {e_R:.3g}); pass the start pose's joint angles")
    if not kin.within_limits(q_start, table):
        raise kin.IKError("q_start is outside the joint limits")
    q_conf, _ = kin.ikine_all(T0, table, q_ref=q_start, configuration=conf)
    if np.abs(kin.wrap_angle(q_conf - q_start)).max() > 1e-4:
        raise ValueError(f"q_start is in configuration {kin.configuration_of(q_start, table)}, "
                         f"not the requested {conf}")
    return T0, T1, q_start, conf


def uses_closed_form(robot) -> bool:
    """True for the PUMA's closed form (a PUMA table, or a robot file with ``ik: puma560``)."""
    return getattr(robot, "ik", "puma560") == "puma560"


class CartesianPath:
    """``g(s)``: the joint angles along the line and slerp from ``T_start`` to ``T_goal``.

    On a robot with numeric IK the instance is a ``continuation.ContinuationPath`` (same
    protocol, the joint image by continuation from the start).

    ``q_start`` (6,) are the start's joint angles: they fix the configuration
    (unless ``configuration`` is given) and the 2 pi branch; ``g`` returns
    absolute angles continuous from them. Raises IKError / ValueError as the
    module docstring says.

    Attributes: ``configuration``, ``path_length`` (m, of the tool point's
    segment), ``rotation_angle`` (rad, of the slerp), ``twist`` (the tool's constant
    ``X'``), ``dof``, ``path_interval`` ([0, 1]), ``s_grid`` (the check grid ``(K,)``) and
    ``grid`` ``(4, K, dof)``: g, g', g'', g''' on it.
    """

    def __new__(cls, T_start, T_goal, q_start, table, *args, **kwargs):
        if cls is CartesianPath and not uses_closed_form(table):
            from .continuation import ContinuationPath

            # the same line asked again (the goal's IK, then the Cartesian plan) is the same path
            return ContinuationPath.cached(T_start, T_goal, q_start, table)
        return object.__new__(cls)

    def __init__(self, T_start, T_goal, q_start, table, configuration=None):
        T0, T1, q_start, conf = check_start(T_start, T_goal, q_start, table, configuration)
        self.table, self.q_start, self.configuration = table, q_start, conf
        self._conf = kin.CONFIGURATIONS.index(conf)
        self._kin = kin.chain_kinematics(table)
        self._set_line(T0, T1, 6)
        self._solve_grid()

    def _set_line(self, T0, T1, dof):
        self.T_start, self.T_goal = T0, T1
        self.p0, self.p1 = T0[:3, 3].copy(), T1[:3, 3].copy()
        self._R0 = Rotation.from_matrix(T0[:3, :3])
        # Slerp written as R0 exp(s w) (Rodrigues about the fixed axis w / |w|): its angular
        # velocity R0 w is constant, so the tool's twist X' is.
        self._w = (self._R0.inv() * Rotation.from_matrix(T1[:3, :3])).as_rotvec()
        self.path_length = float(np.linalg.norm(self.p1 - self.p0))
        self.rotation_angle = float(np.linalg.norm(self._w))
        self._R0m = self._R0.as_matrix()
        k = self._w / self.rotation_angle if self.rotation_angle > 0 else np.zeros(3)
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        self._R0K, self._R0K2 = self._R0m @ K, self._R0m @ K @ K
        self.twist = np.concatenate([self.p1 - self.p0, self._R0m @ self._w])
        self.dof = dof
        self.is_point = self.path_length < POINT_TOL and self.rotation_angle < POINT_TOL
        self.path_interval = np.array([0.0, 1.0])
        self._last = None  # (s, order, derivatives) of the last __call__

    # ------------------------------------------------------------------ geometry
    def pose(self, s) -> np.ndarray:
        """Tool poses ``s.shape + (4, 4)`` at path parameters ``s`` (any real)."""
        s = np.asarray(s, dtype=float)
        T = np.zeros(s.shape + (4, 4))
        if self.rotation_angle == 0.0:
            T[..., :3, :3] = self._R0m
        else:  # R0 exp(s w) by Rodrigues about the fixed axis w / |w|
            th = s[..., None, None] * self.rotation_angle
            T[..., :3, :3] = self._R0m + np.sin(th) * self._R0K + (1.0 - np.cos(th)) * self._R0K2
        T[..., :3, 3] = self.p0 + s[..., None] * (self.p1 - self.p0)
        T[..., 3, 3] = 1.0
        return T

    def _where(self, s):
        p = self.p0 + s * (self.p1 - self.p0)
        return f"sigma = {s:.4f} of the line (p = ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}))"


    def _solve_grid(self):
        M = CHECK_INTERVALS
        s = np.arange(M + 1) / M
        q_p, reach = kin.ikine_all(self.pose(s), self.table, q_ref=self.q_start, configuration=self._conf)
        if not reach.all():
            j = int(np.argmin(reach))
            raise kin.IKError(f"at {self._where(s[j])}: {kin.reach_message(self.pose(s[j]), self.table, 'the pose')}")
        # Unwrap continuously from q_start.
        q = self.q_start + np.cumsum(kin.wrap_angle(np.diff(np.vstack([self.q_start, q_p]), axis=0)), axis=0)
        self._check_points(s, q)
        jump = np.abs(np.diff(q, axis=0))
        if jump.max() > MAX_STEP:
            j, n = np.unravel_index(np.argmax(jump), jump.shape)
            raise kin.IKError(f"at {self._where(s[j])}: joint {n + 1} jumps {np.rad2deg(jump[j, n]):.1f} deg "
                              f"between neighbouring path points: configuration {self.configuration} "
                              "passes a singularity")
        if self.is_point:
            self._set_rest()
        else:  # nodes: every NODE_GRID_STEPS-th grid point (the ends included), refined where needed;
            # their middles are grid points too, so the first check needs no further IK
            D = self._derivatives_at(q[::NODE_GRID_STEPS // 2], 3)
            self._fit(s[::NODE_GRID_STEPS], D[:, ::2], self._ik_at, exact=True, first_middles=D[:, 1::2])
        self.s_grid = s
        self.grid = self._hermite(s, 3)

    def _ik_at(self, s, guess):
        """The closed-form IK at ``s`` on the branch of ``guess`` (new nodes of the refinement)."""
        q_p, reach = kin.ikine_all(self.pose(s), self.table, q_ref=guess, configuration=self._conf)
        if not reach.all():
            j = int(np.argmin(reach))
            raise kin.IKError(f"at {self._where(s[j])}: {kin.reach_message(self.pose(s[j]), self.table, 'the pose')}")
        return guess + _wrap_small(q_p - guess)

    def _check_points(self, s, q):
        """Raise IKError at the first of the path points ``q`` at ``s`` near a singularity or
        beyond a limit."""
        kin.check_path_joints(q, self.table, self.configuration, where=lambda j: self._where(s[j]))

    # ------------------------------------------------------------------ the interpolant
    def _set_rest(self):
        """The start is the goal: one piece at rest at ``q_start`` (not the nodes' round-off, which
        the pieces would turn into motion)."""
        D = np.zeros((4, 2, self.dof))
        D[0] = self.q_start
        self._set_pieces(np.array([0.0, 1.0]), D)

    def _fit(self, s_nodes, D, correct, exact=False, first_middles=None):
        """The pieces (``_set_pieces``) through ``D`` = (g, g', g'', g''') at ``s_nodes``; where a
        piece misses its pose by more than ``HERMITE_TOL`` at its middle a node is added there,
        ``correct(s, guess)`` placing it on its pose (the other nodes stay as they are, so the
        goal is the same whatever the refinement). With ``exact`` (an IK cheap enough for every
        middle: the closed form) the pieces' g, g', g'', g''' at the middles are also held to the
        IK's and its analytic derivatives, each times h^k (the piece's own variable, in which the
        nodes' round-off is the same at any h), within ``PIECE_TOL``; ``first_middles``: the IK's
        (g, g', g'', g''') at the first round's middles, if known."""
        h_min = 1.0 / COARSE_STEPS_MAX
        while True:
            self._set_pieces(s_nodes, D)
            # The interpolant's worst point is mid-interval.
            mid = 0.5 * (s_nodes[1:] + s_nodes[:-1])
            h = np.diff(s_nodes)
            Dm = self._hermite(mid, 3 if exact else 0)
            qm = Dm[0]
            err = np.abs(pose_error(self.pose(mid), self._kin.fkine(qm))).max(axis=-1)
            bad = ~(err <= HERMITE_TOL)
            if exact:
                De = self._derivatives_at(correct(mid, qm), 3) if first_middles is None else first_middles
                first_middles = None
                local = (np.abs(Dm - De) * h[None, :, None] ** np.arange(4)[:, None, None]).max(axis=(0, 2))
                bad |= ~(local <= PIECE_TOL)
            bad = np.flatnonzero(bad)
            if not bad.size:
                self._check_points(mid, qm)
                return
            if h[bad].min() < 2 * h_min:
                k = int(bad[np.argmin(h[bad])])
                raise kin.IKError(f"at {self._where(mid[k])}: the joint image curves too fast to follow "
                                  f"(interpolation error {err[k]:.2g} at a step of {h[k]:.2g}): near a "
                                  "singularity")
            if exact:
                D_new = De[:, bad]
            else:
                D_new = self._derivatives_at(correct(mid[bad], qm[bad]), 3)
            self._check_points(mid[bad], D_new[0])
            s_nodes = np.concatenate([s_nodes, mid[bad]])
            order = np.argsort(s_nodes, kind="stable")
            s_nodes = s_nodes[order]
            D = np.concatenate([D, D_new], axis=1)[:, order]

    def _set_pieces(self, s_nodes, D):
        """Septic Hermite pieces through ``D`` = (g, g', g'', g''') at the nodes: per interval the
        degree-7 polynomial with those four values at both ends (the derivatives of one
        polynomial, so g and its derivatives agree to round-off everywhere)."""
        self._nodes, self._s_nodes = D[0], s_nodes
        h = np.diff(s_nodes)
        scale = h[None, :, None] ** np.arange(4)[:, None, None]
        ends = np.concatenate([D[:, :-1] * scale, D[:, 1:] * scale])  # (8, K, n): left j = 0..3, right
        # Relative to the left node: the inverse's entries (up to 84) times absolute angles would put
        # ~1e-13 rad of round-off into the high coefficients, i.e. 1e-13 * 210 / h^3 into g'''.
        ends[0], ends[4] = 0.0, D[0, 1:] - D[0, :-1]
        self._coef = np.einsum("ij,jkn->kin", _HERMITE_INV, ends)  # (K, 8, n): powers of the local t
        self._coef[:, 0] += D[0, :-1]
        self._h = h

    def _hermite(self, s, order):
        """``(order + 1, N, n)`` from the pieces at ``s`` (N,) in [0, 1]."""
        s = np.asarray(s, dtype=float)
        K = self._h.size
        k = np.clip(np.searchsorted(self._s_nodes, s, side="right") - 1, 0, K - 1)
        h = self._h[k]
        t = (s - self._s_nodes[k]) / h
        C = self._coef[k]  # (N, 8, n)
        tp = t[:, None] ** np.arange(8)  # (N, 8)
        out = np.empty((order + 1,) + s.shape + (self.dof,))
        for j in range(order + 1):  # d^j/dt^j of sum_i c_i t^i, then / h^j
            w = tp[:, :8 - j] * _FALLING[j, j:]  # t^(i - j) i! / (i - j)!
            out[j] = np.einsum("ni,nid->nd", w, C[:, j:]) / (h[:, None] ** j)
        return out

    def _evaluate(self, s, order):
        return self._hermite(s, order)

    # ------------------------------------------------------------------ derivatives
    def _derivatives_at(self, q, order):
        """``(order + 1, N, n)``: g and its analytic derivatives at the path points ``q`` (N, n).

        A square Jacobian: ``J g' = X'``, ``J g'' = -J' g'``, ``J g''' = -J'' g' - 2 J' g''`` (one
        LU per point). A redundant arm: ``g' = J^T y`` with ``A y = X'``, ``A = J J^T``, and its
        derivatives along the path (the least-norm motion's)."""
        out = np.zeros((order + 1,) + q.shape)
        out[0] = q
        if order == 0 or self.is_point:
            return out
        kin_ = self._kin
        frames = kin_.frames(q)
        J = kin_._jacobian(*frames)
        X1 = np.broadcast_to(self.twist, q.shape[:-1] + (6,))[..., None]
        square = J.shape[-1] == J.shape[-2]
        if square:
            solve = lambda b: np.linalg.solve(J, b)  # noqa: E731
            g1 = solve(X1)[..., 0]
        else:
            Jt = np.swapaxes(J, -1, -2)
            A = J @ Jt
            y = np.linalg.solve(A, X1)
            g1 = (Jt @ y)[..., 0]
        out[1] = g1
        if order == 1:
            return out
        J1, _ = kin_.rates(frames, g1)
        if square:
            g2 = solve(-(J1 @ g1[..., None]))[..., 0]
        else:
            J1t = np.swapaxes(J1, -1, -2)
            dA = J1 @ Jt + J @ J1t
            y1 = np.linalg.solve(A, -(dA @ y))
            g2 = (J1t @ y + Jt @ y1)[..., 0]
        out[2] = g2
        if order == 2:
            return out
        _, J2 = kin_.rates(frames, g1, g2)
        if square:
            out[3] = solve(-(J2 @ g1[..., None]) - 2.0 * (J1 @ g2[..., None]))[..., 0]
        else:
            J2t = np.swapaxes(J2, -1, -2)
            ddA = J2 @ Jt + 2.0 * (J1 @ J1t) + J @ J2t
            y2 = np.linalg.solve(A, -(ddA @ y) - 2.0 * (dA @ y1))
            out[3] = (J2t @ y + 2.0 * (J1t @ y1) + Jt @ y2)[..., 0]
        return out

    # ------------------------------------------------------------------ evaluation
    def derivatives(self, s, order=3) -> np.ndarray:
        """``(order + 1, N, dof)``: g and its derivatives up to ``order`` at ``s`` ``(N,)`` in [0, 1]."""
        s = np.asarray(s, dtype=float).reshape(-1)
        if not (0 <= order <= 3):
            raise ValueError(f"order must be 0, 1, 2 or 3, got {order}")
        if s.size and not (np.all(np.isfinite(s)) and s.min() >= -S_TOL and s.max() <= 1.0 + S_TOL):
            raise ValueError(f"path parameters must lie in [0, 1], got [{s.min()}, {s.max()}]")
        s = np.clip(s, 0.0, 1.0)
        out = np.empty((order + 1, s.size, self.dof))
        for a in range(0, s.size, CHUNK):
            out[:, a:a + CHUNK] = self._evaluate(s[a:a + CHUNK], order)
        return out

    def __call__(self, s, order=0):
        scalar = np.ndim(s) == 0
        s = np.atleast_1d(np.asarray(s, dtype=float))
        # Callers (section5, dynamic_timing) ask order 0..3 at the same s one after another:
        # the last evaluation is kept, so the IK of the stencil is solved once for all four.
        last = self._last
        if last is not None and last[0].shape == s.shape and last[1] >= order and np.array_equal(last[0], s):
            g = last[2][order]
        else:
            d = self.derivatives(s, 3 if order > 0 else 0)
            self._last = (s.copy(), d.shape[0] - 1, d)
            g = d[order]
        return g[0] if scalar else g

    def check_joints(self, q, where=None):
        """Raise IKError naming the first of the joint vectors ``q`` ``(m, n)`` on this path that
        comes near a singularity or leaves the joint limits (the check grid's test)."""
        kin.check_path_joints(q, self.table, self.configuration, where=where)

    def fkine(self, q) -> np.ndarray:
        return kin.fkine(q, self.table)

    def line_error(self, q) -> np.ndarray:
        """Distance (m) of the tool point FK(q) (m, n) from the segment."""
        p = self.fkine(np.atleast_2d(q))[:, :3, 3]
        a, b = self.p0, self.p1
        L2 = float(np.dot(b - a, b - a))
        u = np.clip((p - a) @ (b - a) / L2, 0.0, 1.0) if L2 > 0 else np.zeros(len(p))
        return np.linalg.norm(p - (a + u[:, None] * (b - a)), axis=1)


_TWO_PI = 2.0 * np.pi


def _wrap_small(x):
    # x modulo 2 pi into [-pi, pi], exact for |x| < pi (wrap_angle adds pi first, which rounds a small x).
    return x - _TWO_PI * np.round(x / _TWO_PI)
