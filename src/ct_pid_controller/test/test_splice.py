"""Replanning mid-motion in the Supervisor: the DesiredState query and the exact splice.

A planner asks for the desired state at a stamp a few ticks ahead, plans from it (here
the planner's own boundary-state quintic, and the controller's fit of positions only)
and sends the goal with that stamp; under ``replace`` it takes over exactly there."""
import numpy as np
import pytest
from test_supervisor import MS, NAMES, Q0, ROBOT, finished, make, planned, started

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import Limits, check_trajectory
from ct_pid_controller.supervisor import Feedback, Goal
from minjerk_planner import boundary
from minjerk_planner.profiles import MIN_ENERGY

NS = 1_000_000_000
LIM = Limits.from_robot(ROBOT)
BLIM = boundary.Limits(ROBOT.v_max, ROBOT.a_max, ROBOT.j_max)
Q1 = Q0 + 0.9


def test_desired_state_answers_from_the_latest_tick_on():
    sup = make()
    with pytest.raises(ValueError, match="no joint state"):
        sup.desired_state(0)
    arm = started(sup)
    a = sup.desired_state(0)
    assert a.t_ns == arm.t and not a.moving and a.goal_id == ""
    np.testing.assert_array_equal(a.desired.q, Q0)
    np.testing.assert_array_equal(a.desired.qd, 0.0)
    with pytest.raises(ValueError, match="before the controller's latest tick"):
        sup.desired_state(arm.t - 1)
    A = planned(Q0, Q0 + 0.6, duration=1.5)
    sup.offer(Goal("a", A))
    arm.run(300)
    ahead = arm.t + 20 * MS
    q = sup.desired_state(ahead)
    t0 = sup.active.t0_ns
    assert q.moving and q.goal_id == "a" and q.t_ns == ahead
    want = A.sample((ahead - t0) / NS)
    for x, y in zip(q.desired, want):
        np.testing.assert_array_equal(x, y)
    arm.run(20)  # the tick at that stamp commands exactly what was answered
    assert arm.t == ahead
    for x, y in zip(arm.ticks[-1].desired, q.desired):
        np.testing.assert_array_equal(x, y)
    # a waiting goal counts from its stamp on
    x = sup.desired_state(arm.t + 10 * MS).desired
    B = check_trajectory(NAMES, NAMES, [0.0, 1.0], np.vstack([x.q, x.q + 0.05]), None, None, LIM, start=x)
    sup.offer(Goal("b", B, start_ns=arm.t + 10 * MS))
    later = sup.desired_state(arm.t + 15 * MS)
    assert later.goal_id == "b" and later.moving
    np.testing.assert_allclose(later.desired.q, B.sample(0.005).q, rtol=0, atol=0)
    assert sup.desired_state(arm.t + 5 * MS).goal_id == "a"
    # after the end of the last goal: the hold, not moving
    arm.run(3000)
    end = sup.desired_state(0)
    assert not end.moving and np.all(end.desired.qd == 0.0)


def planner_goal(x):
    """What the planner node does: the boundary-state quintic from x to rest at Q1 at T_min,
    sampled at 1 ms with its knots, as a full (q, q', q'') goal."""
    traj = boundary.plan(MIN_ENERGY, boundary.State(x.q, x.qd, x.qdd), boundary.State(Q1, np.zeros(6), np.zeros(6)),
                         BLIM)
    t, s = traj.sample(0.001)
    return check_trajectory(NAMES, NAMES, t, s.q, s.qd, s.qdd, LIM)


def fitted_goal(x):
    """A position-only goal through a few points from x to Q1, fitted from x."""
    times = np.array([0.0, 0.4, 0.8, 1.4])
    P = np.vstack([x.q, x.q + 0.3 * (Q1 - x.q) + x.qd * 0.1, x.q + 0.7 * (Q1 - x.q), Q1])
    return check_trajectory(NAMES, NAMES, times, P, None, None, LIM, start=x)


@pytest.mark.parametrize("make_goal", [planner_goal, fitted_goal], ids=["planned", "fitted"])
def test_a_goal_from_the_desired_state_at_its_stamp_takes_over_there_without_a_jump(make_goal):
    sup = make()
    arm = started(sup)
    A = planned(Q0, Q0 + 0.6, duration=1.5)
    sup.offer(Goal("a", A))
    arm.run(700)  # mid-motion
    t_a0 = sup.active.t0_ns
    ts = arm.t + 30 * MS  # a few ticks ahead: time to plan
    x = sup.desired_state(ts).desired
    assert np.abs(x.qd).max() > 0.3 and np.abs(x.qdd).max() > 0.1  # really moving
    B = make_goal(x)
    ev = sup.offer(Goal("b", B, start_ns=ts))
    assert [type(e) for e in ev] == [Feedback]
    ev = arm.run(30)
    assert arm.t == ts
    tick = arm.ticks[-1]
    old = A.sample((ts - t_a0) / NS)  # where the running goal would have been
    for got, want, label in zip(tick.desired, old, ("q", "qd", "qdd")):
        assert np.abs(got - want).max() <= 1e-9, label  # continuous at the splice
    assert [(f.goal_id, f.code) for f in finished(ev)] == [("a", codes.PREEMPTED)]
    took = [text for lvl, text in sup.logs if "takes over" in text]
    assert len(took) == 1 and "goal b takes over" in took[0]
    assert [lvl for lvl, text in sup.logs if "takes over" in text] == ["info"], took  # jumps <= 1e-9
    print(took[0])
    assert finished(ev)[0].t_ns == ts and sup.active.goal_id == "b" and sup.active.t0_ns == ts
    # the tick before was still the old goal
    np.testing.assert_array_equal(arm.ticks[-2].desired.q, A.sample((ts - MS - t_a0) / NS).q)
    ev = arm.run(int(B.duration * 1000) + 100)
    assert [(f.goal_id, f.code) for f in finished(ev)] == [("b", codes.SUCCESSFUL)]
    np.testing.assert_allclose(arm.ticks[-1].desired.q, Q1, atol=1e-12)


def test_a_fitted_goal_is_refused_when_the_state_it_was_fitted_from_changed():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.6, duration=1.5)))
    arm.run(700)
    ts = arm.t + 30 * MS
    B = fitted_goal(sup.desired_state(ts).desired)
    sup.cancel("a")  # meanwhile the arm starts to brake
    ev = sup.offer(Goal("b", B, start_ns=ts))
    f = finished(ev)
    assert [x.code for x in f] == [codes.INVALID_GOAL] and "changed while the goal was checked" in f[0].reason


def test_the_brake_after_a_path_violation_is_within_v_a_j():
    sup = make(path=0.01)
    arm = started(sup)
    sup.offer(Goal("p", planned(Q0, Q0 + 0.6, duration=1.2)))
    arm.run(500)
    arm.q = arm.q + np.r_[0.0, 0.02, 0, 0, 0, 0]
    arm.run(1, follow=False)
    assert sup.mode == "stopping" and sup.stop.within_limits
    stop = sup.stop
    t = np.union1d(np.linspace(0, stop.T, 20001), stop.trajectory.knots)
    d = stop.trajectory.derivatives(t, 3)
    for k, lim in ((1, ROBOT.v_max), (2, ROBOT.a_max), (3, ROBOT.j_max)):
        assert np.all(np.abs(d[k]) <= lim * (1 + 1e-9)), k
    arm.run(int(stop.T * 1000) + 5)
    assert sup.mode == "holding" and np.all(arm.ticks[-1].desired.qd == 0.0)


def test_replanning_faster_than_the_lead_chains_goals_each_from_the_one_before():
    """A planner that replans every 10 ms with a 30 ms lead sends a goal while its previous
    one still waits: the new one continues the waiting one from its own stamp."""
    sup = make()
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.6, duration=1.5)))
    arm.run(600)
    stamps, ev = [], []
    for i, name in enumerate("bcd"):
        ts = arm.t + 30 * MS
        q = sup.desired_state(ts)
        if i:
            assert q.goal_id == "bcd"[i - 1]  # the waiting goal, from its stamp on
        ev = sup.offer(Goal(name, planner_goal(q.desired), start_ns=ts))
        assert [type(e) for e in ev] == [Feedback], ev
        stamps.append((ts, q.desired))
        ev += arm.run(10)
    assert sup.active.goal_id == "b" and [w.goal_id for w in sup.waiting] == ["c", "d"]
    ev += arm.run(40)
    by_t = {tk.t_ns: tk for tk in arm.ticks}
    for ts, want in stamps:  # each takes over at its stamp with the state it was planned from
        for got, w in zip(by_t[ts].desired, want):
            assert np.abs(got - w).max() <= 1e-9
    done = [(f.goal_id, f.code) for f in finished(ev)]
    assert done == [("a", codes.PREEMPTED), ("b", codes.PREEMPTED), ("c", codes.PREEMPTED)]
    assert [f.t_ns for f in finished(ev)] == [ts for ts, _ in stamps]  # each ends at the next one's stamp
    assert sup.active.goal_id == "d" and sup.waiting == []
    # a goal stamped before the waiting one's stamp replaces it
    ts = arm.t + 30 * MS
    sup.offer(Goal("e", planner_goal(sup.desired_state(ts).desired), start_ns=ts))
    x = sup.desired_state(arm.t + 10 * MS).desired
    ev = sup.offer(Goal("f", planner_goal(x), start_ns=arm.t + 10 * MS))
    assert [(f.goal_id, f.code) for f in finished(ev)] == [("e", codes.PREEMPTED)]
    assert [w.goal_id for w in sup.waiting] == ["f"]


def test_a_goal_that_ignores_the_motion_takes_over_with_a_jump_and_says_so():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.6, duration=1.5)))
    arm.run(700)
    ts = arm.t + 30 * MS
    x = sup.desired_state(ts).desired
    sup.offer(Goal("b", planned(x.q, Q1, duration=1.0), start_ns=ts))  # from rest at the right position: velocity jumps
    arm.run(30)
    took = [(lvl, text) for lvl, text in sup.logs if "takes over" in text]
    assert len(took) == 1 and took[0][0] == "warn"
    jump_v = float(took[0][1].split(" rad, ")[1].split(" rad/s")[0])
    np.testing.assert_allclose(jump_v, np.abs(x.qd).max(), rtol=1e-3)
