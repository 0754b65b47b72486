"""Both criteria between arbitrary boundary states, their t_min, and the stop.

Oracles: a discretised optimal-control problem (piecewise-constant jerk on
N >= 400 intervals; the final state is linear in the jerk exactly) solved by
HiGHS (min max |u|, an LP) and by a sparse KKT solve (min int u^2, a QP);
Ruckig (time-optimal under the same v/a/j limits: never slower than any of
our profiles; its velocity interface is the time-optimal stop).
"""
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg
from ruckig import ControlInterface, InputParameter, Result, Ruckig, Trajectory as RuckigTrajectory
from scipy.optimize import linprog

from minjerk_planner import boundary as b
from minjerk_planner import profiles
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

V = np.array([8.0, 10.0, 10.0, 5.0, 5.0, 5.0])
A = np.array([10.0, 12.0, 12.0, 8.0, 8.0, 8.0])
J = np.array([60.0, 60.0, 60.0, 40.0, 40.0, 40.0])
QLO, QHI = -np.full(6, 2.5), np.full(6, 2.5)
LIM = b.limits(V, A, J, QLO, QHI)


def random_case(rng, vscale=0.6, ascale=0.6):
    x0 = b.state(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6) * V * vscale, rng.uniform(-1, 1, 6) * A * ascale)
    x1 = b.state(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6) * V * vscale, rng.uniform(-1, 1, 6) * A * ascale)
    return x0, x1


# --------------------------------------------------------------------------- discretised oracles
def final_state_map(N, T):
    """Rows: final q, q', q'' per unit jerk on each of N equal intervals (exact integrals)."""
    t = np.linspace(0.0, T, N + 1)
    a, c = T - t[:-1], T - t[1:]
    return np.vstack([(a**3 - c**3) / 6.0, (a**2 - c**2) / 2.0, a - c])


def jerk_target(x0, x1, T):
    """Goal minus the free motion from x0 (what the jerk must produce), per joint (3,)."""
    return np.array([x1.q - (x0.q + x0.qd * T + x0.qdd * T**2 / 2), x1.qd - (x0.qd + x0.qdd * T), x1.qdd - x0.qdd])


def lp_minmax(rhs, T, N=400):
    M = final_state_map(N, T)
    eye = sp.identity(N, format="csr")
    col = sp.csr_matrix(-np.ones((N, 1)))
    res = linprog(np.r_[np.zeros(N), 1.0], A_ub=sp.vstack([sp.hstack([eye, col]), sp.hstack([-eye, col])]),
                  b_ub=np.zeros(2 * N), A_eq=sp.hstack([sp.csr_matrix(M), sp.csr_matrix((3, 1))]), b_eq=rhs,
                  bounds=[(None, None)] * N + [(0.0, None)], method="highs")
    assert res.status == 0, res.message
    return res.fun


def qp_energy(rhs, T, N=400):
    M = sp.csr_matrix(final_state_map(N, T))
    h = T / N
    K = sp.bmat([[2.0 * h * sp.identity(N), M.T], [M, None]], format="csc")
    u = scipy.sparse.linalg.spsolve(K, np.r_[np.zeros(N), rhs])[:N]
    return h * u @ u


# --------------------------------------------------------------------------- the profiles
def test_rest_to_rest_reduces_to_the_paper():
    S = np.array([0.5, -0.3, 0.0, 1.2, -2.0, 0.1])
    T = 1.7
    t = np.linspace(0, T, 301)
    x0, x1 = b.state(np.zeros(6)), b.state(S)
    ref = profiles.min_energy(S, T, t)
    d = b.profile(MIN_ENERGY, x0, x1, T).derivatives(t, 3)
    for k, r in enumerate(ref):
        np.testing.assert_allclose(d[k], r, atol=1e-12 * max(1, np.abs(r).max()))
    m, t1, t2 = b.minmax_jerk_switches(x0, x1, T)
    np.testing.assert_allclose(m, 32 * S / T**3, rtol=1e-12, atol=1e-14)
    moving = S != 0
    np.testing.assert_allclose(t1[moving], T / 4, rtol=1e-12)
    np.testing.assert_allclose(t2[moving], 3 * T / 4, rtol=1e-12)
    ref = profiles.minmax_jerk(S, T, t)
    d = b.profile(MINMAX_JERK, x0, x1, T).derivatives(t, 3)
    for k, r in enumerate(ref[:3]):
        np.testing.assert_allclose(d[k], r, atol=1e-12 * max(1, np.abs(r).max()))


@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_profiles_meet_all_six_boundary_conditions(kind):
    rng = np.random.default_rng(1)
    for _ in range(20):
        x0, x1 = random_case(rng)
        T = rng.uniform(0.2, 3.0)
        tr = b.profile(kind, x0, x1, T)
        d = tr.derivatives([0.0, T], 2)
        for k in range(3):
            np.testing.assert_allclose(d[k, 0], x0[k], atol=1e-12)
            np.testing.assert_allclose(d[k, 1], x1[k], atol=1e-9 * max(1.0, np.abs(x1[k]).max()))


@pytest.mark.parametrize("seed", range(6))
def test_min_energy_matches_the_discretised_qp(seed):
    rng = np.random.default_rng(100 + seed)
    x0, x1 = random_case(rng)
    T = rng.uniform(0.4, 2.5)
    ours = b.profile(MIN_ENERGY, x0, x1, T).jerk_energy()
    rhs = jerk_target(x0, x1, T)
    for j in range(6):
        qp = qp_energy(rhs[:, j], T)
        assert qp >= ours[j] * (1 - 1e-9)  # piecewise-constant jerk is a subset: never below the optimum
        assert qp <= ours[j] * 1.01


@pytest.mark.parametrize("seed", range(6))
def test_minmax_jerk_matches_the_discretised_lp(seed):
    rng = np.random.default_rng(200 + seed)
    x0, x1 = random_case(rng)
    T = rng.uniform(0.4, 2.5)
    m, t1, t2 = b.minmax_jerk_switches(x0, x1, T)
    rhs = jerk_target(x0, x1, T)
    assert np.all((0 <= t1) & (t1 <= t2) & (t2 <= T))
    for j in range(6):
        lp = lp_minmax(rhs[:, j], T)
        assert lp >= abs(m[j]) * (1 - 1e-7)
        assert lp <= abs(m[j]) * 1.01
    # and minmax_jerk's peak jerk is below the quintic's (each is optimal for its own cost)
    pk_me = b.profile(MIN_ENERGY, x0, x1, T).peaks().jerk
    assert np.all(np.abs(m) <= pk_me * (1 + 1e-9))


def test_peaks_are_exact_and_never_below_a_fine_resampling():
    rng = np.random.default_rng(3)
    for kind in b.KINDS:
        for _ in range(10):
            x0, x1 = random_case(rng)
            tr = b.profile(kind, x0, x1, rng.uniform(0.3, 2.0))
            pk = tr.peaks()
            t = np.union1d(np.linspace(0, tr.duration, 50_001), tr.knots)  # acceleration kinks at knots
            d = tr.derivatives(t, 3)
            for k, p in zip((1, 2, 3), (pk.velocity, pk.acceleration, pk.jerk)):
                sampled = np.abs(d[k]).max(0)
                assert np.all(sampled <= p * (1 + 1e-12) + 1e-12)
                np.testing.assert_allclose(sampled, p, rtol=1e-6)
            np.testing.assert_allclose(d[0].min(0), pk.q_low, atol=1e-9)
            np.testing.assert_allclose(d[0].max(0), pk.q_high, atol=1e-9)


# --------------------------------------------------------------------------- t_min
@pytest.mark.parametrize("kind,coef", [(MIN_ENERGY, (15 / 8, 10 / np.sqrt(3), 60.0)),
                                       (MINMAX_JERK, (2.0, 8.0, 32.0))])
def test_t_min_rest_to_rest_is_the_closed_form_with_a_jerk_term(kind, coef):
    rng = np.random.default_rng(4)
    lim = b.limits(V, A, J)
    for _ in range(5):
        S = rng.uniform(-2, 2, 6)
        cv, ca, cj = coef
        ref = np.max(np.maximum.reduce([cv * np.abs(S) / V, np.sqrt(ca * np.abs(S) / A), np.cbrt(cj * np.abs(S) / J)]))
        T = b.t_min(kind, b.state(np.zeros(6)), b.state(S), lim)
        assert T == pytest.approx(ref, rel=1e-9)


def ruckig_duration(x0, x1, lim):
    otg = Ruckig(6)
    inp = InputParameter(6)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (list(x) for x in x0)
    inp.target_position, inp.target_velocity, inp.target_acceleration = (list(x) for x in x1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(lim.v_max), list(lim.a_max), list(lim.j_max)
    out = RuckigTrajectory(6)
    assert otg.calculate(inp, out) == Result.Working
    return out.duration


@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_t_min_from_a_moving_state_is_tight_and_never_beats_ruckig(kind):
    rng = np.random.default_rng(5)
    lim = b.limits(V, A, J)
    solved = 0
    for _ in range(15):
        x0, x1 = random_case(rng, 0.4, 0.4)
        T = b.t_min(kind, x0, x1, lim)
        solved += 1
        assert T >= ruckig_duration(x0, x1, lim) * (1 - 1e-9)  # Ruckig is time-optimal over all trajectories
        # Tight: a limit is met with equality at T, and just below T the profile breaks a limit.
        r = b._ratios(b.profile(kind, x0, x1, T).peaks(), lim)
        assert r.max() == pytest.approx(0.0, abs=1e-7)
        assert b._ratios(b.profile(kind, x0, x1, T * (1 - 1e-6)).peaks(), lim).max() > 0
    assert solved == 15


def window_case():
    # Joint 1 moves fast toward a goal near its upper position limit: too short breaks the
    # acceleration/jerk limits, too long overshoots the position limit.
    return b.state([1.8, 0, 0, 0, 0, 0], [2.5, 0, 0, 0, 0, 0]), b.state([2.3, 0, 0, 0, 0, 0])


def feasible_on_grid(kind, x0, x1, lim, Ts):
    xs0 = b.State(*(np.broadcast_to(x, (Ts.size, 6)) for x in x0))
    xs1 = b.State(*(np.broadcast_to(x, (Ts.size, 6)) for x in x1))
    return b._margin(kind, xs0, xs1, Ts, lim) <= b.LIMIT_RTOL


def test_t_min_handles_a_non_monotone_feasible_set():
    lim = b.limits(V, A, J, QLO, QHI)
    x0, x1 = window_case()
    Ts = np.geomspace(0.05, 20, 4000)
    feas = feasible_on_grid(MIN_ENERGY, x0, x1, lim, Ts)
    assert feas.any() and not feas[0] and not feas[-1]  # a window, not a half-line
    T = b.t_min(MIN_ENERGY, x0, x1, lim)
    assert Ts[np.argmax(feas) - 1] <= T <= Ts[np.argmax(feas)]
    pk = b.plan(MIN_ENERGY, x0, x1, lim).peaks()
    assert pk.q_high[0] <= QHI[0]


def test_joints_with_disjoint_feasible_windows_are_refused():
    lim = b.limits(V, A, J, QLO, QHI)
    x0, x1 = window_case()
    # Joint 2 rest to rest over 3 rad needs T >= cbrt(60 * 3 / 60) = 1.44 s, after joint 1's window closes.
    x0 = b.state(x0.q + [0, -1.5, 0, 0, 0, 0], x0.qd)
    x1 = b.state(x1.q + [0, 1.5, 0, 0, 0, 0])
    Ts = np.geomspace(0.05, 20, 4000)
    assert not feasible_on_grid(MIN_ENERGY, x0, x1, lim, Ts).any()
    with pytest.raises(b.Infeasible, match="every joint is feasible alone, but their feasible durations do not"):
        b.t_min(MIN_ENERGY, x0, x1, lim)


def test_infeasible_requests_are_refused_with_a_reason():
    lim = b.limits(V, A, J, QLO, QHI)
    with pytest.raises(b.Infeasible, match="start velocity of joint 2 .* beyond its limit 10"):
        b.plan(MIN_ENERGY, b.state(np.zeros(6), [0, 10.5, 0, 0, 0, 0]), b.state(np.ones(6)), lim)
    with pytest.raises(b.Infeasible, match="goal acceleration of joint 4"):
        b.plan(MINMAX_JERK, b.state(np.zeros(6)), b.state(np.ones(6), None, [0, 0, 0, 9, 0, 0]), lim)
    # 9 rad/s toward a position limit 0.5 rad away cannot stop in time (needs > v^2 / 2a = 3.4 rad).
    x0 = b.state([0, 2.0, 0, 0, 0, 0], [0, 9.0, 0, 0, 0, 0])
    with pytest.raises(b.Infeasible, match="joint 2 .*cannot come to rest in time .*joint 2 cannot stop inside"):
        b.plan(MIN_ENERGY, x0, b.state(np.zeros(6)), lim)
    with pytest.raises(b.Infeasible, match="cannot stop inside its position limits"):
        b.stop(x0, lim)
    with pytest.raises(b.Infeasible, match="exceeds joint .* limit"):
        b.plan(MIN_ENERGY, b.state(np.zeros(6)), b.state(np.ones(6)), lim, duration=0.1)


def test_already_in_the_goal_state_is_a_zero_length_plan():
    x = b.state(np.full(6, 0.3))
    tr = b.plan(MIN_ENERGY, x, x, LIM)
    assert tr.duration == 0.0
    np.testing.assert_array_equal(tr.evaluate([0.0]).q[0], x.q)


# --------------------------------------------------------------------------- stop
def ruckig_stop_duration(v, a, vmax, amax, jmax):
    otg = Ruckig(1)
    inp = InputParameter(1)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [v], [a]
    inp.target_velocity, inp.target_acceleration = [0.0], [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [vmax], [amax], [jmax]
    out = RuckigTrajectory(1)
    assert otg.calculate(inp, out) == Result.Working
    return out.duration


def test_stop_is_the_shortest_smooth_stop_per_joint():
    rng = np.random.default_rng(7)
    lim = b.limits(V, A, J)
    for _ in range(30):
        x0 = b.state(rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6) * V * 0.9, rng.uniform(-1, 1, 6) * A)
        try:
            tr = b.stop(x0, lim)
        except b.Infeasible as e:  # only when the acceleration carries the velocity past its limit
            assert "velocity limit" in str(e)
            continue
        end = tr.end_state()
        np.testing.assert_allclose(end.qd, 0, atol=1e-12)
        np.testing.assert_allclose(end.qdd, 0, atol=1e-12)
        t = np.linspace(0, tr.duration, 20001)
        d = tr.derivatives(t, 3)
        assert np.all(np.abs(d[1]).max(0) <= V * (1 + 1e-9))
        assert np.all(np.abs(d[2]).max(0) <= A * (1 + 1e-9))
        assert np.all(np.abs(d[3]).max(0) <= J * (1 + 1e-9))
        assert np.abs(np.diff(d[2], axis=0)).max() <= J.max() * (t[1] - t[0]) * (1 + 1e-9)  # continuous q''
        # each joint's own stop time (where it reaches rest) equals Ruckig's time-optimal one
        for j in range(6):
            ref = ruckig_stop_duration(x0.qd[j], x0.qdd[j], V[j], A[j], J[j])
            assert tr.breaks[j, 3] == pytest.approx(ref, rel=1e-6, abs=1e-9)
