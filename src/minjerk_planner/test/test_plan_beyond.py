"""plan() beyond the paper's four rest-to-rest kinds: dynamic timing, the Section 5 kinds,
moving starts and vias, and the fine-resampling guard. Oracles: Pinocchio's rnea (torque),
the closed-form FK (the line), the trajectory objects resampled finely here."""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from minjerk_planner import kinematics as kin, planning
from minjerk_planner.dynamics import default_urdf_path
from minjerk_planner.planning import MotionPlan, MotionRequest, PlanningError, plan
from minjerk_planner.trajectory import ProfileTrajectory
from puma_description import load_table

TABLE = load_table()
Q_PAPER = np.array([1.955, 1.557, -3.647, 0.685, 0.635, -0.581])
POSE = ((0.4, 0.4, -0.2), (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
Q0 = np.zeros(6)
QF = np.array([0.5, 0.3, -0.2, 0.1, 0.2, 0.3])
DT = 0.01
# Joint 2 weakened so that its torque, not a kinematic limit, sets T_min of this move.
WEAK = dataclasses.replace(TABLE, tau_max=TABLE.tau_max * np.array([1.0, 0.45, 1.0, 1.0, 1.0, 1.0]))
LIFT = np.array([0.0, 1.5, 0.0, 0.0, 0.0, 0.0])


def req(**kw):
    base = dict(start_joints=Q0, goal_joints=QF, kind="min_energy", sample_period=DT)
    return MotionRequest(**{**base, **kw})


def fine(p, points=6001):
    t = np.union1d(np.linspace(0.0, p.duration, points), p.time)
    return t, p.trajectory.at_time(t)


def rnea_torque(table, q, qd, qdd, direction):
    """Pinocchio on the URDF with the table's armature and friction, independently of dynamics.py."""
    model = pin.buildModelFromUrdf(str(default_urdf_path()))
    model.armature = np.asarray(table.armature, float)
    data = model.createData()
    tau = np.array([pin.rnea(model, data, a, b, c) for a, b, c in zip(q, qd, qdd)])
    sgn = np.where(qd != 0, np.sign(qd), direction)
    coul = np.where(sgn > 0, table.coulomb_pos, np.where(sgn < 0, -table.coulomb_neg, 0.0))
    return tau + table.viscous * qd + coul


def assert_within(p, table, rtol):
    t, r = fine(p)
    for x, cap in ((r.qd, table.v_max), (r.qdd, table.a_max), (r.qddd, table.j_max)):
        assert np.all(np.abs(x) <= cap * (1 + rtol))
    return t, r


# ------------------------------------------------------------------ timing


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_dynamic_timing_binds_the_torque_exactly(kind):
    kin_plan = plan(req(kind=kind, goal_joints=LIFT), WEAK)
    dyn = plan(req(kind=kind, goal_joints=LIFT, timing="dynamic"), WEAK)
    assert dyn.duration > kin_plan.duration * 1.01
    assert dyn.binding_limit.startswith("joint_2 effort")
    t, r = assert_within(dyn, WEAK, 1e-9)
    tau = rnea_torque(WEAK, r.q, r.qd, r.qdd, np.sign(LIFT))
    ratio = np.abs(tau).max(0) / WEAK.tau_max
    assert ratio[1] == pytest.approx(1.0, abs=1e-6)  # active at T_min
    assert np.all(ratio <= 1 + 1e-6)
    # The plan's peaks come from its 2001-point resampling, this one from 6001 points.
    np.testing.assert_allclose(dyn.peak_effort, np.abs(tau).max(0), rtol=1e-5, atol=1e-9)
    # 1 % faster violates it (the same profile, time-scaled), and plan() refuses that duration.
    fast = ProfileTrajectory(kind, Q0, LIFT, 0.99 * dyn.duration)
    rf = fast.at_time(np.linspace(0.0, fast.T, 4001))
    assert np.abs(rnea_torque(WEAK, rf.q, rf.qd, rf.qdd, np.sign(LIFT))[:, 1]).max() > WEAK.tau_max[1]
    with pytest.raises(PlanningError, match="torque"):
        plan(req(kind=kind, goal_joints=LIFT, timing="dynamic", duration=0.99 * dyn.duration), WEAK)


def test_kinematic_plan_reports_limits_and_binding():
    p = plan(req(kind="minmax_jerk"), TABLE)
    np.testing.assert_array_equal(p.jerk_limits, TABLE.j_max)
    np.testing.assert_array_equal(p.effort_limits, TABLE.tau_max)
    assert p.peak_effort is None and p.timing == "kinematic"
    j = int(p.binding_limit.split()[0].split("_")[1]) - 1
    limit = p.binding_limit.split()[1]
    peak = {"velocity": p.peak_velocity, "acceleration": p.peak_acceleration, "jerk": p.peak_jerk}[limit]
    cap = {"velocity": TABLE.v_max, "acceleration": TABLE.a_max, "jerk": TABLE.j_max}[limit]
    assert peak[j] == pytest.approx(cap[j], rel=1e-9)


def test_dynamic_timing_of_the_triangular_line():
    k = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_triangular", sample_period=DT),
             TABLE)
    d = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_triangular", sample_period=DT,
                           timing="dynamic"), TABLE)
    assert d.duration >= k.duration * (1 - 1e-9)
    assert d.peak_effort is not None and np.all(d.peak_effort <= TABLE.tau_max * (1 + 1e-6))


@pytest.mark.parametrize("kw,needle", [
    (dict(timing="fast"), "unknown timing"),
    (dict(kind="cartesian_constant_velocity", goal_joints=None, goal_pose=POSE, start_joints=Q_PAPER,
          timing="dynamic"), "impulsive"),
    (dict(start_velocities=[9.0, 0, 0, 0, 0, 0]), "beyond its limit"),
    (dict(start_accelerations=[0, 0, 0, 0, 0, 100.0]), "beyond its limit"),
    (dict(start_velocities=[0.1, 0, 0]), "6 values"),
    (dict(start_velocities=[0.1, 0, 0, 0, 0, 0], timing="dynamic"), "dynamic timing"),
    (dict(via_joints=[0.1, 0.2, 0.3]), "6 values per via"),
    (dict(via_joints=[0.1] * 6, via_poses=[0.0] * 12), "not both"),
    (dict(kind="cartesian_triangular", goal_joints=None, goal_pose=POSE, start_joints=Q_PAPER,
          start_velocities=[0.1, 0, 0, 0, 0, 0]), "joint kind"),
    (dict(cost_weights=[1.0] * 6), "cartesian_min_energy only"),
    (dict(via_joints=[0.0, 5.0, 0, 0, 0, 0]), "outside its limits"),
    (dict(via_joints=[0.2, 0.2, 0, 0, 0, 0], duration=0.05), "below T_min"),
    (dict(start_velocities=[1.0, 0, 0, 0, 0, 0], duration=0.05), "below T_min"),
])
def test_bad_requests_refused_with_reasons(kw, needle):
    with pytest.raises(PlanningError, match=needle):
        plan(req(**kw), TABLE)


# ------------------------------------------------------------------ Section 5


@pytest.fixture(scope="module")
def section5_plans():
    out = {}
    for kind in ("cartesian_minmax_jerk", "cartesian_min_energy"):
        for T in (0.0, 1.8):
            out[kind, T] = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind=kind, sample_period=DT,
                                              duration=T), TABLE)
    return out


@pytest.mark.parametrize("kind", ["cartesian_minmax_jerk", "cartesian_min_energy"])
def test_section5_kinds_follow_the_line_within_every_limit(kind, section5_plans):
    tri = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_triangular", sample_period=DT,
                             timing="dynamic"), TABLE)
    for T in (0.0, 1.8):
        p = section5_plans[kind, T]
        assert p.kind == kind and p.timing == "dynamic"
        if T == 0.0:
            assert p.duration == pytest.approx(p.t_min)
            assert p.t_min <= tri.duration  # the triangular profile is one feasible timing
        else:
            assert p.duration == pytest.approx(1.8)
        t, r = assert_within(p, TABLE, 1e-6)
        path = p.trajectory.path
        assert path.line_error(r.q).max() < 1e-9
        goal = kin.pose_from_pnoa(*POSE)
        np.testing.assert_allclose(kin.fkine(p.q[-1], TABLE), goal, atol=1e-9)
        np.testing.assert_allclose(p.qd[[0, -1]], 0.0, atol=1e-12)
        # The last sample is T rounded to a whole ns (as a message carries it): jerk x 0.5 ns.
        np.testing.assert_allclose(p.qdd[[0, -1]], 0.0, atol=1e-9 * np.abs(p.qddd).max())
        tau = rnea_torque(TABLE, r.q, r.qd, r.qdd, path(p.trajectory.law(t)[0], 1))
        assert np.all(np.abs(tau) <= TABLE.tau_max * (1 + 1e-6))
        # The solver's knots are sample times.
        knots = np.asarray(p.trajectory.law.kinks) * p.duration
        assert np.abs(p.time[np.searchsorted(p.time, knots - 1e-9)] - knots).max() < 1e-9
        assert p.peak_effort is not None and p.binding_limit


def test_section5_costs_beat_the_triangular_profile(section5_plans):
    from minjerk_planner import section5 as s5

    tri = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_triangular", sample_period=DT,
                             duration=1.8), TABLE)
    t = np.linspace(0.0, 1.8, 20001)
    j_tri = tri.trajectory.at_time(t).qddd
    for kind in s5.SECTION5_KINDS:
        j = section5_plans[kind, 1.8].trajectory.at_time(t).qddd
        assert s5.jerk_cost(kind, t, j) <= s5.jerk_cost(kind, t, j_tri) * (1 + 1e-3)


def test_section5_infeasible_duration_and_weights():
    with pytest.raises(PlanningError, match=r"below T_min = 0\.\d+"):
        plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_minmax_jerk", sample_period=DT,
                           duration=0.5), TABLE)
    base = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_min_energy",
                              sample_period=DT, duration=1.8), TABLE)
    R = np.array([1.0, 100.0, 1.0, 1.0, 1.0, 1.0])
    heavy = plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_min_energy",
                               sample_period=DT, duration=1.8, cost_weights=R), TABLE)
    e0, e1 = base.trajectory.jerk_energy(), heavy.trajectory.jerk_energy()
    assert e1[1] < e0[1]  # weighting joint 2's jerk lowers it
    assert (R * e1).sum() <= (R * e0).sum() * (1 + 1e-3)
    with pytest.raises(PlanningError, match="cost weights"):
        plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_min_energy",
                           sample_period=DT, duration=1.8, cost_weights=[1, -1, 1, 1, 1, 1]), TABLE)


# ------------------------------------------------------------------ moving start, vias


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_moving_start(kind):
    v0 = np.array([0.5, 0.0, 0.0, 0.0, 0.0, -0.3])
    a0 = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0]) if kind == "min_energy" else np.zeros(6)
    p = plan(req(kind=kind, start_velocities=v0, start_accelerations=a0), TABLE)
    np.testing.assert_allclose(p.q[0], Q0, atol=1e-12)
    np.testing.assert_allclose(p.qd[0], v0, atol=1e-12)
    np.testing.assert_allclose(p.qdd[0], a0, atol=1e-12)
    np.testing.assert_allclose(p.q[-1], QF, atol=1e-9)
    np.testing.assert_allclose(p.qd[-1], 0.0, atol=1e-9)
    assert p.duration == pytest.approx(p.t_min)
    assert_within(p, TABLE, 1e-9)
    slower = plan(req(kind=kind, start_velocities=v0, start_accelerations=a0, duration=2 * p.duration), TABLE)
    assert slower.duration == pytest.approx(2 * p.duration)
    assert_within(slower, TABLE, 1e-9)


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_via_joints_are_passed_at_sample_knots(kind):
    vias = np.array([[0.2, 0.5, 0.0, 0.0, 0.0, 0.0], [0.4, 0.1, -0.1, 0.0, 0.1, 0.2]])
    p = plan(req(kind=kind, via_joints=vias.ravel()), TABLE)
    assert p.via_times.shape == (2,) and 0 < p.via_times[0] < p.via_times[1] < p.duration
    np.testing.assert_allclose(p.trajectory.at_time(p.via_times).q, vias, atol=1e-9)
    k = np.searchsorted(p.time, p.via_times - 1e-9)
    np.testing.assert_allclose(p.time[k], p.via_times, atol=1e-9)
    np.testing.assert_allclose(p.q[k], vias, atol=1e-7)
    assert_within(p, TABLE, 1e-9)


def test_via_poses_by_ik_in_the_start_configuration():
    T_via = kin.fkine(Q_PAPER + np.array([0.1, -0.1, 0.1, 0.0, 0.1, 0.0]), TABLE)
    p_, n_, o_, a_ = T_via[:3, 3], T_via[:3, 0], T_via[:3, 1], T_via[:3, 2]
    goal = Q_PAPER + np.array([0.2, -0.2, 0.1, 0.1, 0.0, 0.1])
    p = plan(MotionRequest(start_joints=Q_PAPER, goal_joints=goal, kind="min_energy", sample_period=DT,
                           via_poses=np.concatenate([p_, n_, o_, a_])), TABLE)
    q_via = p.trajectory.at_time(p.via_times).q[0]
    np.testing.assert_allclose(kin.fkine(q_via, TABLE), T_via, atol=1e-9)
    assert kin.configuration_of(q_via, TABLE) == kin.configuration_of(Q_PAPER, TABLE)


# ------------------------------------------------------------------ the guard


def test_a_violating_trajectory_is_refused_not_returned():
    S = QF - Q0
    good = plan(req(kind="min_energy"), TABLE)
    T = 0.9 * good.duration  # below T_min: its peaks exceed a limit
    traj = ProfileTrajectory("min_energy", Q0, S, T)
    t = planning.sample_times(T, DT)
    r = traj.at_time(t)
    z = np.zeros(6)
    bad = MotionPlan("min_energy", TABLE.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, T, z, z, z, z, "", "",
                     traj)
    with pytest.raises(PlanningError, match="refused rather than returned"):
        planning._finish(bad, TABLE, np.empty(0), effort=False)


# ------------------------------------------------------------------ waypoint paths


def waypoint_path(m=20, seed=1):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-0.1, 0.1, (m, 6)), axis=0)


def test_a_20_waypoint_path_is_timed_through_every_waypoint():
    P = waypoint_path()
    p = planning.plan_waypoints(P, TABLE, "min_energy", sample_period=DT)
    assert p.via_times.shape == (20,) and p.via_times[0] == 0.0 and p.via_times[-1] == pytest.approx(p.duration)
    np.testing.assert_allclose(p.trajectory.at_time(p.via_times).q, P, atol=1e-12)
    k = np.searchsorted(p.time, p.via_times - 1e-9)
    np.testing.assert_allclose(p.time[k], p.via_times, atol=1e-9)
    assert_within(p, TABLE, 1e-9)
    assert "1.000000 of its limit" in p.binding_limit  # the shortest total: one limit active
    longer = planning.plan_waypoints(P, TABLE, "min_energy", duration=1.5 * p.duration, sample_period=DT)
    assert longer.duration == pytest.approx(1.5 * p.duration)


@pytest.mark.parametrize("args,needle", [
    ((waypoint_path(1),), "at least 2"),
    ((np.zeros((planning.MAX_VIAS + 1, 6)),), "cap"),
    ((np.zeros((3, 5)),), "6 values per waypoint"),
    ((waypoint_path(), TABLE, "min_energy", 0.1), "below T_min"),
    ((waypoint_path(), TABLE, "cartesian_triangular"), "unknown kind"),
    ((np.array([[0.0] * 6, [0.0, 5.0, 0, 0, 0, 0]]),), "outside its limits"),
])
def test_bad_waypoint_paths_refused(args, needle):
    if len(args) == 1:
        args = (args[0], TABLE)
    with pytest.raises(PlanningError, match=needle):
        planning.plan_waypoints(*args)


def test_solver_failure_is_an_error_with_ipopts_status(monkeypatch):
    from minjerk_planner import section5 as s5

    # A real IPOPT run cut short (2 iterations): its status must reach the caller, no trajectory.
    monkeypatch.setitem(s5.IPOPT_OPTIONS, "ipopt.max_iter", 2)
    monkeypatch.setattr(planning, "_SECTION5_CACHE", type(planning._SECTION5_CACHE)())
    with pytest.raises(PlanningError, match="solver failed.*Maximum_Iterations_Exceeded"):
        plan(MotionRequest(start_joints=Q_PAPER, goal_pose=POSE, kind="cartesian_min_energy", sample_period=DT,
                           duration=1.8), TABLE)
