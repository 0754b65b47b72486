"""The paper's Section 6 Cartesian baselines: a straight line in task space.

The tool point moves on the segment from the start pose's position to the
goal's; the orientation follows the slerp between the two rotations
(constant in the paper's move). A path parameter ``sigma(t)`` in [0, 1]
drives both:

- ``cartesian_triangular``: ``sigma`` is the bang-bang jerk profile of
  Section 3 with S = 1 (``profiles.minmax_jerk``): rest to rest, the path
  acceleration a triangle wave;
- ``cartesian_constant_velocity``: ``sigma = t / T``, constant speed ``L / T``;
  the velocity jumps at both ends.

Joints follow by closed-form IK in one configuration (the start's) at every
sample, ``q = g(sigma(t))``, and the chain rule gives their derivatives.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from . import kinematics as kin
from .profiles import Samples, minmax_jerk

CARTESIAN_TRIANGULAR = "cartesian_triangular"
CARTESIAN_CONSTANT_VELOCITY = "cartesian_constant_velocity"
CARTESIAN_KINDS = (CARTESIAN_TRIANGULAR, CARTESIAN_CONSTANT_VELOCITY)

# Central-difference step in sigma for g', g'', g''' (4th-order stencils over
# sigma +- 3h; the line is extended by 3h beyond its ends for them). See
# cartesian_samples for the accuracy.
FD_STEP = 2.5e-3
# The whole segment is also checked on this many sigma points (plus the
# samples): reach, limits, singularity margins, and no joint jumping more than
# MAX_STEP rad between neighbouring points (a jump means the fixed-configuration
# IK went through a singularity between two points).
CHECK_POINTS = 1001
MAX_STEP = 0.1
# Grid for cartesian_t_min (4k+1 points, so T/4, T/2, 3T/4 are on it).
T_MIN_POINTS = 4001


def _check_kind(kind):
    if kind not in CARTESIAN_KINDS:
        raise ValueError(f"unknown Cartesian kind {kind!r}; known: {', '.join(CARTESIAN_KINDS)}")


def _backward_difference(x, t):
    # Rest before the first sample, then (x_k - x_{k-1}) / (t_k - t_{k-1}).
    out = np.zeros_like(x)
    out[1:] = np.diff(x) / np.diff(t)
    return out


def path_parameter(kind, T, t):
    """``(sigma, sigma', sigma'', sigma''')`` at times ``t`` ``(m,)`` for duration ``T``.

    ``cartesian_triangular``: exact, ``profiles.minmax_jerk(1, T, t)``.

    ``cartesian_constant_velocity``: ``sigma = clip(t / T, 0, 1)``;
    ``sigma' = 1 / T`` for 0 < t < T and 0 at and outside the ends (so the
    samples at t = 0 and t = T are at rest, and the velocity is ``1 / T``
    from the first sample after 0 up to the one before T). Its derivatives
    are Dirac impulses; on the sample grid they are the backward differences
    over one sample period: ``sigma''`` is ``+1 / (T dt)`` at the first
    sample after 0 and ``-1 / (T dt)`` at the sample t = T (zero elsewhere;
    each has the area 1/T of the velocity step), and ``sigma'''`` is the
    backward difference of that (a +/- doublet). ``t`` must then be strictly
    increasing.
    """
    _check_kind(kind)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if not (np.isfinite(T) and T > 0):
        raise ValueError(f"duration T must be a positive number, got {T}")
    if kind == CARTESIAN_TRIANGULAR:
        s = minmax_jerk(np.ones(1), T, t)
        # Exact ends (phase III's polynomial gives 1 - 1e-15 at t = T).
        sigma = np.where(t >= T, 1.0, np.where(t <= 0, 0.0, s.q[:, 0]))
        return sigma, s.qd[:, 0], s.qdd[:, 0], s.qddd[:, 0]
    if np.any(np.diff(t) <= 0):
        raise ValueError("cartesian_constant_velocity needs strictly increasing sample times t")
    sigma = np.clip(t / T, 0.0, 1.0)
    sd = np.where((t > 0) & (t < T), 1.0 / T, 0.0)
    sdd = _backward_difference(sd, t)
    return sigma, sd, sdd, _backward_difference(sdd, t)


def _segment(T_start, T_goal):
    """Pose along the line as a function of sigma (any real: extends beyond [0, 1]), and its length."""
    p0, p1 = T_start[:3, 3], T_goal[:3, 3]
    R0 = Rotation.from_matrix(T_start[:3, :3])
    # Slerp written as R0 exp(sigma w): identical on [0, 1], and defined
    # slightly outside it, which the difference stencils need.
    w = (R0.inv() * Rotation.from_matrix(T_goal[:3, :3])).as_rotvec()

    def pose(sigma):
        sigma = np.asarray(sigma, dtype=float)
        T = np.zeros(sigma.shape + (4, 4))
        R = R0 * Rotation.from_rotvec(sigma.reshape(-1, 1) * w)
        T[..., :3, :3] = R.as_matrix().reshape(sigma.shape + (3, 3))
        T[..., :3, 3] = p0 + sigma[..., None] * (p1 - p0)
        T[..., 3, 3] = 1.0
        return T

    return pose, float(np.linalg.norm(p1 - p0))


def _setup(T_start, T_goal, q_start, table, configuration):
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
    q_conf = kin.ikine_all(T0, table, q_ref=q_start)[0][kin.CONFIGURATIONS.index(conf)]
    if np.abs(kin.wrap_angle(q_conf - q_start)).max() > 1e-4:
        raise ValueError(f"q_start is in configuration {kin.configuration_of(q_start, table)}, "
                         f"not the requested {conf}")
    return T0, T1, q_start, conf


def _line_ik(pose, sigma, table, conf, q_start, p0, p1):
    """IK of the line at ``sigma`` (m,), checked on the whole segment; returns q (m, 6)."""
    s_all = np.concatenate([np.linspace(0.0, 1.0, CHECK_POINTS), sigma])
    order = np.argsort(s_all, kind="stable")
    s_sorted = s_all[order]

    def where(k):
        p = p0 + s_sorted[k] * (p1 - p0)
        return f"sigma = {s_sorted[k]:.4f} of the line (p = ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}))"

    q_sorted = kin.ikine_path(pose(s_sorted), table, conf, q_start, where=where)
    jump = np.abs(np.diff(q_sorted, axis=0))
    if jump.size and jump.max() > MAX_STEP:
        k, j = np.unravel_index(np.argmax(jump), jump.shape)
        raise kin.IKError(f"at {where(k)}: joint {j + 1} jumps {np.rad2deg(jump[k, j]):.1f} deg between "
                          f"neighbouring path points: configuration {conf} passes a singularity")
    q = np.empty_like(q_sorted)
    q[order] = q_sorted
    return q[CHECK_POINTS:]


def cartesian_samples(kind, T_start, T_goal, q_start, T, t, table, configuration=None) -> Samples:
    """Joint samples of the Cartesian baseline ``kind``, duration ``T``, at times ``t`` ``(m,)``.

    ``q_start`` are the start's joint angles (they fix the configuration
    unless ``configuration`` is given, and the 2 pi branch). Returns
    ``Samples`` with ABSOLUTE joint angles ``q`` ``(m, 6)`` and ``qd, qdd, qddd``.

    Derivatives: ``q = g(sigma)`` with ``g`` the analytic IK of the line, and
    ``qd = g' s'``, ``qdd = g'' s'^2 + g' s''``,
    ``qddd = g''' s'^3 + 3 g'' s' s'' + g' s'''`` with ``s`` from
    ``path_parameter`` (so for constant velocity the end impulses appear as
    described there). ``g', g'', g'''`` are 4th-order central differences in
    sigma with step ``h = FD_STEP = 2.5e-3`` (points sigma + k h, |k| <= 3;
    truncation O(h^4), round-off ~1e-16 / h^k). Against step-halving
    (Richardson) estimates on the Section 6 move their error relative to
    their peak is about 1e-9 (g'), 3e-9 (g''), 3e-8 (g''').

    Raises IKError if any sample, or any of CHECK_POINTS points of the
    segment, is out of reach, outside the joint limits or near a
    singularity (``kinematics.SINGULAR_TOL``), or if the IK jumps (a
    singularity crossed between points).
    """
    _check_kind(kind)
    T0, T1, q_start, conf = _setup(T_start, T_goal, q_start, table, configuration)
    sigma, sd, sdd, sddd = path_parameter(kind, T, t)
    pose, _ = _segment(T0, T1)
    q = _line_ik(pose, sigma, table, conf, q_start, T0[:3, 3], T1[:3, 3])
    g1, g2, g3 = _ik_derivatives(pose, sigma, q, table, conf)
    sd, sdd, sddd = sd[:, None], sdd[:, None], sddd[:, None]
    return Samples(q, g1 * sd, g2 * sd**2 + g1 * sdd, g3 * sd**3 + 3 * g2 * sd * sdd + g1 * sddd)


def _ik_derivatives(pose, sigma, q, table, conf):
    h = FD_STEP
    k = np.arange(-3, 4)
    Ts = pose(sigma[None, :] + h * k[:, None])  # (7, m, 4, 4)
    q_all, reach = kin.ikine_all(Ts, table, q_ref=q)
    i = kin.CONFIGURATIONS.index(conf)
    if not reach[..., i].all():
        raise kin.IKError(f"the line extended by {3 * h:g} of its length beyond its ends (for the "
                          "derivative stencil) leaves the reach: the goal or start is at the reach boundary")
    g = q + kin.wrap_angle(q_all[..., i, :] - q)  # same 2 pi branch as q
    m3, m2, m1, _, p1, p2, p3 = g
    g1 = (-p2 + 8 * p1 - 8 * m1 + m2) / (12 * h)
    g2 = (-p2 + 16 * p1 - 30 * q + 16 * m1 - m2) / (12 * h**2)
    g3 = (-p3 + 8 * p2 - 13 * p1 + 13 * m1 - 8 * m2 + m3) / (8 * h**3)
    return g1, g2, g3


def cartesian_t_min(kind, T_start, T_goal, q_start, table, configuration=None):
    """Minimum duration ``(t_min, t_min_per_joint (6,))`` from the table's v_max, a_max.

    Exact time scaling: the path profile is fixed in s = t / T, so peak
    |qd_i| = V_i / T and peak |qdd_i| = A_i / T^2, with V_i, A_i the peaks at
    T = 1 (sampled on T_MIN_POINTS points). Per joint
    ``t_i = max(V_i / v_max_i, sqrt(A_i / a_max_i))``; ``t_min = max_i t_i``.
    ``cartesian_constant_velocity``: its acceleration is an impulse at both
    ends for every T, so no duration meets an acceleration limit; only the
    velocity limits count (``t_i = V_i / v_max_i``).
    """
    _check_kind(kind)
    t = np.linspace(0.0, 1.0, T_MIN_POINTS)
    s = cartesian_samples(kind, T_start, T_goal, q_start, 1.0, t, table, configuration)
    per_joint = np.abs(s.qd).max(0) / table.v_max
    if kind == CARTESIAN_TRIANGULAR:
        per_joint = np.maximum(per_joint, np.sqrt(np.abs(s.qdd).max(0) / table.a_max))
    return float(per_joint.max()), per_joint
