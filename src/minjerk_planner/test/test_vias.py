"""Via points: the minimum-jerk^2 spline, its via times, and minmax_jerk by LP.

Oracle for optimality: the discretised problem (piecewise-constant jerk on a
grid with every via time a node; positions at the vias and the end states are
linear in the jerk, exactly) solved as an equality-constrained QP (sparse
KKT). Its optimum can never be below the continuous one and approaches it.
"""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg

from minjerk_planner import boundary as b
from minjerk_planner import vias
from minjerk_planner.boundary import _derivative, _horner

V = np.array([8.0, 10.0, 10.0, 5.0, 5.0, 5.0])
A = np.array([10.0, 12.0, 12.0, 8.0, 8.0, 8.0])
J = np.array([60.0, 60.0, 60.0, 40.0, 40.0, 40.0])
LIM = b.limits(V, A, J, -np.full(6, 3.0), np.full(6, 3.0))


def random_path(rng, m=8):
    return np.cumsum(rng.uniform(-0.4, 0.4, (m, 6)), axis=0)


def random_times(rng, m):
    return np.r_[0.0, np.cumsum(rng.uniform(0.2, 0.8, m - 1))]


def random_end(rng, q):
    return b.state(q, rng.uniform(-1, 1, 6), rng.uniform(-2, 2, 6))


def discretised_constraints(times, per_segment):
    """Grid with every via time a node; rows: q at vias 1..K, then q', q'' at the end, per unit jerk."""
    grid = np.concatenate([np.linspace(times[k], times[k + 1], per_segment + 1)[:-1]
                           for k in range(len(times) - 1)] + [times[-1:]])
    s, e = grid[:-1], grid[1:]
    tv = times[1:, None]
    Aq = np.where(e[None, :] <= tv + 1e-12, ((tv - s) ** 3 - np.maximum(tv - e, 0) ** 3) / 6, 0.0)
    T = times[-1]
    return np.vstack([Aq, ((T - s) ** 2 - (T - e) ** 2) / 2, e - s]), e - s


def qp_energy(P, times, start, goal, per_segment=60):
    """min sum h u^2 through the vias, per joint (KKT)."""
    M, h = discretised_constraints(times, per_segment)
    N = h.size
    Ms = sp.csr_matrix(M)
    K = sp.bmat([[2.0 * sp.diags(h), Ms.T], [Ms, None]], format="csc")
    lu = scipy.sparse.linalg.splu(K)
    out = []
    t = times[1:]
    T = times[-1]
    for j in range(P.shape[1]):
        free = P[0, j] + start.qd[j] * t + start.qdd[j] * t**2 / 2
        rhs = np.r_[P[1:, j] - free, goal.qd[j] - start.qd[j] - start.qdd[j] * T, goal.qdd[j] - start.qdd[j]]
        u = lu.solve(np.r_[np.zeros(N), rhs])[:N]
        out.append(h @ u**2)
    return np.array(out)


def segment_ends(tr, order=4):
    """Derivatives 0..order at the end of each segment and at the start of the next: (order+1, K-1, n) each."""
    h = np.diff(tr.breaks[0])
    c = tr.coeffs  # (n, K, 6)
    left, right = [], []
    for _ in range(order + 1):
        left.append(_horner(c[:, :-1], h[:-1]).T)
        right.append(c[:, 1:, 0].T)
        c = _derivative(c)
    return np.array(left), np.array(right)


def test_spline_passes_every_via_and_is_c4_inside():
    rng = np.random.default_rng(1)
    for _ in range(10):
        P = random_path(rng)
        t = random_times(rng, len(P))
        x0, x1 = random_end(rng, P[0]), random_end(rng, P[-1])
        tr = vias.min_energy_spline(P, t, x0, x1)
        np.testing.assert_allclose(tr.derivatives(t, 0)[0], P, rtol=0, atol=1e-12)
        left, right = segment_ends(tr)
        for k in range(5):
            scale = max(1.0, np.abs(left[k]).max())
            np.testing.assert_allclose(left[k], right[k], rtol=0, atol=1e-10 * scale)
        d0 = tr.derivatives([0.0, t[-1]], 2)
        for k in range(3):
            np.testing.assert_allclose(d0[k, 0], x0[k], atol=1e-12)
            np.testing.assert_allclose(d0[k, 1], x1[k], atol=1e-9 * max(1, np.abs(x1[k]).max()))


@pytest.mark.parametrize("seed", range(4))
def test_spline_integral_of_jerk_squared_is_the_qp_optimum(seed):
    rng = np.random.default_rng(10 + seed)
    P = random_path(rng, 6)
    t = random_times(rng, 6)
    x0 = random_end(rng, P[0]) if seed % 2 else b.state(P[0])
    x1 = random_end(rng, P[-1]) if seed % 2 else b.state(P[-1])
    ours = vias.min_energy_spline(P, t, x0, x1).jerk_energy()
    qp = qp_energy(P, t, x0, x1)  # 300 intervals; piecewise-constant jerk is a subset
    assert np.all(qp >= ours * (1 - 1e-9))
    assert np.all(qp <= ours * 1.01)


def test_any_other_spline_through_the_same_points_and_times_costs_more():
    rng = np.random.default_rng(3)
    P = random_path(rng, 7)
    t = random_times(rng, 7)
    best = vias.min_energy_spline(P, t)
    E = best.jerk_energy()
    left, _ = segment_ends(best, 2)
    v = np.vstack([np.zeros(6), left[1], np.zeros(6)])
    a = np.vstack([np.zeros(6), left[2], np.zeros(6)])
    h = np.diff(t)
    for scale in (1e-4, 1e-2, 1.0):
        for _ in range(20):  # C2 quintic splines with other via velocities/accelerations
            dv = np.vstack([np.zeros(6), rng.normal(size=(5, 6)), np.zeros(6)]) * scale
            da = np.vstack([np.zeros(6), rng.normal(size=(5, 6)), np.zeros(6)]) * scale
            other = vias._segment_energy(P, v + dv, a + da, h).sum(axis=1)
            assert np.all(other >= E * (1 - 1e-12))
    np.testing.assert_allclose(vias._segment_energy(P, v, a, h).sum(axis=1), E, rtol=1e-9)


def test_via_times_minimise_jerk_and_the_total_meets_a_limit_exactly():
    rng = np.random.default_rng(4)
    P = random_path(rng, 6)
    plan = vias.plan_min_energy(P, LIM)
    T = plan.duration
    r = np.diff(plan.via_times) / T
    w = 1 / J**2

    def cost(ratios):
        return w @ vias.min_energy_spline(P, np.r_[0.0, np.cumsum(ratios)] * T).jerk_energy()

    c0 = cost(r)
    for _ in range(30):  # any other distribution of the same total costs more (local optimality)
        z = np.log(r) + rng.normal(size=r.size) * 0.05
        rr = np.exp(z) / np.exp(z).sum()
        assert cost(rr) >= c0 * (1 - 1e-7)
    ratios = b._ratios(plan.peaks, LIM)[:, :3]
    assert ratios.max() <= b.LIMIT_RTOL and ratios.max() >= -1e-9  # the shortest total: one limit is met
    assert plan.via_times[0] == 0 and np.all(np.isin(plan.via_times, plan.trajectory.knots))
    with pytest.raises(b.Infeasible, match="exceeds joint"):
        vias.plan_min_energy(P, LIM, duration=0.9 * T)
    longer = vias.plan_min_energy(P, LIM, duration=1.5 * T)
    np.testing.assert_allclose(np.diff(longer.via_times) / (1.5 * T), r, rtol=1e-6)


def test_moving_start_through_vias():
    rng = np.random.default_rng(5)
    P = random_path(rng, 5)
    x0 = b.state(P[0], 0.5 * V * rng.uniform(-1, 1, 6), 0.5 * A * rng.uniform(-1, 1, 6))
    plan = vias.plan_min_energy(P, LIM, start=x0)
    d = plan.trajectory.derivatives([0.0], 2)[:, 0]
    for k in range(3):
        np.testing.assert_allclose(d[k], x0[k], atol=1e-12)
    np.testing.assert_allclose(plan.trajectory.derivatives(plan.via_times, 0)[0], P, atol=1e-12)
    assert b._ratios(plan.peaks, LIM).max() <= b.LIMIT_RTOL


def test_minmax_jerk_through_vias_by_lp():
    rng = np.random.default_rng(6)
    P = random_path(rng, 5)
    t = random_times(rng, 5)
    lp = vias.minmax_jerk_lp(P, t, intervals=400)
    np.testing.assert_allclose(lp.derivatives(t, 0)[0], P, atol=1e-10)
    end = lp.end_state()
    np.testing.assert_allclose(end.qd, 0, atol=1e-9)
    np.testing.assert_allclose(end.qdd, 0, atol=1e-9)
    me = vias.min_energy_spline(P, t)
    # Each criterion wins on its own cost (up to the LP grid's O(1/N^2) excess).
    assert np.all(lp.peaks().jerk <= me.peaks().jerk * (1 + 1e-9))
    assert np.all(me.jerk_energy() <= lp.jerk_energy() * (1 + 1e-9))
    # Finer grid: the LP optimum approaches from above, by little.
    fine = vias.minmax_jerk_lp(P, t, intervals=1600)
    assert np.all(fine.peaks().jerk <= lp.peaks().jerk * 1.01)
    plan = vias.plan_minmax_jerk(P, LIM)
    assert b._ratios(plan.peaks, LIM).max() <= b.LIMIT_RTOL
    assert b._ratios(plan.peaks, LIM)[:, :3].max() >= -1e-9


def test_bad_vias_are_refused():
    with pytest.raises(ValueError, match="at least|shape"):
        vias.plan_min_energy(np.zeros((1, 6)), LIM)
    with pytest.raises(ValueError, match="non-finite"):
        vias.plan_min_energy(np.array([np.zeros(6), np.full(6, np.nan)]), LIM)
    with pytest.raises(b.Infeasible, match="via 1 puts joint 3"):
        vias.plan_min_energy(np.array([np.zeros(6), [0, 0, 3.5, 0, 0, 0]]), LIM)
    with pytest.raises(ValueError, match="all the same point"):
        vias.plan_min_energy(np.zeros((3, 6)), LIM)
    # A spline that overshoots the position limit between vias near it is refused, not clipped.
    P = np.zeros((4, 6))
    P[:, 0] = [0.0, 2.99, 2.99, 0.0]
    P[:, 1] = [0.0, 0.001, 2.0, 2.0]
    with pytest.raises(b.Infeasible, match="position limits"):
        vias.plan_min_energy(P, LIM)
