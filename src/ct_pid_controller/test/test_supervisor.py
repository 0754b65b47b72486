"""Every transition of the Supervisor, driven by plain calls (no processes, no rclpy).

The arm is either fed back perfectly (each state is the last desired state: the logic
alone) or is the real Pinocchio forward dynamics of the controller's model (``Arm``)."""
import numpy as np
import pinocchio as pin
import pytest

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import Limits, check_trajectory
from ct_pid_controller.law import Controller, make_gains
from ct_pid_controller.model import build_model
from ct_pid_controller.supervisor import (Feedback, Finished, Goal, Supervisor, SupervisorConfig,
                                          Tolerances, resolve_tolerances)
from minjerk_planner.planning import MotionRequest, plan
from puma_description.robot import load_robot

ROBOT = load_robot("puma560")
NAMES = list(ROBOT.joint_names)
N = 6
MS = 1_000_000
Q0 = np.array([0.1, 0.6, -0.9, 0.2, 0.5, -0.3])
INF = np.full(N, np.inf)


def tolerances(path=0.05, goal=0.01, goal_time=0.5):
    return Tolerances(np.full(N, path), INF.copy(), np.full(N, goal), np.full(N, 0.1), goal_time)


def make(policy="replace", **kw):
    model, data = build_model(ROBOT, armature=False)
    ctl = Controller(model, data, make_gains(40.0, N), ROBOT.tau_max, integral_limit=0.005, max_dt=0.002)
    cfg = SupervisorConfig(tolerances(**kw), ROBOT.v_max, ROBOT.a_max, ROBOT.j_max, policy=policy)
    logs = []
    sup = Supervisor(ctl, cfg, log=lambda lvl, text: logs.append((lvl, text)))
    sup.logs = logs
    return sup


def planned(q0, qf, kind="min_energy", duration=0.5):
    p = plan(MotionRequest(start_joints=np.asarray(q0), goal_joints=np.asarray(qf), kind=kind,
                           sample_period=0.001, duration=duration), ROBOT)
    return check_trajectory(NAMES, NAMES, p.time, p.q, p.qd, p.qdd, Limits.from_robot(ROBOT))


class Arm:
    """Perfect tracking: the next state is the desired state of the last tick."""

    def __init__(self, sup, q=Q0):
        self.sup, self.t, self.q, self.qd = sup, 0, np.array(q, float), np.zeros(N)
        self.ticks = []

    def run(self, ticks, follow=True):
        events = []
        for _ in range(ticks):
            self.t += MS
            tk = self.sup.tick(self.t, self.q, self.qd)
            self.ticks.append(tk)
            events += tk.events
            if follow and tk.desired is not None:
                self.q, self.qd = tk.desired.q.copy(), tk.desired.qd.copy()
        return events


def finished(events):
    return [e for e in events if isinstance(e, Finished)]


def started(sup, q=Q0):
    arm = Arm(sup, q)
    arm.run(5)
    return arm


def test_holds_before_any_goal_and_answers_a_repeated_stamp_with_the_same_command():
    sup = make()
    arm = started(sup)
    assert sup.mode == "holding"
    np.testing.assert_allclose(arm.ticks[-1].desired.q, Q0)
    again = sup.tick(arm.t, arm.q, arm.qd)
    assert again.repeat and np.array_equal(again.command, arm.ticks[-1].command)


def test_goal_succeeds_with_statistics_after_one_waiting_feedback():
    sup = make()
    arm = started(sup)
    traj = planned(Q0, Q0 + 0.2)
    ev = sup.offer(Goal("g1", traj, "min_energy"))
    assert len(ev) == 1 and isinstance(ev[0], Feedback) and ev[0].trajectory_time <= 0
    ev = arm.run(700)
    done = finished(ev)
    assert [(f.goal_id, f.code, f.outcome) for f in done] == [("g1", codes.SUCCESSFUL, "succeeded")]
    assert done[0].samples >= 500 and done[0].max_abs_error.shape == (N,)
    fb = [e for e in ev if isinstance(e, Feedback)]
    times = np.array([f.t_ns for f in fb])
    assert len(fb) >= 10 and np.diff(times).max() <= 50 * MS  # >= 20 Hz of sim time, not every tick
    assert sup.mode == "holding"
    np.testing.assert_allclose(arm.q, Q0 + 0.2, atol=1e-9)


def test_start_stamp_in_the_future_waits_and_in_the_past_is_refused():
    sup = make()
    arm = started(sup)
    traj = planned(Q0, Q0 + 0.1)
    old = sup.offer(Goal("old", traj, start_ns=arm.t))
    assert finished(old)[0].code == codes.OLD_HEADER_TIMESTAMP and "not after" in old[0].reason
    start = arm.t + 100 * MS
    ev = sup.offer(Goal("later", traj, start_ns=start))
    assert ev[0].trajectory_time < 0
    arm.run(90)
    assert sup.active is None and sup.pending is not None
    arm.run(20)
    assert sup.active is not None and sup.active.t0_ns == start


def test_wrong_start_is_refused_with_the_joint_and_the_distance():
    sup = make()
    started(sup)
    traj = planned(Q0 + 0.3, Q0 + 0.5)
    f = finished(sup.offer(Goal("far", traj)))[0]
    assert f.code == codes.INVALID_GOAL and f.outcome == "rejected"
    assert "0.3 rad away" in f.reason and "joint_1" in f.reason


def test_replace_preempts_at_the_new_start_and_reject_refuses():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(300)
    q_mid = sup.desired_at(arm.t).q
    ev = sup.offer(Goal("b", planned(q_mid, Q0, duration=1.0)))
    assert isinstance(ev[0], Feedback)
    ev = arm.run(1600)
    assert [(f.goal_id, f.code) for f in finished(ev)] == [("a", codes.PREEMPTED), ("b", codes.SUCCESSFUL)]

    sup = make(policy="reject")
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(100)
    f = finished(sup.offer(Goal("b", planned(sup.desired_at(arm.t).q, Q0))))[0]
    assert f.code == codes.INVALID_GOAL and "reject" in f.reason
    assert [f.code for f in finished(arm.run(1500))] == [codes.SUCCESSFUL]


def test_a_waiting_goal_replaced_by_a_newer_one_is_preempted_at_once():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("a", planned(Q0, Q0 + 0.1), start_ns=arm.t + 500 * MS))
    ev = sup.offer(Goal("b", planned(Q0, Q0 + 0.1)))
    assert [(f.goal_id, f.code) for f in finished(ev)] == [("a", codes.PREEMPTED)]


def test_cancel_stops_smoothly_within_limits_then_holds():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("c", planned(Q0, Q0 + 1.0, kind="minmax_jerk", duration=1.2)))
    arm.run(500)
    before = arm.ticks[-1].desired
    assert np.abs(before.qd).max() > 0.5
    assert sup.cancel("c") == []
    ev = arm.run(3000)
    done = finished(ev)
    assert [(f.goal_id, f.code, f.outcome) for f in done] == [("c", codes.CANCELED, "canceled")]
    d = [t.desired for t in arm.ticks[-3000:]]
    qd = np.array([x.qd for x in d])
    qdd = np.array([x.qdd for x in d])
    assert np.all(np.abs(qd) <= ROBOT.v_max + 1e-9) and np.all(np.abs(qdd) <= ROBOT.a_max + 1e-9)
    # continuous desired acceleration through the cancel: per tick it changes by at most one
    # tick's jerk at the jerk limit, never by a step
    jumps = np.abs(np.diff(np.vstack([before.qdd, qdd]), axis=0)).max(axis=0)
    assert np.all(jumps <= ROBOT.j_max * 1e-3 * (1 + 1e-9)), jumps
    assert np.abs(qd[-1]).max() == 0.0 and sup.mode == "holding"
    np.testing.assert_allclose(arm.ticks[-1].desired.q, arm.ticks[-2].desired.q)


def test_cancel_of_a_waiting_goal_ends_it_at_once_and_an_unknown_id_is_ignored():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("w", planned(Q0, Q0 + 0.1), start_ns=arm.t + 10 * MS))
    assert sup.cancel("nope") == []
    assert [f.code for f in finished(sup.cancel("w"))] == [codes.CANCELED]
    assert sup.pending is None


def test_path_tolerance_violation_aborts_and_stops():
    sup = make(path=0.01)
    arm = started(sup)
    sup.offer(Goal("p", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(100)
    arm.q = arm.q + np.array([0.0, 0.02, 0, 0, 0, 0])  # the arm is pushed off the path
    ev = arm.run(1, follow=False)
    f = finished(ev)[0]
    assert f.code == codes.PATH_TOLERANCE_VIOLATED and "joint_2" in f.reason and f.outcome == "aborted"
    assert sup.mode == "stopping"
    arm.run(2000)
    assert sup.mode == "holding"


def test_goal_tolerance_violated_after_goal_time_and_met_when_settled():
    sup = make(goal=1e-3, goal_time=0.2)
    arm = started(sup)
    sup.offer(Goal("g", planned(Q0, Q0 + 0.1, duration=0.4)))  # T_min under the jerk limit is 0.335 s
    arm.run(400)
    ev = []
    for _ in range(400):  # the arm sticks 5 mrad short of the goal
        arm.t += MS
        tk = sup.tick(arm.t, Q0 + 0.1 - 0.005, np.zeros(N))
        ev += tk.events
    f = finished(ev)[0]
    assert f.code == codes.GOAL_TOLERANCE_VIOLATED and "goal tolerance" in f.reason
    assert 0.6 - 0.002 <= f.samples * 1e-3 <= 0.6 + 0.003  # T + goal_time, in ticks


def test_stale_state_aborts_stops_commanding_then_holds_the_new_position():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("s", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(100)
    f = finished(sup.state_timeout("/joint_states is 1.2 s old"))[0]
    assert f.code == codes.ABORTED_STATE_TIMEOUT and sup.mode == "stale"
    assert sup.offer(Goal("x", planned(arm.q, arm.q + 0.1)))[0].code == codes.INVALID_GOAL
    q_new = arm.q + 0.2  # the arm moved meanwhile
    tk = sup.tick(arm.t + MS, q_new, np.zeros(N))
    assert tk.command is not None and sup.mode == "holding"
    np.testing.assert_allclose(tk.desired.q, q_new)


def test_an_announced_reset_aborts_and_holds_the_new_state_in_either_order():
    for first in ("announcement", "state"):
        sup = make()
        arm = started(sup)
        sup.offer(Goal("j", planned(Q0, Q0 + 0.3, duration=1.0)))
        arm.run(50)
        arm.q = Q0 - 0.5  # a sim reset: its state has the next stamp
        if first == "announcement":
            sup.reset_announced(arm.t + MS)
            ev = arm.run(1, follow=False)
        else:  # the state came first: nothing is commanded for it while the announcement is awaited
            ev = arm.run(1, follow=False)
            assert arm.ticks[-1].command is None and not finished(ev) and sup.pending_jump
            sup.reset_announced(arm.t)
            arm.t -= MS  # the lockstep sim re-publishes the unanswered state
            ev = arm.run(1, follow=False)
        f = finished(ev)[0]
        assert f.code == codes.ABORTED_STATE_JUMP and "the simulator was reset" in f.reason, f.reason
        assert arm.ticks[-1].command is not None and not sup.pending_jump and not sup.jump_fault
        np.testing.assert_allclose(arm.ticks[-1].desired.q, Q0 - 0.5)
        assert sup.mode == "holding"


def test_an_unexplained_state_jump_is_a_fault_not_a_new_set_point():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("j", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(50)
    arm.q = arm.q + np.array([0, 0.5, 0, 0, 0, 0])  # moved by something else, no reset announced
    ev = arm.run(3, follow=False)
    assert not finished(ev) and all(t.command is None for t in arm.ticks[-3:]), "nothing commanded meanwhile"
    f = finished(sup.jump_unexplained())[0]  # the node calls it when the grace ran out
    assert f.code == codes.ABORTED_STATE_JUMP and "joint 2 jumped" in f.reason and "no reset" in f.reason, f.reason
    assert sup.mode == "state jump"
    ev = arm.run(20, follow=False)
    assert all(t.command is None for t in arm.ticks[-20:]), "no command, no hold at the jumped position"
    r = finished(sup.offer(Goal("k", planned(arm.q, arm.q + 0.1))))[0]
    assert r.code == codes.ABORTED_STATE_JUMP and "no reset" in r.reason
    # an announced reset clears it: hold the new state
    sup.reset_announced(arm.t + MS)
    arm.run(1, follow=False)
    assert arm.ticks[-1].command is not None and sup.mode == "holding"
    np.testing.assert_allclose(arm.ticks[-1].desired.q, arm.q)
    # an announcement that comes after its state was already taken (the start-up one, late) changes nothing
    sup.reset_announced(arm.t - 3 * MS)
    arm.run(2)
    assert sup.mode == "holding" and not finished(arm.ticks[-1].events) and not sup._announced
    # a restarted sim: the stamps go back to its start, announced
    sup.reset_announced(0)
    tk = sup.tick(0, arm.q, arm.qd)
    assert tk.command is not None and not sup.pending_jump
    # a stamp going back, unannounced, is a jump too
    arm.t = 0
    arm.run(10)
    tk = sup.tick(arm.t - 5 * MS, arm.q, arm.qd)
    assert tk.command is None and "went back" in sup.pending_jump


def test_nan_state_repeats_the_last_good_command_and_aborts():
    sup = make()
    arm = started(sup)
    sup.offer(Goal("n", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(100)
    last = arm.ticks[-1].command.copy()
    tk = sup.tick(arm.t + MS, np.full(N, np.nan), arm.qd)
    assert np.array_equal(tk.command, last)
    assert finished(tk.events)[0].code == codes.ABORTED_BAD_STATE
    assert sup.offer(Goal("x", planned(arm.q, arm.q)))[0].code == codes.INVALID_GOAL
    tk = sup.tick(arm.t + 2 * MS, arm.q, arm.qd)  # states fine again: hold the last desired position
    assert sup.mode == "holding" and sup.fault == ""


def test_a_bad_state_before_any_good_one_is_not_answered():
    sup = make()
    assert sup.tick(MS, np.full(N, np.nan), np.zeros(N)).command is None


def test_lost_arm_aborts_stops_commanding_and_resumes_holding_when_free():
    sup = make()
    arm = started(sup)
    ours = "/ct_pid_controller#00000001"
    assert sup.commander(ours, ours) == []
    sup.offer(Goal("l", planned(Q0, Q0 + 0.3, duration=1.0)))
    arm.run(50)
    f = finished(sup.commander("/intruder#deadbeef", ours))[0]
    assert f.code == codes.ABORTED_LOST_ARM and "intruder" in f.reason
    assert sup.tick(arm.t + MS, arm.q, arm.qd).command is None
    assert sup.offer(Goal("x", planned(arm.q, arm.q)))[0].code == codes.ABORTED_LOST_ARM
    sup.commander("", ours)
    q_there = arm.q + 0.05
    tk = sup.tick(arm.t + 2 * MS, q_there, np.zeros(N))
    assert tk.command is not None
    np.testing.assert_allclose(tk.desired.q, q_there)


def test_tolerances_from_joint_tolerance_rows():
    d = tolerances()
    t = resolve_tolerances(d, NAMES, path=[("joint_2", 0.1, -1.0)], goal=[("joint_6", -1.0, 0.0)], goal_time=2.0)
    assert t.path_position[1] == 0.1 and t.path_position[0] == 0.05 and t.path_velocity[1] == np.inf
    assert t.goal_position[5] == np.inf and t.goal_velocity[5] == 0.1 and t.goal_time == 2.0
    with pytest.raises(codes.GoalRefused) as e:
        resolve_tolerances(d, NAMES, path=[("elbow", 0.1, 0.1)])
    assert e.value.code == codes.INVALID_JOINTS


def test_real_dynamics_closed_loop_cancel_brings_the_arm_to_rest():
    """The controller's own model as the plant (Pinocchio aba, semi-implicit Euler)."""
    sup = make()
    model, data = build_model(ROBOT, armature=False)
    q, qd, t = Q0.copy(), np.zeros(N), 0
    for _ in range(5):
        t += MS
        tk = sup.tick(t, q, qd)
    sup.offer(Goal("c", planned(Q0, Q0 + 0.8, duration=1.2)))
    events = []
    for k in range(2500):
        t += MS
        tk = sup.tick(t, q, qd)
        events += tk.events
        if k == 500:
            sup.cancel("c")
        qdd = pin.aba(model, data, q, qd, tk.command)
        qd = qd + qdd * 1e-3
        q = q + qd * 1e-3
    f = finished(events)[0]
    assert f.code == codes.CANCELED and int(f.saturation_count.sum()) == 0
    assert np.abs(qd).max() < 1e-3
