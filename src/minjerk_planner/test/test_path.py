"""The geometric path object against today's implementation (kept below as the oracle).

``legacy_*`` is main's cartesian.py as it was before the path object (the
re-solve at T = 1 on 4001 points, all eight IK configurations per stencil
point), kept here only as the reference: samples and T_min of the new path
must equal it to 1e-9 on the Section 6 move and on >= 100 random lines.
"""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from minjerk_planner import cartesian as cart
from minjerk_planner import kinematics as kin
from minjerk_planner.cartesian import CARTESIAN_KINDS
from minjerk_planner.path import CartesianPath, check_start
from minjerk_planner.profiles import Samples, minmax_jerk
from minjerk_planner.trajectory import PathTrajectory, TriangularLaw, ConstantVelocityLaw
from puma_description import load_table

CARTESIAN_TRIANGULAR = "cartesian_triangular"


# ------------------------------------------------------------------------------------------ the oracle
# Central-difference step in sigma for g', g'', g''' (stencils of 6th, 6th and 4th order
# over sigma +- 3h; the line is extended by 3h beyond its ends for them). See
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


def legacy_path_parameter(kind, T, t):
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


def legacy_segment(T_start, T_goal):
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


def _line_ik(pose, sigma, table, conf, q_start, p0, p1):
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


def legacy_samples(kind, T_start, T_goal, q_start, T, t, table, configuration=None, h=FD_STEP) -> Samples:
    _check_kind(kind)
    T0, T1, q_start, conf = check_start(T_start, T_goal, q_start, table, configuration)  # validation is not under test
    sigma, sd, sdd, sddd = legacy_path_parameter(kind, T, t)
    pose, _ = legacy_segment(T0, T1)
    q = _line_ik(pose, sigma, table, conf, q_start, T0[:3, 3], T1[:3, 3])
    g1, g2, g3 = _ik_derivatives(pose, sigma, q, table, conf, h)
    sd, sdd, sddd = sd[:, None], sdd[:, None], sddd[:, None]
    return Samples(q, g1 * sd, g2 * sd**2 + g1 * sdd, g3 * sd**3 + 3 * g2 * sd * sdd + g1 * sddd)


def _ik_derivatives(pose, sigma, q, table, conf, h=FD_STEP):
    k = np.arange(-3, 4)
    Ts = pose(sigma[None, :] + h * k[:, None])  # (7, m, 4, 4)
    q_all, reach = kin.ikine_all(Ts, table, q_ref=q)
    i = kin.CONFIGURATIONS.index(conf)
    if not reach[..., i].all():
        raise kin.IKError(f"the line extended by {3 * h:g} of its length beyond its ends (for the "
                          "derivative stencil) leaves the reach: the goal or start is at the reach boundary")
    g = q + kin.wrap_angle(q_all[..., i, :] - q)  # same 2 pi branch as q
    m3, m2, m1, _, p1, p2, p3 = g
    # g', g'' of 6th order as the path's (since issue 11: the 4th-order g' disagreed with g by
    # ~3e-10, which a controller's interpolation of samples 0.2 ms apart read as jerk).
    g1 = (p3 - 9 * p2 + 45 * p1 - 45 * m1 + 9 * m2 - m3) / (60 * h)
    g2 = (2 * p3 - 27 * p2 + 270 * p1 - 490 * q + 270 * m1 - 27 * m2 + 2 * m3) / (180 * h**2)
    g3 = (-p3 + 8 * p2 - 13 * p1 + 13 * m1 - 8 * m2 + m3) / (8 * h**3)
    return g1, g2, g3


def legacy_t_min(kind, T_start, T_goal, q_start, table, configuration=None):
    _check_kind(kind)
    t = np.linspace(0.0, 1.0, T_MIN_POINTS)
    s = legacy_samples(kind, T_start, T_goal, q_start, 1.0, t, table, configuration)
    per_joint = np.abs(s.qd).max(0) / table.v_max
    if kind == CARTESIAN_TRIANGULAR:
        per_joint = np.maximum(per_joint, np.sqrt(np.abs(s.qdd).max(0) / table.a_max))
    return float(per_joint.max()), per_joint


# ------------------------------------------------------------------------------------------ the tests
N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
CONF = "right up flip"
T_PAPER = 1.8
ULP_FACTOR = 2.0


@pytest.fixture(scope="module")
def table():
    return load_table()


@pytest.fixture(scope="module")
def section6(table):
    T0 = kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A)
    T1 = kin.pose_from_pnoa((0.4, 0.4, -0.2), N, O, A)
    q0, _ = kin.ikine(T0, table, CONF)
    return T0, T1, q0


def random_lines(table, count, seed):
    """Lines from a random in-limits start (any configuration) to a goal up to 0.35 m and 0.6 rad away."""
    rng = np.random.default_rng(seed)
    lo, hi = table.q_min * 0.9, table.q_max * 0.9
    while True:
        q0 = rng.uniform(lo, hi)
        if np.any(kin.singularity_margins(q0, table) < 0.05):
            continue
        T0 = kin.fkine(q0, table)
        T1 = T0.copy()
        d = rng.normal(size=3)
        T1[:3, 3] += d / np.linalg.norm(d) * rng.uniform(0.02, 0.35)
        T1[:3, :3] = T0[:3, :3] @ Rotation.from_rotvec(rng.normal(size=3) * rng.uniform(0, 0.35)).as_matrix()
        yield T0, T1, q0


def legacy_ulp(q):
    return ULP_FACTOR * np.spacing(np.abs(q).max()) * 8  # ulps of both implementations' IK and sums


def roundoff(q, law_values):
    """Bound of the legacy's round-off in (qd, qdd, qddd): its stencil values were formed as the
    absolute angle plus a wrapped difference, so each carries ~1 ulp of |q|, amplified by the
    difference coefficients (sum |c|: 110 / (60 h), 1088 / (180 h^2), 44 / (8 h^3)) and the chain rule."""
    e = legacy_ulp(q)
    h = FD_STEP
    e1, e2, e3 = e * 110 / (60 * h), e * 1088 / (180 * h**2), e * 44 / (8 * h**3)
    _, sd, sdd, sddd = (np.abs(x)[:, None] for x in law_values)
    return (e1 * sd, e2 * sd**2 + e1 * sdd, e3 * sd**3 + 3 * e2 * sd * sdd + e1 * sddd)


def legacy_truncation(kind, T0, T1, q0, T, t, table, old):
    """The legacy's truncation error in (qd, qdd, qddd) at the samples, estimated from its own
    stencils at FD_STEP and FD_STEP / 2 (Richardson): a stencil of order p errs by ~C h^p, so
    S(h) - exact ~ (S(h) - S(h/2)) 2^p / (2^p - 1), with p = 6, 6, 4 for g', g'', g''' (qddd mixes
    them through the chain rule: the lowest order's factor for all of it), times TRUNC_SAFETY for
    the terms the leading-order model leaves out and the half step's round-off."""
    half = legacy_samples(kind, T0, T1, q0, T, t, table, h=FD_STEP / 2)
    return tuple(TRUNC_SAFETY * f * np.abs(a - b) for f, a, b in zip((64 / 63, 64 / 63, 16 / 15), old[1:], half[1:]))


TRUNC_SAFETY = 2.0


def assert_samples_match(new, old, law_values, rtol=1e-9, truncation=(0.0, 0.0, 0.0)):
    """q to ``rtol``; the derivatives to ``rtol`` plus the legacy's round-off and its stencils'
    ``truncation`` error. Why the latter: since the path's derivatives are analytic (the Jacobian
    and its rates, no stencil) the path is exact where the legacy's difference stencils are not:
    they err by up to 2e-3 relative in g''' on the hardest-curving of the random lines (measured:
    the Richardson-corrected stencil agrees with the analytic value 200 times closer there).
    ``test_analytic_derivatives_against_pinocchio`` checks the path's own derivatives."""
    np.testing.assert_allclose(new.q, old.q, rtol=0, atol=rtol * max(1.0, np.abs(old.q).max()))
    for x, y, r, c in zip(new[1:], old[1:], roundoff(old.q, law_values), truncation):
        scale = max(1.0, np.abs(y).max())
        assert np.all(np.abs(x - y) <= rtol * scale + r + c), (np.abs(x - y) - r - c).max() / scale


def legacy_peaks(kind, T0, T1, q0, table, coarse=401, rounds=2, points=101, h=FD_STEP):
    """Today's T_min without its sampling error: the legacy trajectory at T = 1 maximised per joint
    by zooming in on its coarse maximum (``rounds`` local grids of ``points`` points)."""
    t = np.linspace(0.0, 1.0, coarse)[1:-1]
    orders = (1, 2) if kind == CARTESIAN_TRIANGULAR else (1,)
    s = legacy_samples(kind, T0, T1, q0, 1.0, t, table, h=h)
    best = {}
    for o in orders:
        f = np.abs(s[o])
        k = np.argmax(f, axis=0)
        best[o] = (t[k], f[k, np.arange(6)], np.full(6, 1.0 / (coarse - 1)))
    for _ in range(rounds):
        centre = np.concatenate([best[o][0] for o in orders])
        width = np.concatenate([best[o][2] for o in orders])
        u = np.linspace(-1.0, 1.0, points)
        tt = np.clip(centre[:, None] + width[:, None] * u, 1e-12, 1 - 1e-12)
        flat = np.unique(tt)
        sm = legacy_samples(kind, T0, T1, q0, 1.0, flat, table, h=h)
        for i, o in enumerate(orders):
            tc, val, w = best[o]
            for j in range(6):
                row = tt[i * 6 + j]
                idx = np.searchsorted(flat, row)
                v = np.abs(sm[o][idx, j])
                m = int(np.argmax(v))
                if v[m] >= val[j]:
                    tc[j], val[j] = row[m], v[m]
                w[j] = 2.0 * w[j] / (points - 1)
    return {o: best[o][1] for o in orders}


def check_against_legacy(kind, T0, T1, q0, table, t, full_t_min=False):
    old = legacy_samples(kind, T0, T1, q0, t[-1], t, table)
    path = CartesianPath(T0, T1, q0, table)
    traj = cart.cartesian_trajectory(kind, path, t[-1])
    new = traj.at_time(t)
    assert_samples_match(new, old, cart.path_parameter(kind, t[-1], t),
                         truncation=legacy_truncation(kind, T0, T1, q0, t[-1], t, table, old))
    tmin, per_joint = cart.t_min_of_path(kind, path, table)
    # The peaks at T = 1 (T_min's only inputs) against the legacy trajectory's maxima, to 1e-9 plus
    # the legacy's round-off at the peak (sigma' <= 2, sigma'' <= 8), which its maximisation picks up,
    # plus its stencils' truncation error (as legacy_truncation: the maxima at FD_STEP / 2).
    oracle = legacy_peaks(kind, T0, T1, q0, table)
    half = legacy_peaks(kind, T0, T1, q0, table, h=FD_STEP / 2)
    ours = cart.unit_peaks(kind, path)
    r = roundoff(old.q, [np.zeros(1), np.array([2.0]), np.array([8.0]), np.zeros(1)])
    for o, got in ((1, ours.velocity), (2, ours.acceleration)):
        if o in oracle:
            c = TRUNC_SAFETY * 64 / 63 * np.abs(oracle[o] - half[o])
            assert np.all(np.abs(got - oracle[o]) <= 1e-9 * oracle[o] + r[o - 1][0] + c), (got / oracle[o] - 1)
    expect = ours.velocity / table.v_max
    if kind == CARTESIAN_TRIANGULAR:  # (3.15)'s two terms and the jerk term of the table's j_max
        expect = np.maximum(expect, np.sqrt(ours.acceleration / table.a_max))
        expect = np.maximum(expect, np.cbrt(ours.jerk / table.j_max))
    np.testing.assert_array_equal(per_joint, expect)
    assert tmin == per_joint.max()
    if full_t_min:
        # Today's T_min (4001 samples at T = 1) misses the peaks between its samples and at the
        # ends: ours is the same up to that sampling error, and never below it but for the
        # legacy's round-off (its 6th-order g'' on absolute angles: 4e-12 relative measured).
        old_tmin, old_per_joint = legacy_t_min(kind, T0, T1, q0, table)
        assert np.all(per_joint >= old_per_joint * (1 - 1e-10))
        # (constant velocity: its peaks are at the ends, which today's grid misses by 1/4000 of T)
        np.testing.assert_allclose(per_joint, old_per_joint, rtol=1e-3)
        return tmin, old_tmin
    return tmin, None


@pytest.mark.parametrize("kind", CARTESIAN_KINDS)
def test_section6_matches_legacy(table, section6, kind):
    T0, T1, q0 = section6
    for m in (181, 1801):
        tmin, old = check_against_legacy(kind, T0, T1, q0, table, np.linspace(0.0, T_PAPER, m),
                                         full_t_min=(m == 1801))
    print(f"{kind}: T_min {tmin:.9f} s (legacy on 4001 samples {old:.9f} s)")


def test_random_lines_match_legacy(table):
    accepted = refused = 0
    t = np.linspace(0.0, 1.0, 61)
    for T0, T1, q0 in random_lines(table, 0, seed=7):
        try:
            legacy_samples(CARTESIAN_TRIANGULAR, T0, T1, q0, 1.0, t, table)
        except ValueError as e:  # IKError too: the new path must refuse the same line
            with pytest.raises(ValueError):
                cart.cartesian_samples(CARTESIAN_TRIANGULAR, T0, T1, q0, 1.0, t, table)
            refused += 1
            continue
        for kind in CARTESIAN_KINDS:
            T = 0.5 + accepted * 0.03
            check_against_legacy(kind, T0, T1, q0, table, t * T)
        accepted += 1
        if accepted == 100:
            break
    print(f"{accepted} lines compared, {refused} refused by both")
    assert accepted == 100


def _pinocchio_residuals(path, s, robot):
    """The path's g, g', g'', g''' at ``s`` against Pinocchio's kinematics of the PUMA's URDF (an
    implementation independent of puma_description.chain): differentiating J(g) g' = X' (the
    line's constant twist) along s gives J g'' + J' g' = 0 and J g''' + 2 J' g'' + J'' g' = 0,
    with J' = Pinocchio's Jacobian time variation at velocity g' and J'' its central difference
    along the Taylor curve g + e g' + e^2/2 g'' (step 1e-4, so J'' to ~1e-8 relative). Returns
    the pose error of g and the three residuals, each (N, 6) and scaled by the largest term."""
    import pinocchio as pin

    model = robot.pin_model()
    data = model.createData()
    fid = model.getFrameId(robot.tip_link)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def jacobians(q, v):
        pin.computeJointJacobiansTimeVariation(model, data, q, v)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, fid, lwa)
        return J, pin.getFrameJacobianTimeVariation(model, data, fid, lwa), data.oMf[fid].homogeneous.copy()

    D = path.derivatives(s)
    X1 = path.twist
    res = [[], [], []]
    eps = 1e-4
    for q, g1, g2, g3 in zip(*D):
        J, J1, _ = jacobians(q, g1)
        Jp = jacobians(q + eps * g1 + eps**2 / 2 * g2, g1 + eps * g2)[1]
        Jm = jacobians(q - eps * g1 + eps**2 / 2 * g2, g1 - eps * g2)[1]
        J2 = (Jp - Jm) / (2 * eps)
        terms = ([J @ g1, -X1], [J @ g2, J1 @ g1], [J @ g3, 2 * J1 @ g2, J2 @ g1])
        for k, tk in enumerate(terms):
            res[k].append(np.abs(sum(tk)) / max(1.0, max(np.abs(x).max() for x in tk)))
    T_pin = np.array([jacobians(q, np.zeros(6))[2] for q in D[0]])
    e_pose = np.abs(T_pin - path.pose(s)).max(axis=(1, 2))
    return e_pose, [np.array(r) for r in res]


def test_analytic_derivatives_against_pinocchio(table, section6):
    """Why the derivative numbers of this file changed (issue 16): the path's g', g'', g''' are
    the Jacobian's (no difference stencil). They are checked here against Pinocchio, not against
    the stencils: on the Section 6 line and 40 random lines (the hardest-curving included) the
    pieces' positions are on the line within HERMITE_TOL and their derivatives, between the nodes
    too, solve the differentiated line equations to 1e-11, 5e-9 and 1e-6 of their largest term
    (measured: 7e-13, 5e-10, 1e-7; g''' has J'' as a difference of Pinocchio's J', and the pieces'
    interpolation error between nodes grows with the order). And they are the derivatives of
    the positions the path returns: the Richardson-extrapolated central difference of g agrees
    with g' to 1e-9."""
    from puma_description.robot import load_robot
    from minjerk_planner.path import HERMITE_TOL

    robot = load_robot("puma560")
    assert np.array_equal(robot.base_to_first, np.eye(4))  # Pinocchio's world is base_link
    s = np.linspace(0.0, 1.0, 97)
    lines = [section6] + [line for line, _ in zip(
        (x for x in random_lines(table, 0, seed=7) if _accepted(*x, table)), range(40))]
    worst = np.zeros(4)
    for T0, T1, q0 in lines:
        path = CartesianPath(T0, T1, q0, table)
        e_pose, (r1, r2, r3) = _pinocchio_residuals(path, s, robot)
        worst = np.maximum(worst, [e_pose.max(), r1.max(), r2.max(), r3.max()])
        h = 1e-3
        si = s[2:-2]
        c = lambda h: (path(si + h) - path(si - h)) / (2 * h)  # noqa: E731
        fd = (4 * c(h / 2) - c(h)) / 3
        g1 = path(si, 1)
        assert np.abs(fd - g1).max() <= 1e-9 * max(1.0, np.abs(g1).max())
    print(f"pose error {worst[0]:.2g}, residuals g' {worst[1]:.2g}, g'' {worst[2]:.2g}, g''' {worst[3]:.2g}")
    assert worst[0] <= 2 * HERMITE_TOL
    assert worst[1] <= 1e-11 and worst[2] <= 5e-9 and worst[3] <= 1e-6


def _accepted(T0, T1, q0, table):
    try:
        CartesianPath(T0, T1, q0, table)
        return True
    except ValueError:
        return False
