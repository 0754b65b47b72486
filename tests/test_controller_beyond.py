"""The controller beyond full (q, q', q'') goals, across processes (the real sim and the
real controller as their own processes; fixtures of test_action.py):

- a JointTrajectory of positions only (as JTC accepts it) is fitted and executed;
- the DesiredState service answers during a motion, for the latest tick and ahead;
- a goal planned from the DesiredState at a stamp ahead takes over there with the
  desired position and velocity continuous (the planner's replanning protocol)."""
import numpy as np
from builtin_interfaces.msg import Duration
import pytest
from test_action import CONFIG, NAMES, Q0, TABLE, Client, planned, trajectory_msg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from minjerk_common import names as N
from minjerk_common.stamps import seconds_to_ns, set_ns, split_ns, to_ns
from minjerk_planner import boundary
from minjerk_planner.profiles import MIN_ENERGY


@pytest.fixture
def arm(launch, rclpy_node):
    """test_action's fixture without the subscription to every joint state (less load on this
    process, so that it keeps up with the 1 kHz tracking messages)."""
    def _arm(plant="ideal"):
        assert plant == "ideal", "this fixture sets the controller up for the ideal plant only"
        sim = launch("puma_sim", "puma_sim", ros_args=["--params-file", str(CONFIG / "puma_sim.yaml"),
                                                       "-p", f"profile:={plant}"])
        ctl = launch("ct_pid_controller", "ct_pid_controller",
                     ros_args=["--params-file", str(CONFIG / "controller.yaml"),
                               "-p", "armature_compensation:=false", "-p", "friction_compensation:=false",
                               # these tests are not about the watchdog: a loaded 2-core machine can stall 1 s
                               "-p", "state_timeout:=5.0"])
        c = Client(rclpy_node, [sim, ctl], all_states=False)
        c.sim, c.ctl = sim, ctl
        c.ready()
        c.reset()
        return c

    return _arm


def waypoints(K=20, seed=7):
    rng = np.random.default_rng(seed)
    t = np.round(np.cumsum(np.r_[0.0, rng.uniform(0.2, 0.35, K - 1)]), 3)  # on the 1 ms ticks
    P = Q0 + np.cumsum(np.vstack([np.zeros(6), rng.uniform(-0.06, 0.06, (K - 1, 6))]), axis=0)
    return t, P


def positions_msg(t, P, stamp_ns=0, velocities=None):
    msg = JointTrajectory(joint_names=NAMES)
    set_ns(msg.header.stamp, stamp_ns)
    sec, nsec = split_ns(seconds_to_ns(t))
    for k in range(len(t)):
        pt = JointTrajectoryPoint(positions=P[k].tolist(), time_from_start=Duration(sec=int(sec[k]),
                                                                                    nanosec=int(nsec[k])))
        if velocities is not None:
            pt.velocities = velocities[k].tolist()
        msg.points.append(pt)
    return msg


def desired_state(c, stamp_ns=0):
    from minjerk_interfaces.srv import DesiredState

    if not hasattr(c, "ds_cli"):
        c.ds_cli = c.node.create_client(DesiredState, N.DESIRED_STATE)
        c.wait(c.ds_cli.service_is_ready, 20, "the DesiredState service")
    req = DesiredState.Request()
    set_ns(req.stamp, stamp_ns)
    fut = c.ds_cli.call_async(req)
    c.wait(fut.done, 10, "the DesiredState answer")
    return fut.result()


def test_a_position_only_20_point_trajectory_succeeds_with_small_error(arm):
    c = arm("ideal")
    t, P = waypoints()
    gh = c.send(positions_msg(t, P), kind="waypoints")
    r = c.result(gh, timeout=120)
    res = r.result
    assert r.status == 4 and res.error_code == res.SUCCESSFUL, (res.error_code, res.error_string)
    s = res.summary
    print(f"position-only {len(t)} points, {t[-1]:.3f} s: max|e| = {max(s.max_abs_error):.3e} rad, "
          f"rms = {max(s.rms_error):.3e} rad, {s.samples} ticks")
    assert s.samples >= t[-1] * 1000 and max(s.max_abs_error) < 1e-3 and sum(s.saturation_count) == 0
    # the desired curve the controller followed passes every point at its time
    start = to_ns(gh.feedback[1].header.stamp) - round(gh.feedback[1].trajectory_time * 1e9)
    knots = {start + int(x) for x in seconds_to_ns(t)}
    at = {to_ns(e.header.stamp): np.array(e.desired_position) for e in c.errors if to_ns(e.header.stamp) in knots}
    assert len(at) >= len(t) // 2  # a busy test process may miss some of the 1 kHz messages
    for k, x in enumerate(seconds_to_ns(t)):
        if start + int(x) in at:
            np.testing.assert_allclose(at[start + int(x)], P[k], rtol=0, atol=1e-12)


def test_a_too_fast_position_only_trajectory_is_refused_with_the_violation(arm):
    c = arm("ideal")
    t, P = waypoints()
    res = c.result(c.send(positions_msg(t * 0.1, P))).result
    assert res.error_code == res.INVALID_GOAL and "beyond its limit" in res.error_string
    assert "minimum-jerk spline fitted through the points' positions" in res.error_string, res.error_string


def test_desired_state_answers_during_a_motion(arm):
    c = arm("ideal")
    idle = desired_state(c)
    assert idle.success and not idle.moving and idle.goal_id == "" and list(idle.joint_names) == NAMES
    np.testing.assert_allclose(idle.position, Q0, atol=1e-9)
    gh = c.send(trajectory_msg(planned(Q0, Q0 + 0.5, duration=3.0)), kind="min_energy")
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.5, 30, "mid-motion")
    now = desired_state(c)
    gid = bytes(gh.goal_id.uuid).hex()
    assert now.success and now.moving and now.goal_id == gid, now.message
    assert max(abs(v) for v in now.velocity) > 0.05
    ahead_ns = to_ns(now.stamp) + 400_000_000
    ahead = desired_state(c, ahead_ns)
    assert ahead.success and to_ns(ahead.stamp) == ahead_ns and ahead.moving
    past = desired_state(c, to_ns(now.stamp) - 1_000_000)
    assert not past.success and "before the controller's latest tick" in past.message
    # the tick at that stamp commands exactly what was answered
    c.wait(lambda: c.errors and to_ns(c.errors[-1].header.stamp) > ahead_ns, 30, "the stamp asked for")
    e = [m for m in c.errors if to_ns(m.header.stamp) == ahead_ns]
    assert e, "no tracking message at the stamp"
    np.testing.assert_allclose(e[0].desired_position, ahead.position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(e[0].desired_velocity, ahead.velocity, rtol=0, atol=1e-12)
    assert c.result(gh).result.error_code == 0


def _splice_at_a_stamp_ahead(c, margin_ns):
    """One try of the replanning protocol: a first goal, mid-motion a second one planned from
    the DesiredState at now + margin, stamped there. Returns everything the checks need."""
    p1 = planned(Q0, Q0 + 0.5, duration=6.0)
    g1 = c.send(trajectory_msg(p1), kind="min_energy")
    c.wait(lambda: len(g1.feedback) > 1 and g1.feedback[-1].trajectory_time > 1.0, 30, "mid-motion")
    f = g1.feedback[-1]
    t1 = to_ns(f.header.stamp) - int(round(f.trajectory_time * 1e9))  # the first goal's t = 0
    ts = to_ns(desired_state(c).stamp) + margin_ns
    x = desired_state(c, ts)
    assert x.success and x.moving
    k_ts = (ts - t1) // 1_000_000
    old = (p1.q[k_ts], p1.qd[k_ts], p1.qdd[k_ts])  # the first goal's desired state at ts (a knot)
    for got, want in zip((x.position, x.velocity, x.acceleration), old):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    lim = boundary.Limits(TABLE.v_max, TABLE.a_max, TABLE.j_max)
    x0 = boundary.State(np.array(x.position), np.array(x.velocity), np.array(x.acceleration))
    q2 = Q0 - 0.1
    tr = boundary.plan(MIN_ENERGY, x0, boundary.State(q2, np.zeros(6), np.zeros(6)), lim)
    t, s = tr.sample(0.001)
    msg = positions_msg(t, s.q, stamp_ns=ts)
    for k, pt in enumerate(msg.points):
        pt.velocities, pt.accelerations = s.qd[k].tolist(), s.qdd[k].tolist()
    g2 = c.send(msg, kind="min_energy")
    r1, r2 = c.result(g1).result, c.result(g2, timeout=120).result
    return p1, t1, ts, tr, r1, r2


def test_a_goal_planned_from_the_desired_state_ahead_takes_over_without_a_jump(arm):
    c = arm("ideal")
    # The lockstep sim runs faster than real time, so the stamp needs a margin for planning
    # and sending; a loaded machine can take longer than the margin. A goal that arrives after
    # its stamp is refused (OLD_HEADER_TIMESTAMP, the first goal runs on): that is the
    # protocol working, so try again with twice the margin, from rest at Q0.
    for margin_ns in (600_000_000, 1_200_000_000, 2_400_000_000):
        p1, t1, ts, tr, r1, r2 = _splice_at_a_stamp_ahead(c, margin_ns)
        if r2.error_code != r2.OLD_HEADER_TIMESTAMP:
            break
        assert r1.error_code == r1.SUCCESSFUL, r1.error_string
        print(f"the second goal arrived after its stamp (margin {margin_ns / 1e9:.1f} s): {r2.error_string}")
        c.reset()
    assert r1.error_code == r1.PREEMPTED and to_ns(r1.summary.header.stamp) == ts, r1.error_string
    assert r2.error_code == r2.SUCCESSFUL, r2.error_string
    # The result can come before the 1 kHz tracking stream: a loaded test process reads that
    # stream behind the sim. Wait until it has read past the new motion's end.
    T_end = ts + int(round(tr.duration * 1e9))
    c.wait(lambda: c.errors and to_ns(c.errors[-1].header.stamp) >= T_end, 60, "the tracking stream past the motion")
    by = {to_ns(m.header.stamp): m for m in c.errors}
    ms = 1_000_000
    before = [k for k in by if ts - 30 * ms <= k < ts]
    after = [k for k in by if ts <= k <= ts + 30 * ms]
    assert before and after, "no tracking messages around the splice"
    # the desired state commanded: the first goal's up to ts, the new one from ts on (both exactly)
    for k in before:
        np.testing.assert_allclose(by[k].desired_position, p1.q[(k - t1) // ms], rtol=0, atol=1e-9)
    for k in after:
        d = tr.evaluate([(k - ts) * 1e-9])
        np.testing.assert_allclose(by[k].desired_position, d.q[0], rtol=0, atol=1e-9)
        np.testing.assert_allclose(by[k].desired_velocity, d.qd[0], rtol=0, atol=1e-9)
    # tracking across the splice no worse than in the steady part of the new motion
    T2 = int(round(tr.duration * 1e9))
    e = {k: np.abs(m.position_error).max() for k, m in by.items()}
    e_before = max(v for k, v in e.items() if ts - 200 * ms <= k < ts)
    e_splice = max(v for k, v in e.items() if ts <= k < ts + 50 * ms)
    e_steady = max(v for k, v in e.items() if ts + 50 * ms <= k <= ts + T2)
    print(f"splice: max|e| 0.2 s before {e_before:.3e} rad, first 50 ms after {e_splice:.3e} rad, "
          f"rest of the new motion ({tr.duration:.3f} s) {e_steady:.3e} rad")
    assert e_splice <= e_steady
