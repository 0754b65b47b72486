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

Construction solves the IK once on a check grid of the whole segment and
refuses the path (IKError, naming where) if a point is out of reach, outside
the joint limits, near a singularity (``kinematics.SINGULAR_TOL``) or if the
IK jumps between neighbouring grid points (a singularity crossed between
them). The grid's spacing is a third of the difference step, so the stencil
points of every grid point are grid points: the derivatives on the grid
(``grid``) cost no further IK.

Derivatives are central differences in ``s`` with step ``FD_STEP`` (points
``s + k h``, ``|k| <= 3``, the line extended by ``3 h`` beyond its ends for
them): g' and g'' of 6th order, g''' of 4th; round-off ~1e-16 / h^k. g' and g''
must agree with g far below 1e-9: a controller that interpolates (q, q', q'')
samples a fraction of a millisecond apart reads their disagreement as jerk.
Evaluation works in chunks of ``CHUNK`` points so the working memory stays
bounded for any number of points.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import kinematics as kin

FD_STEP = 2.5e-3
# Check grid: s = k / CHECK_INTERVALS, k = 0..CHECK_INTERVALS; FD_STEP is GRID_PER_STEP grid steps.
GRID_PER_STEP = 3
CHECK_INTERVALS = 1200
assert abs(GRID_PER_STEP / CHECK_INTERVALS - FD_STEP) < 1e-15
# No joint may move more than this between neighbouring grid points (else the
# fixed-configuration IK went through a singularity between them).
MAX_STEP = 0.1
# A line shorter than this (m) turning by less than this (rad) is the start itself: at rest, not
# the difference stencils' round-off (which would give a T_min of microseconds).
POINT_TOL = 1e-12
# Rounding of a time law's sigma beyond [0, 1] that is accepted (and clipped).
S_TOL = 1e-12
# Path points per IK batch (each with its 7 stencil poses): bounds the temporaries for any N.
CHUNK = 4096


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
    protocol, the joint image by continuation from the start with analytic derivatives).

    ``q_start`` (6,) are the start's joint angles: they fix the configuration
    (unless ``configuration`` is given) and the 2 pi branch; ``g`` returns
    absolute angles continuous from them. Raises IKError / ValueError as the
    module docstring says.

    Attributes: ``configuration``, ``path_length`` (m, of the tool point's
    segment), ``rotation_angle`` (rad, of the slerp), ``dof``,
    ``path_interval`` ([0, 1]), ``s_grid`` (the check grid ``(K,)``) and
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
        self._set_line(T0, T1, 6)
        self._solve_grid()

    def _set_line(self, T0, T1, dof):
        self.T_start, self.T_goal = T0, T1
        self.p0, self.p1 = T0[:3, 3].copy(), T1[:3, 3].copy()
        self._R0 = Rotation.from_matrix(T0[:3, :3])
        # Slerp written as R0 exp(s w): identical on [0, 1], and defined slightly
        # outside it, which the difference stencils at the ends need.
        self._w = (self._R0.inv() * Rotation.from_matrix(T1[:3, :3])).as_rotvec()
        self.path_length = float(np.linalg.norm(self.p1 - self.p0))
        self.rotation_angle = float(np.linalg.norm(self._w))
        self._R0m = self._R0.as_matrix()
        k = self._w / self.rotation_angle if self.rotation_angle > 0 else np.zeros(3)
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        self._R0K, self._R0K2 = self._R0m @ K, self._R0m @ K @ K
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

    def _extension_error(self):
        return kin.IKError(
            f"the line extended by {3 * FD_STEP:g} of its length beyond its ends (for the derivative "
            "stencil) leaves the reach: the goal or start is at the reach boundary")

    def _solve_grid(self):
        M, r = CHECK_INTERVALS, GRID_PER_STEP
        k = np.arange(-3 * r, M + 3 * r + 1)
        s_ext = k / M
        i0, i1 = 3 * r, 3 * r + M  # s = 0 and s = 1
        q_p, reach = kin.ikine_all(self.pose(s_ext), self.table, q_ref=self.q_start, configuration=self._conf)
        if not reach[i0:i1 + 1].all():
            j = i0 + int(np.argmin(reach[i0:i1 + 1]))
            T = self.pose(s_ext[j])
            raise kin.IKError(f"at {self._where(s_ext[j])}: {kin.reach_message(T, self.table, 'the pose')}")
        if not reach.all():
            raise self._extension_error()
        # Unwrap continuously from q_start, forwards over [0, 1 + 3h] and backwards over [-3h, 0).
        q = np.empty_like(q_p)
        fwd = kin.wrap_angle(np.diff(np.vstack([self.q_start, q_p[i0:]]), axis=0))
        q[i0:] = self.q_start + np.cumsum(fwd, axis=0)
        back = kin.wrap_angle(np.diff(q_p[i0::-1], axis=0))
        q[:i0] = (q[i0] + np.cumsum(back, axis=0))[::-1]
        inner = q[i0:i1 + 1]
        s = s_ext[i0:i1 + 1]
        kin.check_path_joints(inner, self.table, self.configuration, where=lambda j: self._where(s[j]))
        jump = np.abs(np.diff(inner, axis=0))
        if jump.max() > MAX_STEP:
            j, n = np.unravel_index(np.argmax(jump), jump.shape)
            raise kin.IKError(f"at {self._where(s[j])}: joint {n + 1} jumps {np.rad2deg(jump[j, n]):.1f} deg "
                              f"between neighbouring path points: configuration {self.configuration} "
                              "passes a singularity")
        # g(s + m h) - g(s) on the grid from the principal angles (exact differences).
        d = [_wrap_small(q_p[i0 + m * r:i1 + 1 + m * r] - q_p[i0:i1 + 1]) for m in range(-3, 4)]
        self.s_grid = s
        self.grid = np.stack([inner, *_stencil(d, FD_STEP)])
        if self.is_point:  # the start is the goal: exactly at rest (not the stencil's round-off)
            self.grid[1:] = 0.0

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

    def _evaluate(self, s, order):
        # The 2 pi branch: the one nearest the grid's continuous angles (neighbours are < MAX_STEP apart).
        ref = np.column_stack([np.interp(s, self.s_grid, self.grid[0, :, j]) for j in range(self.dof)])
        if order == 0:
            q_p, _ = kin.ikine_all(self.pose(s), self.table, q_ref=ref, configuration=self._conf)
            return (ref + _wrap_small(q_p - ref))[None]
        k = np.arange(-3, 4)
        q_st, reach = kin.ikine_all(self.pose(s[None, :] + FD_STEP * k[:, None]), self.table, q_ref=ref,
                                    configuration=self._conf)  # (7, N, 6); q_st[3] is at s itself
        if not reach.all():
            raise self._extension_error()
        q = ref + _wrap_small(q_st[3] - ref)
        d = _wrap_small(q_st - q_st[3])  # g(s + m h) - g(s): exact differences of nearby angles
        if self.is_point:
            d[:] = 0.0
        return np.stack([q, *_stencil(d, FD_STEP)])[:order + 1]


_TWO_PI = 2.0 * np.pi


def _wrap_small(x):
    # x modulo 2 pi into [-pi, pi], exact for |x| < pi (wrap_angle adds pi first, which rounds a small x).
    return x - _TWO_PI * np.round(x / _TWO_PI)


def _stencil(d, h):
    """g', g'', g''' from ``d[3 + m] = g(s + m h) - g(s)``, m = -3..3: central differences
    of 6th order for g' and g'' (all seven points), of 4th order for g'''."""
    m3, m2, m1, _, p1, p2, p3 = d
    g1 = (p3 - 9 * p2 + 45 * p1 - 45 * m1 + 9 * m2 - m3) / (60 * h)
    g2 = (2 * p3 - 27 * p2 + 270 * p1 + 270 * m1 - 27 * m2 + 2 * m3) / (180 * h**2)
    g3 = (-p3 + 8 * p2 - 13 * p1 + 13 * m1 - 8 * m2 + m3) / (8 * h**3)
    return g1, g2, g3
