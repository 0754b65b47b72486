"""Each profile is optimal for its own cost (ERRATA, "Derived facts").

Oracle: a discretised version of each optimal-control problem, solved by a
general-purpose solver that knows nothing about the paper.

Problem: the triple integrator ``q''' = u`` on ``[0, T]``, rest to rest
(``q(0) = 0``, ``q(T) = S``, ``q' = q'' = 0`` at both ends), with ``u``
piecewise constant on ``N`` equal intervals. The final state is linear in
``u`` (exactly, no quadrature error)::

    q''(T) = sum_k u_k h,
    q'(T)  = sum_k u_k int_{I_k} (T - tau) dtau,
    q(T)   = sum_k u_k int_{I_k} (T - tau)^2 / 2 dtau,

so the boundary conditions are three linear equalities ``A u = b``.

- Section 3, min max |u|: a linear program (HiGHS via scipy.optimize.linprog).
- Section 4, min int u^2 = h sum u_k^2: an equality-constrained least-squares
  problem (KKT system; cross-checked by scipy.linalg.lstsq on the null space of A).

Piecewise-constant controls are a subset of all controls, so the discrete
optimum can never be below the continuous one (32 |S| / T^3 and 720 S^2 / T^5):
it approaches it from above as N grows.
"""
import numpy as np
import pytest
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg
from scipy.optimize import linprog

from minjerk_planner import profiles
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

# (S, T): unit problem, a negative displacement, a long slow one.
CASES = [(1.0, 1.0), (-0.7, 1.3), (2.5, 2.0)]
CASE_IDS = ["unit", "negative", "long"]
# N = 400 puts the bang-bang switches T/4, 3T/4 on grid points; 401 and 402 do not.
GRIDS = [400, 401, 402]
LP_TOL = 1e-7  # HiGHS primal/dual feasibility tolerance (relative to the cost scale)


# --------------------------------------------------------------------------- helpers
def grid(N, T):
    return np.linspace(0.0, T, N + 1)


def moment_matrix(N, T):
    """Rows: final q, q', q'' per unit u on each interval (exact integrals)."""
    t = grid(N, T)
    a, b = T - t[:-1], T - t[1:]
    return np.vstack([(a**3 - b**3) / 6.0, (a**2 - b**2) / 2.0, a - b])


def rhs(S):
    return np.array([S, 0.0, 0.0])


def simulate(u, T):
    """Exact zero-order-hold recursion of the triple integrator; states at the N+1 nodes."""
    N = len(u)
    h = T / N
    x = np.zeros((N + 1, 3))
    for k in range(N):  # test-only oracle, independent of moment_matrix
        q, v, a = x[k]
        x[k + 1] = (q + v * h + a * h**2 / 2 + u[k] * h**3 / 6, v + a * h + u[k] * h**2 / 2, a + u[k] * h)
    return x


def solve_minmax_lp(S, T, N):
    """min z s.t. -z <= u_k <= z, A u = b. Returns (z*, u*)."""
    A = moment_matrix(N, T)
    eye = sp.identity(N, format="csr")
    col = sp.csr_matrix(-np.ones((N, 1)))
    A_ub = sp.vstack([sp.hstack([eye, col]), sp.hstack([-eye, col])], format="csr")
    A_eq = sp.hstack([sp.csr_matrix(A), sp.csr_matrix((3, 1))], format="csr")
    c = np.zeros(N + 1)
    c[-1] = 1.0
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(2 * N), A_eq=A_eq, b_eq=rhs(S),
                  bounds=[(None, None)] * N + [(0.0, None)], method="highs")
    assert res.status == 0, res.message
    return res.fun, res.x[:N]


def solve_energy_kkt(S, T, N):
    """min h sum u^2 s.t. A u = b via the KKT system [[2hI, A^T], [A, 0]].

    Sparse (SuperLU): dense multithreaded BLAS crawls when the 2 cores are shared.
    """
    A = sp.csr_matrix(moment_matrix(N, T))
    h = T / N
    K = sp.bmat([[2.0 * h * sp.identity(N), A.T], [A, None]], format="csc")
    sol = scipy.sparse.linalg.spsolve(K, np.concatenate([np.zeros(N), rhs(S)]))
    u = sol[:N]
    return h * u @ u, u


def solve_energy_nullspace(S, T, N):
    """Same problem: u = u_p + Z z, z = argmin |u_p + Z z| (scipy.linalg.lstsq)."""
    A = moment_matrix(N, T)
    h = T / N
    u_p = scipy.linalg.lstsq(A, rhs(S))[0]
    Z = scipy.linalg.null_space(A)
    z = scipy.linalg.lstsq(Z, -u_p)[0]
    u = u_p + Z @ z
    return h * u @ u, u


def interval_mean_jerk(kind, S, T, N):
    """Mean jerk of the closed-form profile on each interval: (q''(t_k+1) - q''(t_k)) / h."""
    t = grid(N, T)
    r = profiles.evaluate(kind, np.array([S]), T, t)
    return np.diff(r.qdd[:, 0]) / (T / N), r


def bound(kind, S, T):
    return {MINMAX_JERK: 32.0 * abs(S) / T**3, MIN_ENERGY: 720.0 * S**2 / T**5}[kind]


# --------------------------------------------------------------------------- Section 3: LP
@pytest.mark.parametrize("N", GRIDS)
@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_lp_min_max_jerk_approaches_bang_bang_from_above(S, T, N):
    z, u = solve_minmax_lp(S, T, N)
    ref = bound(MINMAX_JERK, S, T)
    assert z >= ref * (1 - LP_TOL)
    assert z <= ref * 1.01
    if N % 4 == 0:  # the bang-bang profile is itself a grid point: the optimum is exact
        assert z == pytest.approx(ref, rel=LP_TOL)
    else:  # switches fall inside an interval: strictly above, by O(1/N^2)
        assert z > ref * (1 + 1e-6)
    # The LP's control really meets the boundary conditions (independent simulation).
    np.testing.assert_allclose(simulate(u, T)[-1], rhs(S), atol=1e-6 * max(1.0, abs(S)))


@pytest.mark.parametrize("N", GRIDS)
@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_lp_solution_is_bang_bang(S, T, N):
    z, u = solve_minmax_lp(S, T, N)
    mid = (np.arange(N) + 0.5) * T / N
    expected = np.sign(S) * np.where((mid < T / 4) | (mid >= 3 * T / 4), 1.0, -1.0)
    # Away from the intervals containing / touching a switch, u = +-z with the +,-,+ pattern.
    away = (np.abs(mid - T / 4) > T / N) & (np.abs(mid - 3 * T / 4) > T / N)
    np.testing.assert_allclose(u[away], z * expected[away], atol=1e-6 * z)
    if N % 4 == 0:  # switches on grid points: bang-bang everywhere, switches exactly at T/4, 3T/4
        np.testing.assert_allclose(u, z * expected, atol=1e-6 * z)
        flips = np.flatnonzero(np.diff(np.sign(u))) + 1
        np.testing.assert_array_equal(flips, [N // 4, 3 * N // 4])
    # And the LP optimum matches the closed-form profile's jerk where it is bang-bang.
    ujerk, _ = interval_mean_jerk(MINMAX_JERK, S, T, N)
    # (off-grid the LP's level z sits O(1/N^2) above 32 |S| / T^3)
    np.testing.assert_allclose(u[away], ujerk[away], rtol=1e-6 if N % 4 == 0 else 1e-4)


# --------------------------------------------------------------------------- Section 4: QP
@pytest.mark.parametrize("N", GRIDS)
@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_qp_min_energy_approaches_quintic_from_above(S, T, N):
    J, u = solve_energy_kkt(S, T, N)
    ref = bound(MIN_ENERGY, S, T)
    assert J > ref  # never below the continuous optimum (here by ~5/N^2, far above rounding)
    assert J <= ref * 1.01
    np.testing.assert_allclose(simulate(u, T)[-1], rhs(S), atol=1e-9 * max(1.0, abs(S)))


@pytest.mark.parametrize("S,T", CASES[1:2], ids=CASE_IDS[1:2])
def test_qp_kkt_matches_nullspace_least_squares(S, T):
    # Second, independent solution path (dense SVD + lstsq; run once, it is the slow one).
    N = 401
    J, u = solve_energy_kkt(S, T, N)
    J2, u2 = solve_energy_nullspace(S, T, N)
    assert J2 == pytest.approx(J, rel=1e-9)
    np.testing.assert_allclose(u2, u, atol=1e-8 * 60 * abs(S) / T**3)


@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_qp_solution_approaches_quintic_jerk_and_states(S, T):
    N = 400
    _, u = solve_energy_kkt(S, T, N)
    t = grid(N, T)
    mid = (t[:-1] + t[1:]) / 2
    r_mid = profiles.min_energy(np.array([S]), T, mid)
    jpeak = 60 * abs(S) / T**3
    np.testing.assert_allclose(u, r_mid.qddd[:, 0], atol=1e-3 * jpeak)
    # The discrete optimum's trajectory lies on the quintic at every node.
    x = simulate(u, T)
    r = profiles.min_energy(np.array([S]), T, t)
    # (within 1e-4 of each peak; the observed gap is ~3e-5 = O(1/N^2))
    pk = profiles.peaks(MIN_ENERGY, np.array([S]), T)
    np.testing.assert_allclose(x[:, 0], r.q[:, 0], atol=1e-4 * abs(S))
    np.testing.assert_allclose(x[:, 1], r.qd[:, 0], atol=1e-4 * pk.velocity[0])
    np.testing.assert_allclose(x[:, 2], r.qdd[:, 0], atol=1e-4 * pk.acceleration[0])


def test_qp_converges_monotonically_from_above():
    # Nested grids (N -> 2N) enlarge the feasible set, so the optimum cannot rise;
    # the excess shrinks like 1/N^2 (about 5/N^2 relative).
    S, T = -0.7, 1.3
    ref = bound(MIN_ENERGY, S, T)
    excess = np.array([solve_energy_kkt(S, T, N)[0] / ref - 1 for N in (50, 100, 200, 400)])
    assert np.all(excess > 0)
    assert np.all(np.diff(excess) < 0)
    np.testing.assert_allclose(excess[1:] / excess[:-1], 0.25, rtol=0.02)


def test_lp_converges_from_above_off_grid():
    # N odd: the switches never fall on the grid; the excess shrinks with N.
    S, T = 1.0, 1.0
    ref = bound(MINMAX_JERK, S, T)
    excess = np.array([solve_minmax_lp(S, T, N)[0] / ref - 1 for N in (101, 201, 401)])
    assert np.all(excess > 1e-7)
    assert np.all(np.diff(excess) < 0)


# --------------------------------------------------------------------------- profiles as feasible points
@pytest.mark.parametrize("kind", [MINMAX_JERK, MIN_ENERGY])
@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_profiles_meet_boundary_conditions_on_grid(kind, S, T):
    N = 400
    u, r = interval_mean_jerk(kind, S, T, N)
    # Boundary conditions at the grid's end nodes.
    np.testing.assert_allclose([r.q[0, 0], r.qd[0, 0], r.qdd[0, 0]], 0.0, atol=1e-12)
    np.testing.assert_allclose([r.q[-1, 0], r.qd[-1, 0], r.qdd[-1, 0]], rhs(S), atol=1e-12)
    # The profile's interval-mean jerk as a control of the discretised problem.
    resid = moment_matrix(N, T) @ u - rhs(S)
    if kind == MINMAX_JERK:
        # Piecewise-constant jerk with switches on the grid: exactly feasible, and the
        # zero-order-hold states are the profile's states at every node.
        np.testing.assert_allclose(resid, 0.0, atol=1e-12 * max(1.0, abs(S)))
        x = simulate(u, T)
        np.testing.assert_allclose(x, np.column_stack([r.q[:, 0], r.qd[:, 0], r.qdd[:, 0]]),
                                   atol=1e-11 * max(1.0, abs(S)) / min(1.0, T) ** 2)
    else:
        # The quintic's jerk is not piecewise constant: feasible up to O(h^2).
        h = T / N
        assert resid[2] == pytest.approx(0.0, abs=1e-9 * abs(S) / T**2)
        assert abs(resid[0]) < 10 * h**2 * abs(S) and abs(resid[1]) < 10 * h**2 * abs(S) / T


@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_profiles_as_feasible_points_bound_the_optima(S, T):
    """Sandwich: continuous optimum <= discrete optimum <= cost of the profile as a grid point."""
    N = 400
    A, b, h = moment_matrix(N, T), rhs(S), T / N
    ub, _ = interval_mean_jerk(MINMAX_JERK, S, T, N)  # exactly feasible (switches on grid)
    uq, _ = interval_mean_jerk(MIN_ENERGY, S, T, N)
    uq = uq - A.T @ np.linalg.solve(A @ A.T, A @ uq - b)  # minimal correction to feasibility
    np.testing.assert_allclose(A @ uq, b, atol=1e-12 * max(1.0, abs(S)))
    z_lp, _ = solve_minmax_lp(S, T, N)
    J_qp, _ = solve_energy_kkt(S, T, N)
    # min max |u|: 32 <= LP <= bang-bang (== here)  <  quintic ~ 60
    assert bound(MINMAX_JERK, S, T) * (1 - LP_TOL) <= z_lp <= np.abs(ub).max() * (1 + LP_TOL)
    assert np.abs(ub).max() == pytest.approx(32 * abs(S) / T**3, rel=1e-9)
    assert np.abs(uq).max() == pytest.approx(60 * abs(S) / T**3, rel=0.01)
    # min int u^2: 720 < QP <= projected quintic  <  bang-bang 1024. The projected
    # interval means of the quintic jerk are in fact the discrete optimum itself (both lie
    # in range(A^T) and satisfy A u = b), so the upper bound is attained to rounding.
    Jq, Jb = h * uq @ uq, h * ub @ ub
    assert bound(MIN_ENERGY, S, T) < J_qp <= Jq * (1 + 1e-12)
    assert J_qp == pytest.approx(Jq, rel=1e-10)
    assert Jq == pytest.approx(720 * S**2 / T**5, rel=1e-3)
    assert Jb == pytest.approx(1024 * S**2 / T**5, rel=1e-9)


# --------------------------------------------------------------------------- cross-check
@pytest.mark.parametrize("S,T", CASES, ids=CASE_IDS)
def test_each_profile_is_optimal_only_for_its_own_cost(S, T):
    S1 = np.array([S])
    pb = profiles.peaks(MINMAX_JERK, S1, T)
    pq = profiles.peaks(MIN_ENERGY, S1, T)
    # Closed forms (ERRATA table) ...
    assert pb.jerk_energy[0] == pytest.approx(1024 * S**2 / T**5)
    assert pq.jerk_energy[0] == pytest.approx(720 * S**2 / T**5)
    assert pb.jerk[0] == pytest.approx(32 * abs(S) / T**3)
    assert pq.jerk[0] == pytest.approx(60 * abs(S) / T**3)
    # ... confirmed by evaluating the profiles on a fine grid. Bang-bang: jerk is
    # constant on each interval (switches on nodes), so the midpoint rule is exact.
    # Quintic: jerk^2 is a quartic, Simpson per interval errs by O(h^4) ~ 1e-15.
    n = 4000
    t = grid(n, T)
    m = (t[:-1] + t[1:]) / 2
    eb = profiles.minmax_jerk(S1, T, np.concatenate([t, m])).qddd[:, 0]
    eq = profiles.min_energy(S1, T, np.concatenate([t, m])).qddd[:, 0]
    Eb = np.sum(eb[n + 1:] ** 2) * (T / n)
    jn, jm = eq[: n + 1], eq[n + 1:]
    Eq = np.sum((jn[:-1] ** 2 + 4 * jm**2 + jn[1:] ** 2) / 6) * (T / n)
    assert Eb == pytest.approx(1024 * S**2 / T**5, rel=1e-9)
    assert Eq == pytest.approx(720 * S**2 / T**5, rel=1e-9)
    assert np.abs(eb).max() == pytest.approx(32 * abs(S) / T**3, rel=1e-12)
    assert np.abs(eq).max() == pytest.approx(60 * abs(S) / T**3, rel=1e-12)
    # Each is beaten on the other's cost, and by the discrete optimum of that cost.
    assert Eb > Eq and np.abs(eq).max() > np.abs(eb).max()
    z_lp, _ = solve_minmax_lp(S, T, 400)
    J_qp, _ = solve_energy_kkt(S, T, 400)
    assert np.abs(eq).max() > 1.8 * z_lp  # 60 / 32 = 1.875
    assert Eb > 1.4 * J_qp  # 1024 / 720 = 1.42
