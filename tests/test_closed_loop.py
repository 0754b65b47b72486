"""Planner → controller → simulator → errors, as separate processes (launch-less).

Every test brings the three nodes up with minjerk_bringup's Bringup (the same
code as ``./minjerk bringup``) on its own ROS domain, and drives them from this
process through the real services and topics.
"""
import time
from types import SimpleNamespace

import numpy as np
import pytest

from minjerk_bringup.bringup import Bringup
from minjerk_bringup.reproduce import Session, run_kind, start_joints
from puma_description import load_table

TABLE = load_table()


@pytest.fixture
def suite(ros_domain, tmp_path):
    made = []

    def _suite(plant="ideal", mode="lockstep", extra=None):
        b = Bringup(plant=plant, mode=mode, log_dir=str(tmp_path), echo=None, extra=extra or {})
        b.start()
        s = Session(recorder=None)
        made.append((b, s))
        s.spin_until(lambda: s.reset_cli.service_is_ready() and s.plan_cli.service_is_ready()
                     and s.last_stamp >= 0, 60, "the suite", b)
        return b, s

    yield _suite
    for b, s in made:
        s.close()
        b.stop()


def _motion(s, b, kind, duration=0.0, hold=0.5):
    q0 = start_joints(TABLE)
    args = SimpleNamespace(duration=duration, dt=0.001, hold=hold)
    resp, summary, window, t_end = run_kind(s, kind, q0, args, b, log=lambda m: None)
    return resp, summary, window, t_end


def _during(window, T):
    stamps = np.array([w[0] for w in window])
    ttraj = np.array([w[1] for w in window])
    e = np.array([w[2] for w in window])
    t0 = stamps[ttraj >= 0][0]
    rel = stamps - t0
    return rel, e, ttraj


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_ideal_plant_exact_model_tracks_within_1e3(suite, kind):
    b, s = suite(plant="ideal")
    resp, summary, window, _ = _motion(s, b, kind, duration=1.8)
    assert summary.outcome == "completed", summary.outcome
    assert summary.kind == kind
    assert max(summary.max_abs_error) < 1e-3, list(summary.max_abs_error)
    rel, e, ttraj = _during(window, resp.duration)
    moving = (rel >= 0) & (rel <= resp.duration)
    assert moving.sum() >= 0.95 * resp.duration * 1000  # ticks actually ran at 1 kHz sim time
    assert np.abs(e[moving]).max() < 1e-3


def test_summary_agrees_with_error_stream(suite):
    b, s = suite(plant="realistic")
    resp, summary, window, _ = _motion(s, b, "cartesian_triangular", duration=1.8, hold=0.05)
    ttraj = np.array([w[1] for w in window])
    e = np.array([w[2] for w in window])
    tau = np.array([w[3] for w in window])
    moving = ttraj >= 0
    assert moving.sum() == summary.samples
    np.testing.assert_allclose(np.abs(e[moving]).max(0), summary.max_abs_error, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.sqrt((e[moving] ** 2).mean(0)), summary.rms_error, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(np.abs(tau[moving]).max(0), summary.peak_effort, rtol=1e-12)


def test_payload_mismatch_with_integral_action_converges(suite):
    # The controller believes a 2 kg payload the plant does not carry.
    b, s = suite(plant="ideal", extra={"ct_pid_controller": ["-p", "payload_mass:=2.0"]})
    resp, summary, window, t_end = _motion(s, b, "min_energy", duration=1.8, hold=0.6)
    stamps = np.array([w[0] for w in window])
    e = np.array([w[2] for w in window])
    assert max(summary.max_abs_error) > 1e-4  # the mismatch is real: it shows during the motion
    after = stamps >= t_end + 0.5
    assert after.any()
    assert np.abs(e[after]).max() < 1e-4, np.abs(e[after]).max(0)


def test_rejected_trajectory_leaves_arm_holding(suite):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    from builtin_interfaces.msg import Duration

    b, s = suite(plant="realistic")
    resp, summary, window, t_end = _motion(s, b, "min_energy", duration=1.8, hold=0.05)
    pub = s.node.create_publisher(JointTrajectory, "/minjerk_planner/joint_trajectory", 10)
    s.spin_until(lambda: pub.get_subscription_count() > 0, 10, "the controller's subscription")
    goal = np.array(resp.trajectory.points[-1].positions)
    bad = JointTrajectory(joint_names=list(TABLE.joint_names))
    # starts 0.5 rad away from where the arm is: must be refused
    for k, dq in enumerate((0.5, 0.6)):
        bad.points.append(JointTrajectoryPoint(
            positions=(goal + dq).tolist(), velocities=[0.0] * 6, accelerations=[0.0] * 6,
            time_from_start=Duration(sec=k)))
    n0 = len(s.errors)
    pub.publish(bad)
    t_pub = s.last_stamp
    s.spin_until(lambda: s.last_stamp >= t_pub + 0.5, 60, "0.5 s of holding")
    after = s.errors[n0:]
    assert all(w[1] < 0 for w in after), "a trajectory started although it should have been rejected"
    assert max(np.abs(w[2]).max() for w in after) < 1e-3  # still holding the goal
    assert b.dead() is None


def test_second_trajectory_mid_motion_replaces(suite):
    # The hand-over time is not known exactly across processes: allow the start of
    # the second trajectory to be up to 0.2 rad from the first's desired state.
    b, s = suite(plant="ideal", extra={"ct_pid_controller": ["-p", "start_tolerance:=0.2"]})
    q0 = start_joints(TABLE)
    r = s.call(s.reset_cli, s.Reset.Request(positions=q0.tolist()), 20, b)
    assert r.success, r.message
    t_reset = s.last_stamp
    s.spin_until(lambda: s.last_stamp >= t_reset + 0.05, 30, "hold", b)
    first = s.PlanMotion.Request(goal_joints=(q0 + 0.3).tolist(), start_joints=q0.tolist(), kind="min_energy",
                                 duration=2.0, sample_period=0.001, execute=True)
    n_sum = len(s.summaries)
    assert s.execute(first, b).success
    s.spin_until(lambda: any(w[1] > 0.3 for w in s.errors[-5:]), 60, "the first motion to run", b)
    # Plan the second from the first's current desired state (the documented policy)
    t_now = s.errors[-1][1]
    from minjerk_planner.planning import plan_joints

    p1 = plan_joints("min_energy", q0, q0 + 0.3, 0.001, TABLE, duration=2.0)
    q_mid = p1.q[min(int(round(t_now / 0.001)) + 50, len(p1.q) - 1)]
    second = s.PlanMotion.Request(goal_joints=q0.tolist(), start_joints=q_mid.tolist(), kind="minmax_jerk",
                                  sample_period=0.001, execute=True)
    assert s.execute(second, b).success
    s.spin_until(lambda: len(s.summaries) >= n_sum + 2, 120, "both summaries", b)
    outcomes = [m.outcome for m in s.summaries[n_sum:]]
    assert outcomes[:2] == ["replaced", "completed"], outcomes
    assert s.summaries[n_sum].kind == "min_energy" and s.summaries[n_sum + 1].kind == "minmax_jerk"


def test_killing_the_controller_brakes_the_sim(suite):
    from sensor_msgs.msg import JointState

    b, s = suite(plant="realistic", mode="realtime")
    states = []
    s.node.create_subscription(JointState, "/joint_states", states.append, 100)
    # start a motion from wherever the arm is, then kill the controller mid-motion
    s.spin_until(lambda: len(states) > 10, 20, "joint states", b)
    q_now = np.array(states[-1].position)
    goal = np.clip(q_now + 0.4, TABLE.q_min, TABLE.q_max)
    resp = s.execute(s.PlanMotion.Request(goal_joints=goal.tolist(), start_joints=q_now.tolist(),
                                          kind="min_energy", duration=2.0), b)
    assert resp.success, resp.message
    time.sleep(0.7)
    ctrl = next(c for c in b.children if c.name == "ct_pid_controller")
    ctrl.popen.kill()
    ctrl.popen.wait(5)
    t_kill = time.monotonic()
    states.clear()
    s.spin_until(lambda: time.monotonic() > t_kill + 2.0, 10, "2 s after the kill")
    assert len(states) > 100, "the sim stopped publishing"
    q = np.array([m.position for m in states])
    v = np.array([m.velocity for m in states])
    # after the command timeout the arm is braked: at rest, not falling
    tail = slice(len(states) // 2, None)
    assert np.abs(v[tail]).max() < 1e-6
    assert np.ptp(q[tail], axis=0).max() < 1e-6
