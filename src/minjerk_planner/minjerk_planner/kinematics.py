"""Closed-form PUMA 560 kinematics (Paul, Shimano & Mayer 1981), ROS-free.

Standard DH from the one table (``puma_description.load_table()``):
``T(i-1, i) = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, Corke's zero
pose, base frame at the shoulder. The tool frame is the flange translated by
``table.tool_xyz`` (zero in the suite: the tool point is the wrist centre).
Everything is vectorised over leading dimensions: ``q`` is ``(..., 6)``, a
pose ``T`` is ``(..., 4, 4)``.

Configurations follow Corke's ``Puma560.ikine_a`` labels (its letters
l/r, u/d, n/f), so roboticstoolbox-python is an oracle for them too:

- ``right``: wrist centre on the +x1 side, ``X = a2 c2 + a3 c23 - d4 s23 >= 0``
  (``q1 = atan2(py, px) + asin(d3 / r)``), ``left``: ``X < 0``;
- ``up``: ``X v <= 0`` with ``v = a3 s3 + d4 c3`` (the elbow above the
  shoulder-wrist line), ``down`` otherwise;
- ``noflip``: ``sin q5 <= 0``, ``flip``: ``sin q5 > 0``
  (``R36 = Rz(q4) Ry(-q5) Rz(q6)``; flipping adds pi to q4 and q6, negates q5).

``ikine_all`` returns principal angles in [-pi, pi); ``wrap_to_limits`` moves
them to the 2 pi-equivalent inside the joint limits (joint 6 spans +-266 deg,
so there the choice needs a reference).
"""
from __future__ import annotations

import itertools

import weakref

import numpy as np

ARM_WORDS = ("right", "left")
ELBOW_WORDS = ("up", "down")
WRIST_WORDS = ("noflip", "flip")
CONFIGURATIONS = tuple(" ".join(w) for w in itertools.product(ARM_WORDS, ELBOW_WORDS, WRIST_WORDS))
# Signs per configuration, in CONFIGURATIONS order: arm +1 right, elbow +1 up, wrist +1 flip.
_ARM = np.array([1.0 if c.startswith("right") else -1.0 for c in CONFIGURATIONS])
_ELBOW = np.array([1.0 if " up " in c else -1.0 for c in CONFIGURATIONS])
_FLIP = np.array([1.0 if c.endswith(" flip") else -1.0 for c in CONFIGURATIONS])
_LETTERS = {"r": "right", "l": "left", "u": "up", "d": "down", "n": "noflip", "f": "flip"}

# Below this |sin q5| (i.e. sqrt(R36[0,2]^2 + R36[1,2]^2)) q4 is numerically
# undetermined; we keep q4 at the reference. The orientation error this can
# cause is at most the same 1e-10.
WRIST_SINGULAR_EPS = 1e-10
# Default margins of singularity_margins() below which a path "passes a singularity".
SINGULAR_TOL = np.array([1e-3, 1e-3, 1e-3])
_TWO_PI = 2.0 * np.pi


class IKError(ValueError):
    """No inverse-kinematics solution; the message says what and why."""


def parse_configuration(s) -> str:
    """Normalise a configuration, e.g. ``"Up, right noflip"`` or Corke's ``"run"``.

    Returns the canonical ``"<left|right> <up|down> <flip|noflip>"`` string.
    """
    allowed = f"one each of {'/'.join(ARM_WORDS)}, {'/'.join(ELBOW_WORDS)}, {'/'.join(WRIST_WORDS)}"
    if not isinstance(s, str):
        raise ValueError(f"configuration must be a string with {allowed}, got {s!r}")
    words = s.lower().replace(",", " ").replace("_", " ").replace("-", " ").split()
    if len(words) == 1 and len(words[0]) == 3 and set(words[0]) <= set(_LETTERS):
        words = [_LETTERS[c] for c in words[0]]  # Corke's letter code
    picked = []
    for group in (ARM_WORDS, ELBOW_WORDS, WRIST_WORDS):
        hits = [w for w in words if w in group]
        if len(hits) != 1:
            raise ValueError(f"bad configuration {s!r}: need {allowed} (e.g. 'right up noflip')")
        picked.append(hits[0])
    unknown = [w for w in words if w not in ARM_WORDS + ELBOW_WORDS + WRIST_WORDS]
    if unknown or len(words) != 3:
        raise ValueError(f"bad configuration {s!r}: unknown or repeated words {unknown}; need {allowed}")
    return " ".join(picked)


_CHECKED: dict = {}  # id(table) -> weakref: each table is checked once, not on every IK call


def _check_table(table):
    ref = _CHECKED.get(id(table))
    if ref is not None and ref() is table:
        return
    _check_table_structure(table)
    _CHECKED[id(table)] = weakref.ref(table)


def _check_table_structure(table):
    # The closed form needs the PUMA's structure: spherical wrist, these twists.
    ok = (np.allclose(table.alpha, [np.pi / 2, 0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0], atol=1e-12)
          and np.allclose(table.a[[0, 3, 4, 5]], 0) and np.allclose(table.d[[1, 4]], 0)
          and table.a[1] > 0)
    if not ok:
        raise ValueError("table does not have the PUMA 560 structure the closed-form IK assumes")


_CHAINS: dict = {}  # id(table) -> (weakref, ChainKinematics)


def chain_kinematics(table):
    """The closed form's FK as a :class:`puma_description.chain.ChainKinematics` (built from the
    DH numbers, once per table): its Jacobian and rates are the derivatives of :func:`fkine`,
    which the analytic derivatives of a Cartesian path need."""
    hit = _CHAINS.get(id(table))
    if hit is not None and hit[0]() is table:
        return hit[1]
    from puma_description.chain import ChainKinematics

    _check_table(table)
    k = ChainKinematics.from_dh(table.a, table.d, table.alpha, table.offset, table.tool_xyz)
    _CHAINS[id(table)] = (weakref.ref(table), k)
    return k


def _dh(theta, a, d, alpha):
    """Link transforms ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, shape ``theta.shape + (4, 4)``."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    A = np.zeros(np.shape(theta) + (4, 4))
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2], A[..., 0, 3] = ct, -st * ca, st * sa, a * ct
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2], A[..., 1, 3] = st, ct * ca, -ct * sa, a * st
    A[..., 2, 1], A[..., 2, 2], A[..., 2, 3] = sa, ca, d
    A[..., 3, 3] = 1.0
    return A


def _dh_rotation(theta, alpha):
    """The rotation blocks of ``_dh`` (the same arithmetic), shape ``theta.shape + (3, 3)``."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    A = np.zeros(np.shape(theta) + (3, 3))
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = ct, -st * ca, st * sa
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2] = st, ct * ca, -ct * sa
    A[..., 2, 1], A[..., 2, 2] = sa, ca
    return A


def wrap_angle(x):
    """Principal value in [-pi, pi)."""
    return (np.asarray(x, dtype=float) + np.pi) % _TWO_PI - np.pi


def fkine(q, table) -> np.ndarray:
    """Tool pose ``(..., 4, 4)`` for joint angles ``q`` ``(..., 6)``."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (6,):
        raise ValueError(f"q must have 6 joint angles in its last axis, got shape {q.shape}")
    A = _dh(q + table.offset, table.a, table.d, table.alpha)
    T = A[..., 0, :, :]
    for i in range(1, 6):  # 6 matrix products, each vectorised over all samples
        T = T @ A[..., i, :, :]
    T[..., :3, 3] += T[..., :3, :3] @ table.tool_xyz
    return T


def _arm_terms(theta, table):
    """X (horizontal reach of the wrist in the arm plane) and v (elbow term), from DH angles."""
    a2, a3, d4 = table.a[1], table.a[2], table.d[3]
    t2, t23 = theta[..., 1], theta[..., 1] + theta[..., 2]
    X = a2 * np.cos(t2) + a3 * np.cos(t23) - d4 * np.sin(t23)
    v = a3 * np.sin(theta[..., 2]) + d4 * np.cos(theta[..., 2])
    return X, v


def configuration_index(q, table) -> np.ndarray:
    """Index into CONFIGURATIONS of each ``q`` (``(...,)`` int), consistent with ikine_all."""
    theta = np.asarray(q, dtype=float) + table.offset
    X, v = _arm_terms(theta, table)
    left = X < 0
    down = np.where(left, -v, v) > 0  # up <=> arm_sign * v <= 0
    flip = np.sin(theta[..., 4]) > 0
    return 4 * left.astype(int) + 2 * down.astype(int) + flip.astype(int)


def configuration_of(q, table):
    """Configuration string of ``q`` (an array of strings for a batch)."""
    idx = configuration_index(q, table)
    return CONFIGURATIONS[int(idx)] if np.ndim(idx) == 0 else np.array(CONFIGURATIONS)[idx]


def singularity_margins(q, table) -> np.ndarray:
    """``(..., 3)``: shoulder |X| (m; the wrist centre's distance from the plane of
    the joint-1 and joint-2 axes, 0 when left and right meet), elbow
    |v| / sqrt(a3^2 + d4^2) (0: arm stretched or folded), wrist |sin q5|."""
    theta = np.asarray(q, dtype=float) + table.offset
    X, v = _arm_terms(theta, table)
    rho = np.hypot(table.a[2], table.d[3])
    return np.stack([np.abs(X), np.abs(v) / rho, np.abs(np.sin(theta[..., 4]))], axis=-1)


def _wrist_centre(T, table):
    T = np.asarray(T, dtype=float)
    R = T[..., :3, :3]
    # Flange origin, then back along z6 by d6, then remove the pedestal d1.
    p = T[..., :3, 3] - R @ table.tool_xyz - table.d[5] * R[..., :, 2]
    p[..., 2] -= table.d[0]
    return p, R


def _reach_geometry(pw, table):
    a2, a3, d3, d4 = table.a[1], table.a[2], table.d[2], table.d[3]
    r2 = pw[..., 0] ** 2 + pw[..., 1] ** 2
    D2 = r2 - d3**2 + pw[..., 2] ** 2  # squared shoulder-wrist distance in the arm plane
    K = (D2 - a2**2 - a3**2 - d4**2) / (2 * a2)  # = a3 c3 - d4 s3
    return r2, D2, K


def configuration_number(configuration) -> int:
    """Index into CONFIGURATIONS of a configuration string (any form parse_configuration takes) or index."""
    if isinstance(configuration, (int, np.integer)) and not isinstance(configuration, bool):
        if not 0 <= configuration < len(CONFIGURATIONS):
            raise ValueError(f"configuration index must be in 0..{len(CONFIGURATIONS) - 1}, got {int(configuration)}")
        return int(configuration)
    return CONFIGURATIONS.index(parse_configuration(configuration))


def ikine_all(T, table, q_ref=None, configuration=None):
    """All 8 closed-form solutions of the poses ``T`` ``(..., 4, 4)``, or one.

    Returns ``q`` ``(..., 8, 6)`` (principal angles, CONFIGURATIONS order, NaN
    where unreachable) and ``reachable`` ``(..., 8)`` (geometric reach only;
    joint limits are checked by ``wrap_to_limits``/``ikine``). ``T`` must be
    a rigid transform (not checked here; ``ikine`` checks). At the wrist
    singularity (|sin q5| < WRIST_SINGULAR_EPS) q4 is set to ``q_ref[..., 3]``
    (0 if None) for noflip, that plus pi for flip, and q6 takes the rest.

    With ``configuration`` (a string or an index into CONFIGURATIONS) only that
    solution is computed (the same arithmetic, one eighth of the work and
    memory): ``q`` ``(..., 6)``, ``reachable`` ``(...)``.
    """
    _check_table(table)
    if configuration is not None:
        i = configuration_number(configuration)
        q, reach = _ikine(T, table, q_ref, _ARM[i:i + 1], _ELBOW[i:i + 1], _FLIP[i:i + 1])
        return q[..., 0, :], reach[..., 0]
    return _ikine(T, table, q_ref, _ARM, _ELBOW, _FLIP)


def _ikine(T, table, q_ref, _ARM, _ELBOW, _FLIP):
    # The closed form for the configurations whose signs are given (arrays over the last axis).
    a2, a3, d3, d4 = table.a[1], table.a[2], table.d[2], table.d[3]
    rho2 = a3**2 + d4**2
    pw, R = _wrist_centre(T, table)
    r2, D2, K = _reach_geometry(pw, table)
    reach = (r2 >= d3**2 * (1 - 1e-12)) & (K**2 <= rho2 * (1 + 1e-12)) & (r2 > 0)
    Xabs = np.sqrt(np.clip(r2 - d3**2, 0, None))
    vabs = np.sqrt(np.clip(rho2 - K**2, 0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        asn = np.arcsin(np.clip(d3 / np.sqrt(r2), -1, 1))
    phi = np.arctan2(pw[..., 1], pw[..., 0])
    ex = lambda x: np.asarray(x)[..., None]  # noqa: E731  per-pose value against 8 configurations
    # Arm: X = +-sqrt(r^2 - d3^2) (right/left); elbow: v = -arm*elbow*sqrt(rho^2 - K^2).
    one = _ARM.size == 1  # one configuration: take its branch instead of computing both
    if one:
        th1 = ex(phi + asn) if _ARM[0] > 0 else ex(phi + np.pi - asn)
    else:
        th1 = np.where(_ARM > 0, ex(phi + asn), ex(phi + np.pi - asn))
    X, Y = _ARM * ex(Xabs), ex(pw[..., 2])
    v, u = -_ARM * _ELBOW * ex(vabs), ex(a2 + K)
    # [X; Y] = Rot(q2) [u; v] and [K; v] = [[a3, -d4], [d4, a3]] [c3; s3].
    th2 = np.arctan2(u * Y - v * X, u * X + v * Y)
    th3 = np.arctan2(a3 * v - d4 * ex(K), a3 * ex(K) + d4 * v)
    arm = np.stack([th1, th2, th3], axis=-1)  # (..., 8, 3)
    A = _dh_rotation(arm, table.alpha[:3])
    R03 = A[..., 0, :, :] @ A[..., 1, :, :] @ A[..., 2, :, :]
    R36 = np.swapaxes(R03, -1, -2) @ R[..., None, :, :]
    r02, r12, r22 = R36[..., 0, 2], R36[..., 1, 2], R36[..., 2, 2]
    ref4 = 0.0 if q_ref is None else ex(np.asarray(q_ref, dtype=float)[..., 3] + table.offset[3])
    singular = np.hypot(r02, r12) < WRIST_SINGULAR_EPS
    if one:
        th4 = np.arctan2(-r12, -r02) if _FLIP[0] > 0 else np.arctan2(r12, r02)
    else:
        th4 = np.where(_FLIP > 0, np.arctan2(-r12, -r02), np.arctan2(r12, r02))
    th4 = np.where(singular, ref4 + (_FLIP > 0) * np.pi, th4)
    c4, s4 = np.cos(th4), np.sin(th4)
    th5 = np.arctan2(-(c4 * r02 + s4 * r12), r22)
    c5, s5 = np.cos(th5), np.sin(th5)
    # Rz(q6) = Ry(q5) Rz(q4)^T R36: its first column gives q6.
    n00 = c4 * R36[..., 0, 0] + s4 * R36[..., 1, 0]
    n10 = -s4 * R36[..., 0, 0] + c4 * R36[..., 1, 0]
    th6 = np.arctan2(n10, c5 * n00 + s5 * R36[..., 2, 0])
    q = wrap_angle(np.concatenate([arm, np.stack([th4, th5, th6], -1)], -1) - table.offset)
    reach8 = np.broadcast_to(ex(reach), q.shape[:-1])
    q = np.where(reach8[..., None], q, np.nan)
    return q, reach8.copy()


def within_limits(q, table, tol=1e-9) -> np.ndarray:
    """True where every joint of ``q`` ``(..., 6)`` lies in [q_min, q_max] (as given, no wrapping)."""
    q = np.asarray(q, dtype=float)
    return np.all((q >= table.q_min - tol) & (q <= table.q_max + tol), axis=-1)


def _candidates(q):
    return np.asarray(q, dtype=float)[..., None] + _TWO_PI * np.arange(-2, 3)


def wrap_to_limits(q, table, q_ref=None, tol=1e-9):
    """Move each angle to its 2 pi-equivalent inside the limits nearest ``q_ref`` (default 0).

    Returns ``(q_wrapped (..., 6), ok (..., 6) bool)``; where no equivalent is
    inside the limits, ``ok`` is False and the angle is left as given.
    """
    q = np.asarray(q, dtype=float)
    ref = np.zeros(6) if q_ref is None else np.asarray(q_ref, dtype=float)
    cand = _candidates(q)
    inside = (cand >= table.q_min[:, None] - tol) & (cand <= table.q_max[:, None] + tol)
    dist = np.where(inside, np.abs(cand - np.asarray(ref)[..., None]), np.inf)
    best = np.take_along_axis(cand, np.argmin(dist, -1)[..., None], -1)[..., 0]
    ok = inside.any(-1)
    return np.where(ok, best, q), ok


def limit_numbers(x, lo, hi):
    """``x`` and its limits ``[lo, hi]`` (rad) as degree strings with enough digits that a value
    outside the limits prints outside them (1e-6 rad beyond a limit does not print as the limit)."""
    xd, lod, hid = (float(np.rad2deg(v)) for v in (x, lo, hi))
    for digits in range(1, 13):
        xs, los, his = (round(v, digits) for v in (xd, lod, hid))
        if xs < los or xs > his:
            break
    whole = round(lod) == lod and round(hid) == hid
    lims = (f"{lod:.0f}", f"{hid:.0f}") if whole else (f"{lod:.{digits}f}", f"{hid:.{digits}f}")
    return f"{xd:.{digits}f}", *lims


def beyond_limit_text(x, lo, hi) -> str:
    """'-160.0001 deg, limit [-160, 160]' (see limit_numbers)."""
    xs, los, his = limit_numbers(x, lo, hi)
    return f"{xs} deg, limit [{los}, {his}]"


def _limit_report(q, ok, table) -> str:
    """'joint 3 = -250.1 deg, limit [-225, 45]' for each failing joint (the equivalent nearest the range)."""
    parts = []
    for j in np.flatnonzero(~ok):
        c = _candidates(q[j])
        gap = np.maximum(table.q_min[j] - c, c - table.q_max[j])
        parts.append(f"joint {j + 1} = "
                     + beyond_limit_text(c[np.argmin(gap)], table.q_min[j], table.q_max[j]))
    return ", ".join(parts)


def reach_message(T, table, name="goal position") -> str:
    """Why the pose ``T`` (4x4) is out of reach (empty if it is reachable)."""
    pw, _ = _wrist_centre(T, table)
    r2, D2, K = _reach_geometry(pw, table)
    d3 = abs(table.d[2])
    rho = np.hypot(table.a[2], table.d[3])
    reach_max, reach_min = table.a[1] + rho, abs(table.a[1] - rho)
    r, D = np.sqrt(r2), np.sqrt(max(D2, 0.0))
    what = f"{name} (wrist centre ({pw[0]:.3f}, {pw[1]:.3f}, {pw[2]:.3f}))"
    if r2 < d3**2 * (1 - 1e-12) or r2 == 0:
        return (f"{what} is {r:.4f} m from the joint-1 axis, inside the {d3:.4f} m shoulder offset: "
                "no arm configuration reaches it")
    if D > reach_max * (1 + 1e-12):
        return (f"{what} is {D:.3f} m from the shoulder axis in the arm plane ({np.linalg.norm(pw):.3f} m "
                f"from the shoulder, {d3:.3f} m shoulder offset); the PUMA reaches at most {reach_max:.3f} m")
    if D < reach_min * (1 - 1e-12):
        return (f"{what} is {D:.4f} m from the shoulder axis in the arm plane; the folded PUMA reaches "
                f"no closer than {reach_min:.4f} m")
    return ""


def check_pose(T, name="T", tol=1e-6) -> np.ndarray:
    try:
        T = np.asarray(T, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a 4x4 homogeneous transform of numbers") from None
    if T.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 homogeneous transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} contains NaN or infinity")
    R = T[:3, :3]
    dev = np.abs(R.T @ R - np.eye(3)).max()
    ddet = abs(np.linalg.det(R) - 1.0)
    if dev > tol or ddet > tol or np.abs(T[3] - [0, 0, 0, 1]).max() > tol:
        raise ValueError(f"{name} is not a rigid transform: max |R^T R - I| = {dev:.3g}, "
                         f"|det R - 1| = {ddet:.3g}, last row {T[3].tolist()} (tolerance {tol:g})")
    return T


def ikine(T, table, configuration=None, q_near=None):
    """Joint angles ``(6,)`` and configuration string for one pose ``T`` (4x4).

    With ``configuration`` the solution of that configuration, else the
    in-limits solution of any configuration nearest ``q_near`` (Euclidean
    joint distance; ``q_near`` defaults to the zero pose). Angles are the
    2 pi-equivalents inside the limits nearest ``q_near``. Raises IKError
    (unreachable, or outside the joint limits).
    """
    T = check_pose(T)
    q_near = np.zeros(6) if q_near is None else np.asarray(q_near, dtype=float).reshape(6)
    if configuration is not None:  # only that solution is computed
        conf = parse_configuration(configuration)
        q_one, reach = ikine_all(T, table, q_ref=q_near, configuration=conf)
        if not reach:
            raise IKError(reach_message(T, table))
        qw, ok = wrap_to_limits(q_one, table, q_near)
        if not ok.all():
            raise IKError(f"no solution within joint limits: configuration {conf} needs "
                          + _limit_report(q_one, ok, table))
        return qw, conf
    q_all, reach = ikine_all(T, table, q_ref=q_near)
    if not reach.any():
        raise IKError(reach_message(T, table))
    qw, ok = wrap_to_limits(q_all, table, q_near)
    feasible = ok.all(-1) & reach
    if not feasible.any():
        raise IKError("no solution within joint limits in any configuration: " + "; ".join(
            f"{c} needs {_limit_report(q_all[i], ok[i], table)}" for i, c in enumerate(CONFIGURATIONS)))
    dist = np.where(feasible, np.linalg.norm(qw - q_near, axis=-1), np.inf)
    i = int(np.argmin(dist))
    return qw[i], CONFIGURATIONS[i]


def ikine_path(Ts, table, configuration, q_start, check_singular=True, singular_tol=SINGULAR_TOL,
               where=None) -> np.ndarray:
    """IK of a path ``Ts`` ``(m, 4, 4)`` in one configuration, unwrapped continuously from ``q_start``.

    Returns ``q`` ``(m, 6)``: each angle is the 2 pi-equivalent closest to the
    previous sample (the first to ``q_start``). Raises IKError naming the
    first offending path point if a pose is out of reach, (``check_singular``)
    a singularity margin (``singularity_margins``) drops below ``singular_tol``,
    or a joint leaves its limits. ``where(k)`` may describe point k in messages.
    """
    conf = parse_configuration(configuration)
    i = CONFIGURATIONS.index(conf)
    Ts = np.asarray(Ts, dtype=float)
    q_start = np.asarray(q_start, dtype=float).reshape(6)
    where = where or (lambda k: f"path point {k}")
    q_one, reach = ikine_all(Ts, table, q_ref=q_start, configuration=i)
    if not reach.all():
        k = int(np.argmin(reach))
        raise IKError(f"at {where(k)}: {reach_message(Ts[k], table, 'the pose')}")
    # Unwrap: per-step differences taken modulo 2 pi, accumulated from q_start.
    steps = wrap_angle(np.diff(np.vstack([q_start, q_one]), axis=0))
    q = q_start + np.cumsum(steps, axis=0)
    check_path_joints(q, table, conf, where, check_singular, singular_tol)
    return q


def check_path_joints(q, table, configuration, where=None, check_singular=True, singular_tol=SINGULAR_TOL):
    """Raise IKError naming the first point of the path ``q`` ``(m, 6)`` (in ``configuration``)
    whose singularity margins drop below ``singular_tol`` or that leaves the joint limits."""
    conf = configuration
    where = where or (lambda k: f"path point {k}")
    # Singularity first: crossing one in a fixed configuration also shows as a limit jump.
    if check_singular:
        m = singularity_margins(q, table)
        low = m < singular_tol
        if low.any():
            k, s = (int(v) for v in np.argwhere(low)[0])
            what = ("shoulder singularity: wrist centre {:.4f} m from the plane of the joint-1 and "
                    "joint-2 axes",
                    "elbow singularity: arm stretched/folded, margin {:.2g}",
                    "wrist singularity: |sin q5| = {:.2g}")[s].format(m[k, s])
            raise IKError(f"at {where(k)}: configuration {conf} passes a {what} "
                          f"(tolerance {singular_tol[s]:g})")
    inlim = within_limits(q, table)
    if not inlim.all():
        k = int(np.argmin(inlim))
        ok = (q[k] >= table.q_min - 1e-9) & (q[k] <= table.q_max + 1e-9)
        bad = np.flatnonzero(~ok)
        raise IKError(f"at {where(k)}: configuration {conf} leaves the joint limits: " + ", ".join(
            f"joint {j + 1} = {beyond_limit_text(q[k, j], table.q_min[j], table.q_max[j])}" for j in bad))


def pose_from_pnoa(p, n, o, a, tol=1e-6) -> np.ndarray:
    """4x4 pose from position ``p`` and Paul's n, o, a (the rotation's columns)."""
    vecs = []
    for name, v in (("p", p), ("n", n), ("o", o), ("a", a)):
        try:
            v = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be 3 numbers, got {v!r}") from None
        if v.shape != (3,):
            raise ValueError(f"{name} must have exactly 3 components, got shape {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite, got {v.tolist()}")
        vecs.append(v)
    R = np.column_stack(vecs[1:])
    dev = np.abs(R.T @ R - np.eye(3)).max()
    ddet = abs(np.linalg.det(R) - 1.0)
    if dev > tol or ddet > tol:
        raise ValueError(f"n, o, a must be orthonormal and right-handed (a = n x o): max |R^T R - I| = "
                         f"{dev:.3g}, |det R - 1| = {ddet:.3g}, tolerance {tol:g}")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, vecs[0]
    return T


def pose_to_pnoa(T):
    """``(p, n, o, a)`` of a pose ``(..., 4, 4)``."""
    T = np.asarray(T, dtype=float)
    return T[..., :3, 3].copy(), T[..., :3, 0].copy(), T[..., :3, 1].copy(), T[..., :3, 2].copy()
