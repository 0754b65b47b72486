"""The Section 5 kinds (issue 11, section 3) on problems whose answer is known, against
their own baseline, under grid refinement, and against the peers (Ruckig on a single
joint, TOPP-RA on the Section 6 line). Coarse grids keep the run short.
"""
import numpy as np
import pinocchio as pin
import pytest
import ruckig
import toppra
import toppra.algorithm
import toppra.constraint

from minjerk_planner import dynamic_timing as dt, kinematics as kin, profiles
from minjerk_planner import section5 as s5
from minjerk_planner.dynamics import build_torque_model
from minjerk_planner.path import CartesianPath
from minjerk_planner.timing import DurationTooShort
from puma_description import load_table

TABLE = load_table()
N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
CONF = "right up flip"
T_PAPER = 1.8
MINMAX, ENERGY = s5.CARTESIAN_MINMAX_JERK, s5.CARTESIAN_MIN_ENERGY
# A single-joint move (joint 2 by 1 rad, the others still), inside the limits.
Q0 = np.array([0.0, 0.2, -0.5, 0.0, 0.0, 0.0])
QF = Q0 + np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
T_JOINT = 2.0


@pytest.fixture(scope="module")
def tm():
    return build_torque_model(TABLE)


@pytest.fixture(scope="module")
def line():
    T0 = kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A)
    T1 = kin.pose_from_pnoa((0.4, 0.4, -0.2), N, O, A)
    q0, _ = kin.ikine(T0, TABLE, CONF)
    return CartesianPath(T0, T1, q0, TABLE, CONF)


@pytest.fixture(scope="module")
def joint_problems():
    path = s5.JointLinePath(Q0, QF)
    return {n: s5.Section5Problem(path, TABLE, None, n_intervals=n) for n in (16, 32)}


@pytest.fixture(scope="module")
def line_problem(line, tm):
    return s5.Section5Problem(line, TABLE, tm, n_intervals=32)


@pytest.fixture(scope="module")
def line_solutions(line_problem):
    return {k: line_problem.solve(k, T_PAPER) for k in s5.SECTION5_KINDS}


def check_verified(problem, traj):
    """What every returned trajectory must satisfy, re-checked here on a finer grid."""
    for kind, ratio in problem.verify(traj).items():
        assert ratio.max() <= 1.0 + s5.LIMIT_RTOL, kind
    t = problem.fine_times(traj, per_interval=40)
    sg, sd, sdd, _ = traj.path_parameter(t)
    assert sd.min() >= -1e-9 * sd.max()
    q, qd, qdd, _ = problem.samples(traj, np.array([0.0, traj.duration]))
    np.testing.assert_allclose(q, problem.path(np.array([0.0, 1.0]), 0), atol=1e-12)
    assert np.abs(qd).max() < 1e-12 and np.abs(qdd).max() < 1e-9
    return t


# ---------------------------------------------------------------- known answers


def test_min_energy_on_a_joint_line_is_the_quintic(joint_problems):
    # Piecewise-constant jerk approximating the quintic's parabola: the position error
    # falls as h^2 (measured 5.6e-4 rad at N = 16, 1.4e-4 at N = 32 for S = 1 rad).
    t = np.linspace(0.0, T_JOINT, 4001)
    ref = profiles.min_energy(QF - Q0, T_JOINT, t)
    err, cost = {}, {}
    for n, prob in joint_problems.items():
        traj = prob.solve(ENERGY, T_JOINT)
        check_verified(prob, traj)
        q = prob.samples(traj, t)[0]
        err[n] = np.abs(q - (Q0 + ref.q)).max()
        cost[n] = traj.cost
    assert err[32] < 2e-4
    assert 3.5 < err[16] / err[32] < 4.5  # second order
    # The quintic's cost 720 S^2 / T^5 is the infimum: the discrete optimum is above it, by O(h^2).
    exact = 720.0 / T_JOINT**5
    assert exact < cost[32] < cost[16] and cost[32] < exact * 1.01


def test_minmax_jerk_on_a_joint_line_is_the_bang_bang(joint_problems):
    # With N a multiple of 4 the bang-bang is exactly representable: equal to IPOPT's tolerance.
    prob = joint_problems[32]
    traj = prob.solve(MINMAX, T_JOINT)
    check_verified(prob, traj)
    t = np.linspace(0.0, T_JOINT, 4001)
    ref = profiles.minmax_jerk(QF - Q0, T_JOINT, t)
    q, qd, qdd, qddd = prob.samples(traj, t)
    np.testing.assert_allclose(q, Q0 + ref.q, atol=1e-8)
    np.testing.assert_allclose(qdd, ref.qdd, atol=1e-6)
    assert traj.cost == pytest.approx(32.0 / T_JOINT**3, rel=1e-7)


def test_minimum_time_on_a_joint_line_against_ruckig(joint_problems):
    # The jerk-limited time-optimal single-joint motion is Ruckig's; ours has N constant-jerk
    # pieces between fixed path points, so it is above it and converges (N = 16: 1.0 %,
    # N = 32: 0.14 % above).
    inp = ruckig.InputParameter(6)
    inp.current_position, inp.target_position = Q0.tolist(), QF.tolist()
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = TABLE.v_max, TABLE.a_max, TABLE.j_max
    traj_r = ruckig.Trajectory(6)
    assert ruckig.Ruckig(6).calculate(inp, traj_r) == ruckig.Result.Working
    T16, T32 = (joint_problems[n].minimum_time().duration for n in (16, 32))
    assert traj_r.duration * (1 - 1e-9) < T32 < T16
    assert T32 < traj_r.duration * 1.002


def test_duration_zero_is_the_minimum_time(joint_problems):
    prob = joint_problems[16]
    traj = prob.solve(ENERGY, 0.0)
    best = prob.minimum_time()
    assert traj.duration == best.duration == traj.t_min and traj.kind == ENERGY
    check_verified(prob, traj)
    # At T_min some limit is active.
    assert max(r.max() for r in traj.peak_ratio.values()) == pytest.approx(1.0, abs=1e-6)


# ---------------------------------------------------------------- the Section 6 line


@pytest.mark.parametrize("kind", s5.SECTION5_KINDS)
def test_section6_line_verified_and_on_the_line(kind, line, line_problem, line_solutions):
    traj = line_solutions[kind]
    assert traj.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    t = check_verified(line_problem, traj)
    q = line_problem.samples(traj, t[::7])[0]
    assert line.line_error(q).max() < 1e-9
    assert set(traj.peak_ratio) == {"velocity", "acceleration", "jerk", "effort"}


def triangular_cost(problem, kind, T):
    t = np.linspace(0.0, T, 20001)
    sig = s5.shape_trajectory(dt.triangular_shape, T, t)
    return s5.jerk_cost(kind, t, s5.joint_samples(problem.path, *sig)[3], problem.R)


@pytest.mark.parametrize("kind", s5.SECTION5_KINDS)
def test_each_kind_beats_the_triangular_profile_at_the_same_T(kind, line_problem, line_solutions):
    traj = line_solutions[kind]
    own = line_problem.cost(traj)
    tri = triangular_cost(line_problem, kind, T_PAPER)
    assert own <= tri
    other = MINMAX if kind == ENERGY else ENERGY
    # and each is worse than the other kind on the other's cost
    assert line_problem.cost(line_solutions[other], kind) >= own * (1 - 1e-6)


@pytest.mark.parametrize("kind, n", [(ENERGY, 32), (MINMAX, 64)])
def test_costs_converge_under_grid_refinement(kind, n, line, tm, line_solutions):
    # min_energy converges as h^2 (N = 32 -> 64: 0.33 %, 64 -> 128: 0.08 %); minmax_jerk,
    # whose peak lies between the NLP's points, as h (3.8 % at 16 -> 32, 1.3 % at 32 -> 64,
    # 0.60 % at 64 -> 128).
    coarse = s5.Section5Problem(line, TABLE, tm, n_intervals=n) if n != 32 else None
    c_n = coarse.solve(kind, T_PAPER, warm=line_solutions[kind]).cost if coarse else line_solutions[kind].cost
    fine = s5.Section5Problem(line, TABLE, tm, n_intervals=2 * n)
    c_2n = fine.solve(kind, T_PAPER, warm=line_solutions[kind]).cost
    assert c_2n < c_n  # a finer grid can only do better (the coarse solution is representable)
    assert c_2n == pytest.approx(c_n, rel=0.01)


def toppra_duration(path, grid=201):
    """TOPP-RA on the same path with the same velocity and acceleration limits (no jerk)."""
    s = np.linspace(0.0, 1.0, 401)
    geom = toppra.SplineInterpolator(s, path(s, 0))
    cons = [toppra.constraint.JointVelocityConstraint(np.column_stack([-TABLE.v_max, TABLE.v_max])),
            toppra.constraint.JointAccelerationConstraint(np.column_stack([-TABLE.a_max, TABLE.a_max]))]
    inst = toppra.algorithm.TOPPRA(cons, geom, gridpoints=np.linspace(0.0, 1.0, grid),
                                   parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory()
    assert traj is not None, "TOPP-RA found no parameterisation"
    return traj


def test_ordering_toppra_section5_triangular(line, tm, line_problem):
    # Same path, same v/a limits; Section 5 adds the jerk and torque limits (a subset
    # of TOPP-RA's feasible set), the triangular profile is one point of Section 5's.
    best = line_problem.minimum_time()
    check_verified(line_problem, best)
    tri = dt.path_t_min(line, TABLE, tm)
    top = toppra_duration(line)
    assert top.duration < best.duration < tri.t_min
    # TOPP-RA's trajectory also respects the full torque model (so adding the torque
    # limits would not change it on this move), but not the jerk limits.
    t = np.linspace(0.0, top.duration, 2001)
    q, qd, qdd = top(t), top(t, 1), top(t, 2)
    model, data = tm.model, tm.data
    tau = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd)])
    tau += tm.viscous * qd + np.where(qd > 0, tm.coulomb_pos, -tm.coulomb_neg) * (qd != 0)
    assert (np.abs(tau) / tm.tau_max).max() < 1.0
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
    assert (np.abs(jerk) / TABLE.j_max).max() > 1.0


# ---------------------------------------------------------------- refusals


def test_infeasible_duration_refused_with_t_min(line_problem):
    with pytest.raises(DurationTooShort, match=r"below T_min = 0\.8\d+ s") as e:
        line_problem.solve(ENERGY, 0.5)
    assert "jerk and torque limits" in str(e.value)


def test_solver_failure_is_an_error_with_ipopts_status(monkeypatch, line, tm):
    monkeypatch.setitem(s5.IPOPT_OPTIONS, "ipopt.max_iter", 2)
    prob = s5.Section5Problem(line, TABLE, tm, n_intervals=16)
    with pytest.raises(s5.SolverError, match="Maximum_Iterations_Exceeded"):
        prob.minimum_time()


def test_a_failed_solve_is_tried_again_with_the_fallback_options(monkeypatch, line, tm, line_problem):
    # The primary options made to fail (2 iterations): the fallback (IPOPT's monotone barrier)
    # still finds the same minimum time.
    monkeypatch.setitem(s5.IPOPT_KIND, "min_time", {**s5.IPOPT_KIND["min_time"], "ipopt.max_iter": 2})
    prob = s5.Section5Problem(line, TABLE, tm, n_intervals=32)
    best = prob.minimum_time()
    check_verified(prob, best)
    assert best.iterations > 2
    assert best.duration == pytest.approx(line_problem.minimum_time().duration, rel=1e-6)


def test_a_solve_has_a_bounded_wall_time(monkeypatch, line, tm):
    # Each IPOPT run stops at its wall-time limit, and no further run starts once the request's
    # budget is spent: the error says so, with IPOPT's status.
    monkeypatch.setitem(s5.IPOPT_OPTIONS, "ipopt.max_wall_time", 1e-4)
    monkeypatch.setattr(s5, "REQUEST_WALL_LIMIT", 1e-6)
    prob = s5.Section5Problem(line, TABLE, tm, n_intervals=16)
    with pytest.raises(s5.SolverError, match="Maximum_WallTime_Exceeded; no further try"):
        prob.minimum_time()


def test_bad_inputs_refused(line, joint_problems):
    prob = joint_problems[16]
    with pytest.raises(ValueError, match="unknown Section 5 kind"):
        prob.solve("cartesian_triangular", 1.0)
    with pytest.raises(ValueError, match="finite number >= 0"):
        prob.solve(ENERGY, -1.0)
    with pytest.raises(ValueError, match="multiple of 4"):
        s5.Section5Problem(line, TABLE, None, n_intervals=30)
    with pytest.raises(ValueError, match="R must be 6 finite weights"):
        s5.Section5Problem(line, TABLE, None, n_intervals=16, R=[1.0, 2.0])
    far = s5.JointLinePath(Q0, Q0 + np.array([0.0, 0.0, 0.0, 0.0, 3.0, 0.0]))
    with pytest.raises(ValueError, match="leaves joint 5's position limits"):
        s5.Section5Problem(far, TABLE, None, n_intervals=16)


def test_energy_weights_shift_the_optimum(line, line_problem, line_solutions):
    # R weights the joints' jerks: heavy weight on joint 6 lowers its share.
    heavy = s5.Section5Problem(line, TABLE, line_problem.tm, n_intervals=32, R=[1, 1, 1, 1, 1, 100])
    traj = heavy.solve(ENERGY, T_PAPER)
    t = heavy.fine_times(traj)
    j6 = lambda tr: np.trapezoid(line_problem.samples(tr, t)[3][:, 5] ** 2, t)  # noqa: E731
    assert j6(traj) < j6(line_solutions[ENERGY])


# ---------------------------------------------------------------- the NLP on the sigma grid


def test_one_nlp_serves_every_path(line, tm, line_problem):
    # A second path (another line) gets the first path's solver objects: no new NLP per path.
    T0 = kin.pose_from_pnoa((0.1, 0.45, 0.1), N, O, A)
    T1 = kin.pose_from_pnoa((0.35, 0.35, -0.15), N, O, A)
    q0, _ = kin.ikine(T0, TABLE, CONF)
    other = s5.Section5Problem(CartesianPath(T0, T1, q0, TABLE, CONF), TABLE, tm, n_intervals=32)
    for kind in s5.SOLVER_KINDS:
        assert other._solver(kind) is line_problem._solver(kind)
    best = other.minimum_time()
    check_verified(other, best)
    assert best.duration != pytest.approx(line_problem.minimum_time().duration, rel=1e-3)


def test_the_cold_start_is_the_triangular_profile_exactly(line, tm, line_problem):
    # The sigma grid is the triangular profile's sigma at equal times: that profile satisfies
    # the NLP's integration rows exactly, at any T, and its knots are at T k / N.
    prob, N_ = line_problem, line_problem.N
    for kind in s5.SOLVER_KINDS:
        T = 1.3
        entry = prob._solver(kind)
        x0 = prob._initial(kind, T, None)
        g = s5.ca.Function("g", [entry.nlp["x"], entry.nlp["p"]], [entry.nlp["g"]])
        rows = np.asarray(g(x0, prob._params(kind, T, np.ones(prob._n_state + prob.n)))).ravel()
        eq = entry.lbg == entry.ubg
        assert np.abs(rows[eq] - entry.lbg[eq]).max() < 1e-12, kind
        np.testing.assert_allclose(x0[3 * N_ + 2:4 * N_ + 2], T / N_, rtol=1e-15)
    # The NLP's parameters are the path's own functions at the grid's points.
    s = np.concatenate([prob.sigma, prob.sigma_inner])
    for mine, true in zip(prob.functions, s5._path_families(line, tm, prob.sigma)):
        np.testing.assert_array_equal(mine, true)
    assert np.all(np.diff(prob.sigma) > 0) and np.all((prob.sigma_inner > prob.sigma[:-1]) &
                                                      (prob.sigma_inner < prob.sigma[1:]))
    assert s.size == 2 * N_ + 1


def test_a_warm_start_from_another_problem_still_solves(line, line_problem, line_solutions):
    """Multipliers carry over only within a problem; a primal from another problem (here
    another R) that sends IPOPT astray is tried again from the triangular profile."""
    heavy = s5.Section5Problem(line, TABLE, line_problem.tm, n_intervals=32, R=[1, 1, 1, 1, 1, 100])
    cold = heavy.solve(ENERGY, T_PAPER)
    warm = heavy.solve(ENERGY, T_PAPER, warm=line_solutions[ENERGY])
    assert warm.cost == pytest.approx(cold.cost, rel=1e-6)
    check_verified(heavy, warm)


def test_prebuild_builds_what_solve_uses(joint_problems):
    prob = joint_problems[16]
    took = s5.prebuild(n_joints=6, n_intervals=16, torque=False)
    assert took >= 0.0
    key = s5._nlp_key(ENERGY, 16, 6, False, "warm")
    assert key in s5._NLP_CACHE and prob._solver(ENERGY, "warm") is s5._NLP_CACHE[key]
    with pytest.raises(ValueError, match="unknown solver kind"):
        s5.prebuild(kinds=("cartesian_triangular",))


def test_planning_prebuild_is_what_plan_uses(line):
    from minjerk_planner import planning

    with pytest.raises(planning.PlanningError, match="unknown Section 5 kinds"):
        planning.prebuild_section5(TABLE, kinds=("minmax_jerk",))
    planning.prebuild_section5(TABLE, kinds=())  # the minimum-time solvers only
    built = s5._NLP_CACHE[s5._nlp_key("min_time", planning.SECTION5_INTERVALS, TABLE.n, True, "cold")]
    problem, _ = planning._section5_problem(line, TABLE, None)
    assert problem._solver("min_time") is built


def test_minmax_back_off_resolve_converges(line_problem):
    """At 1.25 T_min the Section 6 line's minmax solution overshoots joint 4's acceleration
    between the NLP's points; the back-off re-solve starts from that primal without its
    multipliers (with them, IPOPT's warm start stalled for thousands of iterations)."""
    T = 1.25 * line_problem.minimum_time().t_min
    traj = line_problem.solve(MINMAX, T)
    check_verified(line_problem, traj)
    assert traj.backoffs >= 1
    assert traj.iterations < 200, traj.iterations
    # No worse than the energy optimum's own peak of sum |q'''| at the same T.
    energy = line_problem.solve(ENERGY, T)
    assert traj.cost <= line_problem.cost(energy, MINMAX) * (1 + 1e-9)


# A random line (seed 5 of the robustness sweep, bench/README.md) whose minimum-time solution
# overshoots joint 4's jerk by 9.5 % inside an interval, then its acceleration by 1.6e-3, which
# a back-off at a fixed gain shrank only 2.5x per round: six back-offs were not enough.
SWEEP_Q0 = np.array([-1.7253721153334083, 1.770615249221915, -3.491375477841348,
                     -1.6060997863218884, -0.4925006725454124, 0.7165022752341237])
SWEEP_T1 = np.array([[-0.6094486306916532, 0.49862491011715543, -0.6163972465534927, -0.3450119443257059],
                     [0.5682047852507606, -0.2675046595072539, -0.7781931502911376, -0.02058399212263656],
                     [-0.5529156251782053, -0.8245086149656452, -0.12029071153346528, 0.42188977674728295],
                     [0.0, 0.0, 0.0, 1.0]])


def test_back_off_tightens_harder_when_a_limit_overshoots_again(tm):
    from minjerk_planner import planning

    path = CartesianPath(kin.fkine(SWEEP_Q0, TABLE), SWEEP_T1, SWEEP_Q0, TABLE, kin.configuration_of(SWEEP_Q0, TABLE))
    prob = s5.Section5Problem(path, TABLE, tm, n_intervals=planning.SECTION5_INTERVALS)
    best = prob.minimum_time()
    check_verified(prob, best)
    assert 1 <= best.backoffs <= 3
    # and what the planner then resamples (finer than the solver) stays within its tolerance
    req = planning.MotionRequest(start_joints=SWEEP_Q0, goal_pose=(SWEEP_T1[:3, 3], SWEEP_T1[:3, 0], SWEEP_T1[:3, 1],
                                                                  SWEEP_T1[:3, 2]),
                                 kind=ENERGY, sample_period=0.001, duration=0.0)
    assert planning.plan(req, TABLE).duration == pytest.approx(best.duration, rel=1e-9)
