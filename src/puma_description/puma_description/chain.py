"""Kinematics of a robot's chain from its URDF: FK, the geometric Jacobian and its first two
derivatives along a motion, vectorised over any leading axes (numpy; Pinocchio computes the
same per configuration, and ``test_chain.py`` holds these to it).

Frames: everything is in ``base_link``; the Jacobian maps joint rates to the tip's twist
``[v; w]`` (the linear velocity of the tip point, then the angular velocity, both in
``base_link``: Pinocchio's LOCAL_WORLD_ALIGNED). Along a motion ``q(s)`` with ``q' = v`` and
``q'' = a``, ``J' = dJ/ds`` and ``J'' = d2J/ds2`` come from the joint axes and points and
their rates (sums over the joints below each one, as cumulative sums), so the path's
``g'``, ``g''``, ``g'''`` follow from the Jacobian and its derivatives, not from difference
stencils.

Revolute (and continuous) joints only: the robot loader refuses prismatic chain joints.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation


def _skew(k):
    return np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])


def _cross(a, b):
    """``np.cross`` over the last axis (3), without its axis juggling (it dominated the rates)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _excl_cumsum(x):
    """Sums over the joints below each index (axis -2): ``out[..., i, :] = sum_{k<i} x[..., k, :]``."""
    out = np.cumsum(x, axis=-2)
    out = np.roll(out, 1, axis=-2)
    out[..., 0, :] = 0.0
    return out


class ChainKinematics:
    """FK and Jacobians of ``robot``'s chain (a :class:`puma_description.robot.Robot`)."""

    def __init__(self, robot):
        self.robot = robot
        self.n = robot.n
        self._origins = np.stack([j.origin for j in robot.chain])  # (n, 4, 4)
        self._axes = np.stack([j.axis for j in robot.chain])  # (n, 3)
        self._tip = robot.tip_offset
        # Rodrigues per joint: R(q) = I + sin q K + (1 - cos q) K^2 (K, K^2 and I + K^2 once).
        self._K = np.stack([_skew(k) for k in self._axes])
        self._IK2 = np.eye(3) + self._K @ self._K
        self._K2 = self._K @ self._K
        self._pin = None

    @classmethod
    def from_dh(cls, a, d, alpha, offset, tool_xyz=(0.0, 0.0, 0.0)):
        """The chain of a standard-DH table, ``A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
        then the tool translation ``tool_xyz`` in the last frame: the closed form's own FK, so its
        Jacobian and rates are the derivatives of the positions that closed form inverts. Every
        joint turns about its frame's z, placed by the previous link's fixed part. No URDF behind
        it, so no Pinocchio: :meth:`fk_jacobian_one` is the URDF robot's."""
        from types import SimpleNamespace

        def link(off, d_, a_, al):
            co, so, ca, sa = math.cos(off), math.sin(off), math.cos(al), math.sin(al)
            return np.array([[co, -so * ca, so * sa, a_ * co], [so, co * ca, -co * sa, a_ * so],
                             [0.0, sa, ca, d_], [0.0, 0.0, 0.0, 1.0]])

        links = [link(*x) for x in zip(*(np.asarray(v, dtype=float) for v in (offset, d, a, alpha)))]
        tool = np.eye(4)
        tool[:3, 3] = np.asarray(tool_xyz, dtype=float)
        z = np.array([0.0, 0.0, 1.0])
        joints = tuple(SimpleNamespace(origin=o, axis=z) for o in [np.eye(4)] + links[:-1])
        return cls(SimpleNamespace(n=len(links), chain=joints, tip_offset=links[-1] @ tool))

    # ------------------------------------------------------------------ positions
    def frames(self, q):
        """``(T_tip (..., 4, 4), z (..., n, 3) joint axes, p (..., n, 3) joint points)`` in base_link."""
        q = np.asarray(q, dtype=float)
        if q.shape[-1] != self.n:
            raise ValueError(f"joint vectors need {self.n} values, got shape {q.shape}")
        lead = q.shape[:-1]
        R = np.broadcast_to(np.eye(3), lead + (3, 3))
        p = np.zeros(lead + (3,))
        z = np.empty(lead + (self.n, 3))
        pts = np.empty(lead + (self.n, 3))
        rows = lead + (3, 3)
        # R @ M for a constant M as one (N*3, 3) @ (3, 3) product (a batched matmul of 3x3
        # blocks costs a call per block); a loop over joints (<= 7), every configuration at once.
        right = lambda R, M: (R.reshape(-1, 3) @ M).reshape(rows)  # noqa: E731
        for i in range(self.n):
            O = self._origins[i]
            p = p + R @ O[:3, 3]
            R = right(R, O[:3, :3])
            z[..., i, :] = R @ self._axes[i]
            pts[..., i, :] = p
            qi = q[..., i, None, None]
            R = right(R, self._IK2[i]) + np.sin(qi) * right(R, self._K[i]) - np.cos(qi) * right(R, self._K2[i])
        T = np.zeros(lead + (4, 4))
        T[..., :3, :3] = right(R, self._tip[:3, :3])
        T[..., :3, 3] = p + R @ self._tip[:3, 3]
        T[..., 3, 3] = 1.0
        return T, z, pts

    def fkine(self, q) -> np.ndarray:
        """Tip poses ``(..., 4, 4)`` in base_link."""
        return self.frames(q)[0]

    def fk_jacobian_one(self, q):
        """``(T (4, 4), J (6, n))`` of one configuration through Pinocchio (C++; the sequential
        callers' fast path; the same numbers as :meth:`frames` to round-off)."""
        import pinocchio as pin

        if self._pin is None:
            model = self.robot.pin_model()
            data = model.createData()
            fid = model.getFrameId(self.robot.tip_link)
            pin.framesForwardKinematics(model, data, np.zeros(model.nq))
            base = data.oMf[model.getFrameId(self.robot.base_link)].homogeneous
            self._pin = (model, data, fid, np.linalg.inv(base), base[:3, :3].T.copy())
        model, data, fid, base_inv, Rb = self._pin
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED)
        T = base_inv @ data.oMf[fid].homogeneous
        J[:3] = Rb @ J[:3]
        J[3:] = Rb @ J[3:]
        return T, J

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian ``(..., 6, n)``: rows ``[v; w]`` of the tip in base_link."""
        T, z, p = self.frames(q)
        return self._jacobian(T, z, p)

    @staticmethod
    def _jacobian(T, z, p):
        r = T[..., None, :3, 3] - p
        return np.concatenate([_cross(z, r), z], axis=-1).swapaxes(-1, -2)

    # ------------------------------------------------------------------ rates
    def derivatives(self, q, v, a=None):
        """``(T, J, J', J'')`` at ``q`` moving with ``q' = v`` and ``q'' = a`` (``J''`` only
        when ``a`` is given, else None); shapes ``(..., 4, 4)``, ``(..., 6, n)``."""
        frames = self.frames(q)
        return (frames[0], self._jacobian(*frames)) + self.rates(frames, v, a)

    def rates(self, frames, v, a=None):
        """``(J', J'')`` from ``frames(q)`` (see :meth:`derivatives`; ``J''`` None without ``a``)."""
        T, z, p = frames
        v = np.asarray(v, dtype=float)[..., :, None]
        pe = T[..., None, :3, 3]
        vz = v * z
        w = _excl_cumsum(vz)  # angular velocity of the link each axis is fixed in
        w_e = vz.sum(axis=-2, keepdims=True)
        zd = _cross(w, z)
        c = _excl_cumsum(_cross(vz, p))
        pd = _cross(w, p) - c  # velocity of each joint point
        pd_e = _cross(w_e, pe) - c[..., -1:, :] - _cross(vz[..., -1:, :], p[..., -1:, :])
        r, rd = pe - p, pd_e - pd
        J1 = np.concatenate([_cross(zd, r) + _cross(z, rd), zd], axis=-1).swapaxes(-1, -2)
        if a is None:
            return J1, None
        a = np.asarray(a, dtype=float)[..., :, None]
        u = a * z + v * zd  # d/ds of v_k z_k
        wd = _excl_cumsum(u)
        wd_e = u.sum(axis=-2, keepdims=True)
        zdd = _cross(wd, z) + _cross(w, zd)
        d = _cross(u, p)
        e = _cross(vz, pd)
        dd, ee = _excl_cumsum(d), _excl_cumsum(e)
        pdd = _cross(wd, p) - dd + _cross(w, pd) - ee
        pdd_e = (_cross(wd_e, pe) - d.sum(axis=-2, keepdims=True) + _cross(w_e, pd_e)
                 - e.sum(axis=-2, keepdims=True))
        rdd = pdd_e - pdd
        J2 = np.concatenate([_cross(zdd, r) + 2.0 * _cross(zd, rd) + _cross(z, rdd), zdd],
                            axis=-1).swapaxes(-1, -2)
        return J1, J2


def rotation_log(R) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` of rotation matrices ``(..., 3, 3)``: the skew part's closed
    form away from pi (angle < ``LOG_NEAR_PI``), scipy's general one near it."""
    w = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], axis=-1)
    c = np.clip(0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0), -1.0, 1.0)
    s = 0.5 * np.linalg.norm(w, axis=-1)
    th = np.arctan2(s, c)
    # theta / (2 sin theta), its series below 1e-4 (exact to round-off there)
    f = np.where(th < 1e-4, 0.5 + th * th / 12.0, th / (2.0 * np.where(s > 0, s, 1.0)))
    out = f[..., None] * w
    near = th > LOG_NEAR_PI
    if np.any(near):
        out[near] = Rotation.from_matrix(R[near]).as_rotvec()
    return out


LOG_NEAR_PI = 3.0


def pose_error_one(T_goal, T) -> np.ndarray:
    """:func:`pose_error` of one pose pair, with scalar arithmetic (the sequential callers')."""
    E = (T_goal[:3, :3] @ T[:3, :3].T).tolist()
    wx, wy, wz = E[2][1] - E[1][2], E[0][2] - E[2][0], E[1][0] - E[0][1]
    s = 0.5 * math.sqrt(wx * wx + wy * wy + wz * wz)
    c = min(1.0, max(-1.0, 0.5 * (E[0][0] + E[1][1] + E[2][2] - 1.0)))
    th = math.atan2(s, c)
    e = np.empty(6)
    e[:3] = T_goal[:3, 3] - T[:3, 3]
    if th > LOG_NEAR_PI:
        e[3:] = Rotation.from_matrix(np.asarray(E)).as_rotvec()
    else:
        f = 0.5 + th * th / 12.0 if th < 1e-4 else th / (2.0 * s)
        e[3:] = (f * wx, f * wy, f * wz)
    return e


def pose_error(T_goal, T) -> np.ndarray:
    """``(..., 6)``: ``[p_goal - p; log(R_goal R^T)]`` in base_link (the twist that reaches
    ``T_goal`` from ``T`` to first order, in the Jacobian's frame)."""
    e = np.empty(np.broadcast_shapes(np.shape(T_goal), np.shape(T))[:-2] + (6,))
    e[..., :3] = T_goal[..., :3, 3] - T[..., :3, 3]
    e[..., 3:] = rotation_log(T_goal[..., :3, :3] @ np.swapaxes(T[..., :3, :3], -1, -2))
    return e


def min_norm_solve(J, b):
    """``x = J^T (J J^T)^-1 b`` (``J (..., 6, n)``, n >= 6): the least-norm solution of
    ``J x = b``; for a square J, ``J^-1 b``."""
    if J.shape[-1] == J.shape[-2]:
        return np.linalg.solve(J, b[..., None])[..., 0]
    y = np.linalg.solve(J @ np.swapaxes(J, -1, -2), b[..., None])
    return (np.swapaxes(J, -1, -2) @ y)[..., 0]
