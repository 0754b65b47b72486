"""The controller's ExecuteTrajectory action across processes: the real sim and the real
controller as their own processes, an rclpy action client in this one.

The sim on this branch may or may not publish /puma_sim/commander: the controller works
either way."""
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from conftest import CONFIG, spin_until
from minjerk_common import names as N
from minjerk_common.stamps import seconds_to_ns, set_ns, split_ns, to_ns
from minjerk_planner.planning import MotionRequest, plan
from puma_description import load_table

TABLE = load_table()
NAMES = list(TABLE.joint_names)
Q0 = np.array([0.1, 0.6, -0.9, 0.2, 0.5, -0.3])


def trajectory_msg(p, stamp_ns=0, names=NAMES):
    """A JointTrajectory from a MotionPlan, built from arrays."""
    msg = JointTrajectory(joint_names=list(names))
    set_ns(msg.header.stamp, stamp_ns)
    sec, nsec = split_ns(seconds_to_ns(p.time))
    for k in range(len(p.time)):
        msg.points.append(JointTrajectoryPoint(
            positions=p.q[k].tolist(), velocities=p.qd[k].tolist(), accelerations=p.qdd[k].tolist(),
            time_from_start=Duration(sec=int(sec[k]), nanosec=int(nsec[k]))))
    return msg


def planned(q0, qf, kind="min_energy", duration=0.0):
    return plan(MotionRequest(start_joints=np.asarray(q0, float), goal_joints=np.asarray(qf, float), kind=kind,
                              sample_period=0.001, duration=duration), TABLE)


class Client:
    """Action client, sim reset, and the streams the tests look at."""

    def __init__(self, node, procs, all_states=True):
        from minjerk_interfaces.action import ExecuteTrajectory
        from minjerk_interfaces.msg import MotionSummary, TrackingError
        from minjerk_interfaces.srv import Reset
        from rclpy.action import ActionClient
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        self.node, self.procs = node, procs
        self.Action = ExecuteTrajectory
        self.Reset = Reset
        self.action = ActionClient(node, ExecuteTrajectory, N.EXECUTE_TRAJECTORY,
                                   feedback_sub_qos_profile=QoSProfile(depth=1000))
        self.reset_cli = node.create_client(Reset, N.SIM_RESET)
        self.states, self.errors, self.summaries = [], [], []
        if all_states:  # every state: a load that can make this process fall behind at 1 kHz
            node.create_subscription(JointState, N.JOINT_STATES, self.states.append, 1000)
        self.latest = []  # depth 1: the newest state, never a backlog
        node.create_subscription(JointState, N.JOINT_STATES, self.latest.append, 1)
        node.create_subscription(TrackingError, N.TRACKING_ERROR, self.errors.append, 10000)
        node.create_subscription(MotionSummary, N.MOTION_SUMMARY, self.summaries.append, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))

    def wait(self, pred, timeout, what):
        ok = spin_until(self.node, lambda: pred() or any(not p.alive() for p in self.procs), timeout)
        dead = [p for p in self.procs if not p.alive()]
        assert not dead, f"{dead[0].name} died:\n{dead[0].output()[-3000:]}"
        assert ok, f"timed out waiting for {what}"

    def ready(self):
        self.wait(lambda: self.action.server_is_ready() and self.reset_cli.service_is_ready() and self.errors,
                  60, "the action server, the sim's reset and tracking errors")

    @property
    def now_ns(self):
        """The sim's time now: the next state that arrives on a depth-1 subscription."""
        self.latest.clear()
        self.wait(lambda: self.latest, 10, "a fresh joint state")
        return to_ns(self.latest[-1].header.stamp)

    def reset(self, q=Q0):
        fut = self.reset_cli.call_async(self.Reset.Request(positions=list(map(float, q))))
        self.wait(fut.done, 20, "the reset")
        assert fut.result().success, fut.result().message
        t = self.now_ns
        self.wait(lambda: self.errors and to_ns(self.errors[-1].header.stamp) > t + 50_000_000, 30, "holding")

    def send(self, traj_msg, kind="", **goal_fields):
        fb = []
        goal = self.Action.Goal(trajectory=traj_msg, kind=kind, **goal_fields)
        fut = self.action.send_goal_async(goal, feedback_callback=lambda m: fb.append(m.feedback))
        self.wait(fut.done, 20, "the goal response")
        gh = fut.result()
        assert gh.accepted  # protocol 1: every goal is accepted
        gh.feedback = fb
        gh.result_future = gh.get_result_async()
        return gh

    def result(self, gh, timeout=60):
        self.wait(gh.result_future.done, timeout, "the result")
        return gh.result_future.result()


@pytest.fixture
def arm(launch, rclpy_node):
    def _arm(plant="ideal", controller_args=()):
        sim_args = ["-p", f"profile:={plant}"]
        ctl_args = list(controller_args)
        if plant == "ideal":
            ctl_args += ["-p", "armature_compensation:=false", "-p", "friction_compensation:=false"]
        # the params file first: later -p overrides win
        sim = launch("puma_sim", "puma_sim", ros_args=["--params-file", str(CONFIG / "puma_sim.yaml"), *sim_args])
        ctl = launch("ct_pid_controller", "ct_pid_controller",
                     ros_args=["--params-file", str(CONFIG / "controller.yaml"), *ctl_args])
        c = Client(rclpy_node, [sim, ctl])
        c.sim, c.ctl = sim, ctl
        c.ready()
        c.reset()
        return c

    return _arm


def test_a_planned_goal_succeeds_with_statistics_and_feedback(arm):
    c = arm("ideal")
    p = planned(Q0, Q0 + 0.3, "minmax_jerk", duration=1.0)
    gh = c.send(trajectory_msg(p), kind="minmax_jerk")
    r = c.result(gh)
    res = r.result
    assert r.status == 4 and res.error_code == res.SUCCESSFUL, (res.error_code, res.error_string)
    s = res.summary
    assert s.outcome == "succeeded" and s.kind == "minmax_jerk" and s.goal_id == bytes(gh.goal_id.uuid).hex()
    assert s.samples >= 1000 and 0 < max(s.max_abs_error) < 1e-3 and max(s.peak_effort) > 1.0
    assert sum(s.saturation_count) == 0
    fb = gh.feedback
    # one feedback at acceptance (trajectory_time <= 0), then >= 10 Hz of sim time, not every tick
    assert fb[0].trajectory_time <= 0.0
    stamps = np.array([to_ns(f.header.stamp) for f in fb]) * 1e-9
    running = stamps[1:]
    assert np.diff(running).max() <= 0.1 + 1e-9 and len(fb) < s.samples / 10
    assert list(fb[-1].joint_names) == NAMES and len(fb[-1].error.positions) == 6
    # the summary topic (transient local) carries the same outcome
    c.wait(lambda: any(m.goal_id == s.goal_id for m in c.summaries), 10, "the summary")


def test_wrong_start_ends_invalid_goal_with_the_reason_before_any_feedback(arm):
    c = arm("ideal")
    gh = c.send(trajectory_msg(planned(Q0 + 0.5, Q0 + 0.6)))
    res = c.result(gh).result
    assert res.error_code == res.INVALID_GOAL and "away from the arm's desired position" in res.error_string
    assert gh.feedback == [] and res.summary.outcome == "rejected"


def test_old_stamp_is_refused_and_a_future_stamp_waits(arm):
    c = arm("ideal")
    p = planned(Q0, Q0 + 0.1, duration=0.4)
    res = c.result(c.send(trajectory_msg(p, stamp_ns=c.now_ns - 1_000_000))).result
    assert res.error_code == res.OLD_HEADER_TIMESTAMP, res.error_string
    start = c.now_ns + 1_500_000_000  # margin: the lockstep sim runs faster than real time
    gh = c.send(trajectory_msg(p, stamp_ns=start))
    res = c.result(gh).result
    assert res.error_code == res.SUCCESSFUL, res.error_string
    assert gh.feedback[0].trajectory_time < 0
    running = [f for f in gh.feedback if f.trajectory_time > 0]
    assert running and all(abs(to_ns(f.header.stamp) - f.trajectory_time * 1e9 - start) < 1000 for f in running)


@pytest.mark.parametrize("case, words", [
    ("step", "of joint_1 is"), ("huge_velocity", "1e+300 rad/s"), ("names", "unknown joint names")])
def test_infeasible_goals_are_refused_with_the_violation(arm, case, words):
    c = arm("ideal")
    msg = JointTrajectory(joint_names=NAMES)
    q1 = Q0.copy()
    v1 = np.zeros(6)
    if case == "step":
        q1[0] += 1.0  # 1 rad in 1 ms
    if case == "huge_velocity":
        v1[2] = 1e300
    for k, (q, v) in enumerate(((Q0, np.zeros(6)), (q1, v1))):
        msg.points.append(JointTrajectoryPoint(positions=q.tolist(), velocities=v.tolist(),
                                               accelerations=[0.0] * 6, time_from_start=Duration(nanosec=k * 1_000_000)))
    if case == "names":
        msg.joint_names = NAMES[:5] + ["elbow"]
    res = c.result(c.send(msg)).result
    want = res.INVALID_JOINTS if case == "names" else res.INVALID_GOAL
    assert res.error_code == want and words in res.error_string, res.error_string
    # nothing moved
    assert all(e.trajectory_time < 0 for e in c.errors[-50:])


def test_cancel_mid_motion_comes_to_rest_without_saturation(arm):
    c = arm("realistic")
    gh = c.send(trajectory_msg(planned(Q0, Q0 + 0.8, "min_energy", duration=1.5)), kind="min_energy")
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.6, 30, "mid-motion")
    assert max(abs(v) for v in gh.feedback[-1].desired.velocities) > 0.3
    cf = gh.cancel_goal_async()
    c.wait(cf.done, 10, "the cancel response")
    t_cancel = c.now_ns
    r = c.result(gh)
    res = r.result
    assert r.status == 5 and res.error_code == res.CANCELED, (r.status, res.error_string)
    assert sum(res.summary.saturation_count) == 0
    t_end = to_ns(res.summary.header.stamp)
    c.wait(lambda: c.states and to_ns(c.states[-1].header.stamp) > t_end + 600_000_000 and c.errors
           and to_ns(c.errors[-1].header.stamp) > t_end, 30, "0.6 s after the stop")
    after = [m for m in c.states if to_ns(m.header.stamp) >= t_end + 500_000_000]
    assert after and max(np.abs(m.velocity).max() for m in after) < 1e-3
    stop = [e for e in c.errors if t_cancel <= to_ns(e.header.stamp) <= t_end]
    assert not any(any(e.saturated) for e in stop)
    assert (t_end - t_cancel) * 1e-9 < 2.0


def _send_stamped(c, make, kind, lead_ns=1_000_000_000, tries=4):
    """Send ``make(stamp)`` stamped ``lead_ns`` ahead of our view of sim time; the lockstep
    sim runs several times faster than real time and our view lags, so a goal that comes
    back OLD_HEADER_TIMESTAMP is sent again with twice the lead. Returns (handle, stamp)."""
    from minjerk_interfaces.action import ExecuteTrajectory

    for i in range(tries):
        t = c.now_ns + lead_ns * 2**i
        g = c.send(make(t), kind=kind)
        c.wait(lambda: g.feedback or g.result_future.done(), 30, "the goal's acceptance")
        if g.feedback or g.result_future.result().result.error_code != ExecuteTrajectory.Result.OLD_HEADER_TIMESTAMP:
            return g, t
    raise AssertionError(f"every stamp came too late ({tries} tries)")


def test_second_goal_mid_motion_preempts_the_first_which_hands_over(arm):
    c = arm("ideal", controller_args=["-p", "start_tolerance:=0.05"])
    p1 = planned(Q0, Q0 + 0.3, duration=10.0)
    g1, t_start = _send_stamped(c, lambda t: trajectory_msg(p1, stamp_ns=t), "min_energy")
    c.wait(lambda: g1.result_future.done() or g1.feedback and g1.feedback[-1].trajectory_time > 0.3, 30,
           "the first motion")
    assert not g1.result_future.done(), g1.result_future.result().result.error_string

    def second(t2):  # from the first's desired state at its start
        k = int(round((t2 - t_start) * 1e-6))
        assert k < len(p1.q) - 500, "the first motion ended before the second could start"
        return trajectory_msg(planned(p1.q[k], Q0, "min_energy"), stamp_ns=t2)

    g2, t2 = _send_stamped(c, second, "min_energy")
    r1, r2 = c.result(g1).result, c.result(g2).result
    assert r1.error_code == r1.PREEMPTED and r1.summary.outcome == "preempted", (r1.error_string, r2.error_string)
    assert r2.error_code == r2.SUCCESSFUL, r2.error_string
    assert to_ns(r1.summary.header.stamp) == t2


def test_topic_input_runs_fire_and_forget_with_outcome_on_the_summary(arm):
    c = arm("ideal")
    pub = c.node.create_publisher(JointTrajectory, N.CONTROLLER_TRAJECTORY, 10)
    c.wait(lambda: pub.get_subscription_count() > 0, 10, "the controller's topic input")
    n0 = len(c.summaries)
    pub.publish(trajectory_msg(planned(Q0, Q0 + 0.1, duration=0.4)))
    c.wait(lambda: len(c.summaries) > n0, 30, "the summary")
    s = c.summaries[-1]
    assert s.outcome == "succeeded" and s.goal_id == "" and s.error_code == 0


def test_commands_carry_the_commander_id(arm, rclpy_node):
    from sensor_msgs.msg import JointState

    c = arm("ideal")
    cmds = []
    rclpy_node.create_subscription(JointState, N.EFFORT_COMMAND, cmds.append, 100)
    c.wait(lambda: len(cmds) > 5, 10, "commands")
    ids = {m.header.frame_id for m in cmds}
    assert len(ids) == 1 and ids.pop().startswith("/ct_pid_controller#")


# ------------------------------------------------------------------ parameters
def _set(c, **values):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    cli = c.node.create_client(SetParameters, N.parameter_service(N.CONTROLLER_NODE, "set"))
    c.wait(cli.service_is_ready, 10, "SetParameters")
    params = []
    for k, v in values.items():
        pv = (ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v) if isinstance(v, float) else
              ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v))
        params.append(Parameter(name=k, value=pv))
    fut = cli.call_async(SetParameters.Request(parameters=params))
    c.wait(fut.done, 10, "SetParameters")
    return fut.result().results[0]


def _get(c, name):
    from rcl_interfaces.srv import GetParameters

    cli = c.node.create_client(GetParameters, N.parameter_service(N.CONTROLLER_NODE, "get"))
    c.wait(cli.service_is_ready, 10, "GetParameters")
    fut = cli.call_async(GetParameters.Request(names=[name]))
    c.wait(fut.done, 10, "GetParameters")
    return fut.result().values[0]


def test_parameters_valid_change_takes_effect_invalid_is_refused(arm):
    c = arm("ideal")
    for name, value, words in (("natural_frequency", -5.0, "natural_frequency"),
                               ("natural_frequency", float("nan"), "natural_frequency"),
                               ("new_trajectory_policy", "bogus", "one of replace, reject"),
                               ("robot", "ur5", "read-only")):
        r = _set(c, **{name: value})
        assert not r.successful and words in r.reason, (name, r.reason)
    assert _get(c, "natural_frequency").double_value == 40.0
    # a valid change takes effect: with policy reject a second goal is refused
    assert _set(c, new_trajectory_policy="reject").successful
    p = planned(Q0, Q0 + 0.3, duration=1.0)
    g1 = c.send(trajectory_msg(p))
    c.wait(lambda: g1.feedback and g1.feedback[-1].trajectory_time > 0.2, 30, "the first motion")
    r2 = c.result(c.send(trajectory_msg(planned(Q0, Q0 + 0.1))))
    assert r2.result.error_code == r2.result.INVALID_GOAL and "reject" in r2.result.error_string
    assert c.result(g1).result.error_code == 0
    # and softer gains track worse: natural_frequency 40 -> 5 rad/s
    e40 = max(c.result(g1).result.summary.max_abs_error)
    assert _set(c, natural_frequency=5.0).successful
    back = planned(Q0 + 0.3, Q0, duration=1.0)
    e5 = max(c.result(c.send(trajectory_msg(back))).result.summary.max_abs_error)
    assert _get(c, "natural_frequency").double_value == 5.0
    print("max|e| at w = 40 and 5 rad/s:", e40, e5)
    assert e5 > 3.0 * e40, (e40, e5)


def test_bad_start_up_value_is_one_fatal_line_and_sigint_is_clean(launch, rclpy_node):
    bad = launch("ct_pid_controller", "ct_pid_controller",
                 ros_args=["--params-file", str(CONFIG / "controller.yaml"), "-p", "natural_frequency:=-5.0"])
    bad.popen.wait(30)
    out = bad.output()
    assert bad.popen.returncode not in (0, None)
    assert out.count("[FATAL]") == 1 and "cannot start" in out and "natural_frequency" in out, out
    assert "Traceback" not in out
    good = launch("ct_pid_controller", "ct_pid_controller", params_file=CONFIG / "controller.yaml")
    deadline = time.monotonic() + 30
    while "ready as commander" not in good.output() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert "ready as commander" in good.output(), good.output()
    rc = good.stop()
    out = good.output()
    assert rc == 0 and "Traceback" not in out and "[FATAL]" not in out, out


def test_sim_reset_mid_goal_aborts_with_state_jump_and_holds_the_new_position(arm):
    c = arm("ideal")
    gh = c.send(trajectory_msg(planned(Q0, Q0 + 0.3, duration=3.0)))
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.2, 30, "the motion")
    q_new = Q0 - 0.2
    fut = c.reset_cli.call_async(c.Reset.Request(positions=q_new.tolist()))
    res = c.result(gh).result
    assert res.error_code == res.ABORTED_STATE_JUMP and "jumped" in res.error_string, res.error_string
    c.wait(fut.done, 10, "the reset")
    t = c.now_ns
    c.wait(lambda: to_ns(c.errors[-1].header.stamp) > t + 200_000_000, 30, "holding")
    np.testing.assert_allclose(c.errors[-1].desired_position, q_new, atol=1e-6)


def test_sim_gone_mid_goal_aborts_with_state_timeout(arm):
    c = arm("ideal")
    gh = c.send(trajectory_msg(planned(Q0, Q0 + 0.3, duration=3.0)))
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.2, 30, "the motion")
    c.sim.kill()
    c.procs = [c.ctl]
    res = c.result(gh, 30).result
    assert res.error_code == res.ABORTED_STATE_TIMEOUT and "state_timeout" in res.error_string, res.error_string


def test_sigint_mid_goal_leaves_no_traceback_and_no_fatal_line(arm):
    c = arm("ideal")
    gh = c.send(trajectory_msg(planned(Q0, Q0 + 0.3, duration=3.0)))
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.2, 30, "the motion")
    c.procs = [c.sim]
    rc = c.ctl.stop()
    out = c.ctl.output()
    assert rc == 0 and "Traceback" not in out and "[FATAL]" not in out and "Exception" not in out, out
