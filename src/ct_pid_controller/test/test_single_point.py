"""A first point later than 0 s starts at the arm's desired state at the goal's start.

A joint_trajectory_controller client sends only the target, at time_from_start > 0 and
stamp 0: JTC interpolates from its state before the trajectory. Here the trajectory gets a
knot at t = 0 with the desired (q, q', q'') at the goal's start, the missing derivatives
are fitted from there as for any goal, and the whole curve (that first segment included) is
checked against the limits. Oracles: the closed-form rest-to-rest minimum-jerk quintic, a
dense resampling of the curve for the limit, and the Supervisor driven tick by tick."""
import numpy as np
import pytest

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import GoalRefused, Limits, check_trajectory, model_dynamics
from ct_pid_controller.law import Controller, make_gains
from ct_pid_controller.model import build_model
from ct_pid_controller.sampling import DesiredState
from ct_pid_controller.supervisor import Feedback, Finished, Goal, Supervisor, SupervisorConfig, Tolerances
from puma_description.robot import load_robot

ROBOT = load_robot("puma560")
NAMES = list(ROBOT.joint_names)
LIM = Limits.from_robot(ROBOT)
N = 6
MS = 1_000_000
Q0 = np.array([0.1, 0.6, -0.9, 0.2, 0.5, -0.3])
REST = DesiredState(Q0, np.zeros(N), np.zeros(N))
STEP = np.r_[0.1, -0.05, 0.08, 0.0, 0.1, -0.1]


def min_jerk(q0, q1, T, t):
    """The rest-to-rest minimum-jerk quintic (Flash & Hogan; the paper's min_energy between
    two rest states): q, q', q'' at times t."""
    s = np.clip(np.asarray(t, float) / T, 0.0, 1.0)[:, None]
    d = (q1 - q0)[None]
    return (q0 + d * (10 * s**3 - 15 * s**4 + 6 * s**5), d * (30 * s**2 - 60 * s**3 + 30 * s**4) / T,
            d * (60 * s - 180 * s**2 + 120 * s**3) / T**2)


def test_only_the_target_at_a_later_time_is_the_minimum_jerk_move_from_the_start():
    T = 2.0
    tr = check_trajectory(NAMES, NAMES, [T], (Q0 + STEP)[None], None, None, LIM, start=REST)
    assert tr.from_start and tr.fitted == "positions" and tr.fit_start is REST
    np.testing.assert_array_equal(tr.times, [0.0, T])
    t = np.linspace(0.0, T, 401)
    s = tr.sample(t)
    for got, want in zip(s, min_jerk(Q0, Q0 + STEP, T, t)):
        np.testing.assert_allclose(got, want, atol=1e-12)
    assert tr.duration == T


def test_a_moving_start_is_joined_in_position_velocity_and_acceleration():
    start = DesiredState(Q0, np.r_[0.3, -0.2, 0.1, 0.0, 0.2, -0.1], np.r_[1.0, 0.5, -0.5, 0.0, 0.0, 0.2])
    for vel in (None, np.zeros((1, N))):  # positions only, and positions + velocities (accelerations fitted)
        tr = check_trajectory(NAMES, NAMES, [1.5], (Q0 + STEP)[None], vel, None, LIM, start=start)
        assert tr.from_start and tr.fitted == ("positions" if vel is None else "velocities")
        s0 = tr.sample(0.0)
        for got, want in zip(s0, start):
            np.testing.assert_array_equal(got, want)
        # continuous from the left of the first knot's segment too (no jump right after t = 0)
        s1 = tr.sample(np.array([1e-6]))
        np.testing.assert_allclose(s1.q[0], start.q + start.qd * 1e-6, atol=1e-9)
        end = tr.sample(np.array([1.5]))
        np.testing.assert_allclose(end.q[0], Q0 + STEP, atol=1e-12)
        np.testing.assert_allclose(end.qd[0], 0.0, atol=1e-12)


def test_given_velocities_and_accelerations_are_joined_by_the_quintic_from_the_start():
    v1, a1 = np.full((1, N), 0.0), np.full((1, N), 0.0)
    start = DesiredState(Q0, np.full(N, 0.05), np.zeros(N))
    tr = check_trajectory(NAMES, NAMES, [1.0], (Q0 + STEP)[None], v1, a1, LIM, start=start)
    assert tr.from_start and tr.fitted == "" and tr.fit_start is start
    np.testing.assert_array_equal(tr.positions, np.vstack([Q0, Q0 + STEP]))
    np.testing.assert_array_equal(tr.velocities[0], start.qd)


def test_several_points_after_a_later_first_one_pass_through_every_point():
    t = np.array([0.8, 1.6, 2.5])
    P = Q0 + np.outer([1.0, 0.4, 1.5], STEP)
    tr = check_trajectory(NAMES, NAMES, t, P, None, None, LIM, start=REST)
    assert tr.from_start and len(tr.times) == 4
    s = tr.sample(np.r_[0.0, t])
    np.testing.assert_allclose(s.q, np.vstack([Q0, P]), atol=1e-12)
    np.testing.assert_allclose(s.qd[[0, -1]], 0.0, atol=1e-12)


def test_a_first_point_at_zero_or_no_known_start_changes_nothing():
    tr = check_trajectory(NAMES, NAMES, [0.0, 1.0], np.vstack([Q0, Q0 + STEP]), None, None, LIM, start=REST)
    assert not tr.from_start and len(tr.times) == 2
    # before any state (start None) there is no position to start from: the first point holds until
    # its time, and the supervisor's start check judges it, as before
    tr = check_trajectory(NAMES, NAMES, [0.5, 1.5], np.vstack([Q0, Q0 + STEP]), None, None, LIM)
    assert not tr.from_start and tr.start_time == 0.5


def test_too_little_time_to_the_target_is_refused_with_the_first_violation_on_the_way():
    T = 0.2
    far = Q0 + np.r_[1.0, 0, 0, 0, 0, 0]
    e = pytest.raises(GoalRefused, check_trajectory, NAMES, NAMES, [T], far[None], None, None, LIM,
                      start=REST).value
    assert e.code == codes.INVALID_GOAL
    assert "on the way from the arm's desired state at the goal's start to the first point" in e.reason
    assert "time_from_start 0.2 s" in e.reason and "give the points more time" in e.reason
    # the violation is real: the curve the controller would follow has that value there
    what, rest = e.reason.split(" of ", 1)
    joint = rest.split(" ")[0]
    value = float(e.reason.split(" is ")[1].split(" ")[0])
    assert 0.0 <= e.t < T
    tr = check_trajectory(NAMES, NAMES, [T], far[None], None, None, None, start=REST)
    order = {"velocity": 1, "acceleration": 2, "jerk": 3}[what]
    x = tr.derivatives_at(np.array([0]), np.array([e.t]))[order][0, NAMES.index(joint)]
    np.testing.assert_allclose(x, value, rtol=1e-5)
    limit = {"velocity": ROBOT.v_max, "acceleration": ROBOT.a_max, "jerk": ROBOT.j_max}[what]
    assert abs(value) > 1.01 * limit[NAMES.index(joint)]
    # the same target with enough time passes
    check_trajectory(NAMES, NAMES, [3.0], far[None], None, None, LIM, start=REST)


def test_given_derivatives_too_fast_on_the_way_say_so_and_the_torque_is_checked_there():
    e = pytest.raises(GoalRefused, check_trajectory, NAMES, NAMES, [0.1], (Q0 + 0.5)[None], np.zeros((1, N)),
                      np.zeros((1, N)), LIM, start=REST).value
    assert "on the way from the arm's desired state" in e.reason and "give the first point more time" in e.reason
    # torque only (the kinematic limits off): a fast move of the shoulder needs more than tau_max
    model, data = build_model(ROBOT)
    dyn = model_dynamics(model, data)
    big = np.full(N, np.inf)
    kin_off = LIM._replace(v_max=big, a_max=big, j_max=None)
    e = pytest.raises(GoalRefused, check_trajectory, NAMES, NAMES, [0.3], (Q0 + np.r_[0, 1.5, 0, 0, 0, 0])[None],
                      None, None, kin_off, dyn, start=REST).value
    assert e.reason.startswith("torque of") and e.t < 0.3 and "on the way" in e.reason


def make():
    model, data = build_model(ROBOT, armature=False)
    ctl = Controller(model, data, make_gains(40.0, N), ROBOT.tau_max, integral_limit=0.005, max_dt=0.002)
    inf = np.full(N, np.inf)
    cfg = SupervisorConfig(Tolerances(np.full(N, 0.05), inf, np.full(N, 0.01), np.full(N, 0.1), 0.5),
                           ROBOT.v_max, ROBOT.a_max, ROBOT.j_max)
    return Supervisor(ctl, cfg)


def run(sup, t, ticks):
    """Perfect tracking from Q0: each state is the last desired state."""
    q, qd = sup.last_q if sup.last_q is not None else Q0.copy(), np.zeros(N)
    events = []
    for _ in range(ticks):
        t += MS
        tk = sup.tick(t, q, qd)
        events += tk.events
        if tk.desired is not None:
            q, qd = tk.desired.q.copy(), tk.desired.qd.copy()
    return t, events


def test_the_supervisor_runs_a_target_only_goal_that_used_to_start_0_1_rad_away():
    sup = make()
    t, _ = run(sup, 0, 5)
    target = Q0 + STEP  # 0.1 rad from the arm at joint_1 and joint_5
    start = sup.join_state(0)
    # at time_from_start 0 it is a jump: refused by the start check, as before
    at0 = check_trajectory(NAMES, NAMES, [0.0], target[None], None, None, LIM, start=start)
    f = [e for e in sup.offer(Goal("jump", at0)) if isinstance(e, Finished)][0]
    assert f.code == codes.INVALID_GOAL and "0.1 rad away" in f.reason
    tr = check_trajectory(NAMES, NAMES, [1.0], target[None], None, None, LIM, start=start)
    ev = sup.offer(Goal("jtc", tr))
    assert len(ev) == 1 and isinstance(ev[0], Feedback)
    t, ev = run(sup, t, 1300)
    done = [e for e in ev if isinstance(e, Finished)]
    assert [(f.goal_id, f.code) for f in done] == [("jtc", codes.SUCCESSFUL)]
    np.testing.assert_allclose(sup.last_q, target, atol=1e-9)


def test_a_stamped_goal_whose_start_state_moved_while_it_was_checked_is_refused():
    sup = make()
    t, _ = run(sup, 0, 5)
    stamp = t + 200 * MS
    tr = check_trajectory(NAMES, NAMES, [1.0], (Q0 + STEP)[None], np.zeros((1, N)), np.zeros((1, N)), LIM,
                          start=sup.join_state(stamp))
    # meanwhile another goal starts moving the arm before that stamp
    other = check_trajectory(NAMES, NAMES, [0.5], (Q0 - STEP)[None], None, None, LIM, start=sup.join_state(0))
    sup.offer(Goal("other", other))
    t, _ = run(sup, t, 50)
    f = [e for e in sup.offer(Goal("late", tr, start_ns=stamp)) if isinstance(e, Finished)][0]
    assert f.code == codes.INVALID_GOAL and "desired position at the goal's start moved by" in f.reason
    # a change below start_tolerance is refused too: the first knot must be the state it joins, exactly
    sup = make()
    t, _ = run(sup, 0, 5)
    stamp = t + 200 * MS
    tr = check_trajectory(NAMES, NAMES, [1.0], (Q0 + STEP)[None], None, None, LIM, start=sup.join_state(stamp))
    nudge = check_trajectory(NAMES, NAMES, [0.3], (Q0 + 0.002)[None], None, None, LIM, start=sup.join_state(0))
    sup.offer(Goal("nudge", nudge))
    t, _ = run(sup, t, 20)
    f = [e for e in sup.offer(Goal("late", tr, start_ns=stamp)) if isinstance(e, Finished)][0]
    assert f.code == codes.INVALID_GOAL and "desired position at the goal's start changed" in f.reason
