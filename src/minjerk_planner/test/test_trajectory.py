"""Plans as trajectory objects: at_time, peaks, the jerk integral; other time laws on the same path;
limits hold between samples at T_min; TOPP-RA as the time-optimal peer on the same path."""
import numpy as np
import pytest

from minjerk_planner import cartesian as cart
from minjerk_planner import kinematics as kin
from minjerk_planner import profiles
from minjerk_planner.path import CartesianPath
from minjerk_planner.planning import KINDS, MotionRequest, plan
from minjerk_planner.trajectory import PathTrajectory, ProfileTrajectory, chain_rule, path_unit_peaks
from puma_description import load_table

N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
P0, P1 = (0.0, 0.4, 0.2), (0.4, 0.4, -0.2)
CONF = "right up flip"


@pytest.fixture(scope="module")
def table():
    return load_table()


@pytest.fixture(scope="module")
def q0(table):
    return kin.ikine(kin.pose_from_pnoa(P0, N, O, A), table, CONF)[0]


@pytest.fixture(scope="module")
def path(table, q0):
    return CartesianPath(kin.pose_from_pnoa(P0, N, O, A), kin.pose_from_pnoa(P1, N, O, A), q0, table)


def request(q0, kind, duration=1.8, dt=0.01):
    return MotionRequest(start_joints=q0, kind=kind, sample_period=dt, goal_pose=(P1, N, O, A), duration=duration)


def simpson(y, t):
    m = len(t) - 1
    assert m % 2 == 0
    w = np.ones(m + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return (t[-1] - t[0]) / (3 * m) * (w @ y)


@pytest.mark.parametrize("kind", KINDS)
def test_plan_carries_its_trajectory(table, q0, kind):
    p = plan(request(q0, kind), table)
    tr = p.trajectory
    assert tr.kind == kind and tr.T == p.duration
    s = tr.at_time(p.time)
    for a, b in zip(s, (p.q, p.qd, p.qdd, p.qddd)):
        np.testing.assert_array_equal(a, b)
    # Vectorised at any times; chunked evaluation gives the same values as one batch.
    t = np.sort(np.random.default_rng(0).uniform(0, p.duration, 9001))
    whole = tr.at_time(t)
    parts = [tr.at_time(t[i:i + 1000]) for i in range(0, t.size, 1000)]
    if kind != "cartesian_constant_velocity":  # (its impulses live on the intervals of the given t)
        for k in range(4):
            np.testing.assert_allclose(np.vstack([pp[k] for pp in parts]), whole[k], rtol=0, atol=1e-12)
    assert np.all(np.abs(whole.qd).max(0) <= np.maximum(p.peak_velocity, 0) * (1 + 1e-9))


@pytest.mark.parametrize("kind", profiles.JOINT_KINDS)
def test_joint_jerk_energy_closed_form(table, q0, kind):
    p = plan(request(q0, kind), table)
    tr = p.trajectory
    S, T = tr.S, tr.T
    coeff = 1024.0 if kind == profiles.MINMAX_JERK else 720.0
    if kind == profiles.MINMAX_JERK:  # alpha^2 T per joint, alpha = 32 S / T^3
        np.testing.assert_allclose(tr.jerk_energy(), (32 * S / T**3) ** 2 * T, rtol=1e-14)
    np.testing.assert_allclose(tr.jerk_energy(), coeff * S**2 / T**5, rtol=1e-14)
    # Against the integral of the sampled jerk (piecewise smooth: Simpson on each phase).
    edges = (0, 0.25, 0.75, 1.0) if kind == profiles.MINMAX_JERK else (0, 1.0)
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        t = np.linspace(lo * T, np.nextafter(hi * T, 0), 2001)
        total = total + simpson(tr.at_time(t).qddd ** 2, t)
    np.testing.assert_allclose(tr.jerk_energy(), total, rtol=1e-9, atol=1e-12)
    pk = tr.peaks()
    np.testing.assert_allclose(pk.jerk, np.abs(tr.at_time(np.linspace(0, T, 4001)).qddd).max(0), rtol=1e-12)


def test_cartesian_jerk_energy_converges(table, q0):
    tr = plan(request(q0, "cartesian_triangular"), table).trajectory
    e = tr.jerk_energy()
    fresh = PathTrajectory(tr.kind, tr.path, tr.law)
    np.testing.assert_allclose(fresh.jerk_energy(points=8000), e, rtol=1e-7)
    # A plain Riemann sum of the 1 kHz samples agrees to its own accuracy.
    t = np.linspace(0, tr.T, 1801)
    j2 = tr.at_time(t).qddd ** 2
    np.testing.assert_allclose(np.trapezoid(j2, t, axis=0), e, rtol=2e-3)
    assert np.all(np.isinf(plan(request(q0, "cartesian_constant_velocity"), table).trajectory.jerk_energy()))


@pytest.mark.parametrize("kind", cart.CARTESIAN_KINDS)
def test_limits_hold_between_samples_at_t_min(table, q0, kind):
    p = plan(request(q0, kind, duration=0.0), table)
    assert p.duration == p.t_min
    t = np.linspace(0.0, p.duration, 40001)
    s = p.trajectory.at_time(t)
    inner = slice(1, -1)  # constant velocity: the end samples are at rest, its steps are impulses
    v = np.abs(s.qd[inner]).max(0) / table.v_max
    assert v.max() <= 1 + 1e-9
    ratio = v
    if kind == "cartesian_constant_velocity":  # the speed 1/T holds up to the ends, where |g'| may peak
        ends = np.abs(p.trajectory.path(np.array([0.0, 1.0]), 1)).max(0) / p.duration / table.v_max
        assert ends.max() <= 1 + 1e-9
        ratio = np.maximum(v, ends)
    if kind == "cartesian_triangular":
        a = np.abs(s.qdd).max(0) / table.a_max
        assert a.max() <= 1 + 1e-9
        ratio = np.maximum(v, a ** 0.5)
    # The binding joint meets its limit (to the fine grid's resolution).
    assert ratio.max() == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(ratio, p.t_min_per_joint / p.duration, rtol=1e-5)


class QuinticLaw:
    """A time law other than the triangular one (the quintic of Section 4 on S = 1)."""

    kinks = ()
    acceleration_bounded = True

    def __init__(self, T):
        self.T = float(T)

    def __call__(self, t):
        r = profiles.min_energy(np.ones(1), self.T, np.atleast_1d(t))
        return np.clip(r.q[:, 0], 0, 1), r.qd[:, 0], r.qdd[:, 0], r.qddd[:, 0]

    smooth = __call__

    def time_of(self, sigma):
        u = np.linspace(0, 1, 20001)
        return self.T * np.interp(sigma, self(u * self.T)[0], u)


def test_another_time_law_drives_the_path(table, path):
    law = QuinticLaw(1.8)
    tr = PathTrajectory("quintic_on_the_line", path, law)
    t = np.linspace(0, 1.8, 3601)
    s = tr.at_time(t)
    sigma = law(t)[0]
    np.testing.assert_allclose(kin.fkine(s.q, table)[:, :3, 3],
                               np.asarray(P0) + sigma[:, None] * (np.subtract(P1, P0)), atol=1e-9)
    for lo, hi in ((s.q, s.qd), (s.qd, s.qdd), (s.qdd, s.qddd)):
        num = np.gradient(lo, t, axis=0)
        np.testing.assert_allclose(num[2:-2], hi[2:-2], atol=2e-5 * np.abs(hi).max())
    pk = path_unit_peaks(path, QuinticLaw(1.0))
    fine = PathTrajectory("q", path, QuinticLaw(1.0)).at_time(np.linspace(0, 1, 20001))
    # The refined peaks are values of the trajectory, at least the fine grid's (which misses up to
    # f'' (dt / 2)^2 / 2 between its points).
    for got, x in ((pk.velocity, fine.qd), (pk.acceleration, fine.qdd)):
        np.testing.assert_allclose(got, np.abs(x).max(0), rtol=1e-7)
        assert np.all(got >= np.abs(x).max(0) * (1 - 1e-12))


def test_chain_rule_is_the_one_formula():
    rng = np.random.default_rng(3)
    g = rng.normal(size=(4, 5, 6))
    s1, s2, s3 = rng.normal(size=(3, 5))
    qd, qdd, qddd = chain_rule(*g, s1, s2, s3)
    np.testing.assert_allclose(qd, g[1] * s1[:, None])
    np.testing.assert_allclose(qdd, g[1] * s2[:, None] + g[2] * s1[:, None] ** 2)
    np.testing.assert_allclose(qddd, g[1] * s3[:, None] + 3 * g[2] * (s1 * s2)[:, None] + g[3] * s1[:, None] ** 3)


def test_path_protocol_and_topp_ra_peer(table, path):
    toppra = pytest.importorskip("toppra")
    import toppra.algorithm as ta
    import toppra.constraint as tc

    s = np.linspace(0, 1, 501)
    assert path(s).shape == (501, 6) and path(0.5, 2).shape == (6,)
    np.testing.assert_array_equal(path(s, 1), path.derivatives(s, 3)[1])
    np.testing.assert_allclose(path(path.s_grid, 2), path.grid[2], rtol=0, atol=1e-6 * np.abs(path.grid[2]).max())
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        path(np.array([0.5, 1.2]))
    spline = toppra.SplineInterpolator(path.s_grid, path.grid[0])
    np.testing.assert_allclose(spline(s, 1), path(s, 1), atol=1e-6 * np.abs(path.grid[1]).max())
    vlim, alim = np.column_stack([-table.v_max, table.v_max]), np.column_stack([-table.a_max, table.a_max])
    inst = ta.TOPPRA([tc.JointVelocityConstraint(vlim), tc.JointAccelerationConstraint(alim)], spline,
                     gridpoints=np.linspace(0, 1, 200), parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    t_min_tri = cart.t_min_of_path("cartesian_triangular", path, table)[0]
    # The time-optimal parameterisation of the same path under the same limits is no slower than
    # any feasible one, the triangular law at its T_min among them.
    assert traj.duration <= t_min_tri
    np.testing.assert_allclose(traj(traj.duration), path(1.0), atol=1e-9)
    print(f"TOPP-RA {traj.duration:.4f} s vs cartesian_triangular T_min {t_min_tri:.4f} s")


def test_ikine_all_one_configuration_is_the_same_solution(table):
    rng = np.random.default_rng(5)
    q = rng.uniform(table.q_min, table.q_max, size=(200, 6))
    T = kin.fkine(q, table)
    q_all, reach = kin.ikine_all(T, table, q_ref=q)
    for i, conf in enumerate(kin.CONFIGURATIONS):
        q1, r1 = kin.ikine_all(T, table, q_ref=q, configuration=conf)
        assert q1.shape == (200, 6) and r1.shape == (200,)
        np.testing.assert_array_equal(q1, q_all[:, i])
        np.testing.assert_array_equal(r1, reach[:, i])
        np.testing.assert_array_equal(kin.ikine_all(T, table, q_ref=q, configuration=i)[0], q1)
    with pytest.raises(ValueError, match="0..7"):
        kin.ikine_all(T, table, configuration=8)


@pytest.mark.parametrize("kind", cart.CARTESIAN_KINDS)
def test_start_is_the_goal(table, q0, kind):
    # The nominal pose and FK(q0) differ by round-off: still no motion, not a T_min of microseconds.
    p = plan(MotionRequest(start_joints=q0, kind=kind, sample_period=0.01, goal_pose=(P0, N, O, A)), table)
    assert p.duration == 0.0 and p.t_min == 0.0 and p.time.tolist() == [0.0]
    assert "already at the goal" in p.message
    p = plan(MotionRequest(start_joints=q0, kind=kind, sample_period=0.1, goal_pose=(P0, N, O, A),
                           duration=1.0), table)
    assert p.time.size == 11 and not np.any(p.qd) and not np.any(p.qdd) and not np.any(p.trajectory.jerk_energy())
    np.testing.assert_allclose(p.q, np.tile(q0, (11, 1)), atol=1e-12)
