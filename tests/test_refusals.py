"""Refusals that neither leak internals nor copy the attack (issue 21 item 4), against the
real sim, controller and planner as their own processes: an empty goal's plain reason; a
10^6-character joint name, kind, configuration or timing quoted short in the refusal and in
the node's log; unknown values of enumerated request fields and parameters refused with the
known ones listed; the sim's Reset with its plain reasons."""
import math

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from conftest import spin_until
from minjerk_bringup.actions import await_service, call_once, service_client
from minjerk_planner.kinematics import CONFIGURATIONS
from minjerk_planner.planning import KINDS
from test_action import NAMES, Q0, arm  # noqa: F401 - arm is the fixture
from test_hostile import planner_service

HUGE = "q" * 10**6
#: a refusal quotes a client's string short; the longest one here (the PUMA's eight
#: configurations listed) is ~320 characters
MAX_REFUSAL = 400
#: no log line of a node comes near the attack's size
MAX_LOG_LINE = 2000


def _longest_line(proc) -> int:
    return max(len(line) for line in proc.output().splitlines())


def _set(node, target, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = node.create_client(SetParameters, f"/{target}/set_parameters")
    assert spin_until(node, cli.service_is_ready, timeout=20)
    fut = cli.call_async(SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]))
    assert spin_until(node, fut.done, timeout=10)
    return fut.result().results[0]


def _hold_goal(q, names=NAMES):
    """Two points at the arm's position, 0.2 s apart: a goal that passes its checks."""
    return JointTrajectory(joint_names=list(names), points=[
        JointTrajectoryPoint(positions=list(map(float, q)), time_from_start=Duration(sec=0)),
        JointTrajectoryPoint(positions=list(map(float, q)), time_from_start=Duration(nanosec=200_000_000))])


def test_controller_goals_and_parameters(arm):  # noqa: F811
    c = arm("ideal")
    codes = c.Action.Result
    # an empty goal: the reason, not numpy's
    r = c.result(c.send(JointTrajectory(joint_names=NAMES)))
    assert (r.result.error_code, r.result.error_string) == (codes.INVALID_GOAL, "the trajectory has no points")
    # a 10^6-character joint name: quoted short
    r = c.result(c.send(_hold_goal(Q0, [HUGE] + NAMES[1:])))
    assert r.result.error_code == codes.INVALID_JOINTS, r.result.error_string[:300]
    assert "(1000000 characters)" in r.result.error_string and len(r.result.error_string) < MAX_REFUSAL
    # a tolerance for a joint with a huge name
    from minjerk_interfaces.msg import JointTolerance

    r = c.result(c.send(_hold_goal(Q0), path_tolerance=[JointTolerance(name=HUGE, position=0.1)]))
    assert r.result.error_code == codes.INVALID_JOINTS and len(r.result.error_string) < MAX_REFUSAL
    # kind stays a free label, of at most 256 characters (the front door's bound): a huge one
    # is refused, quoted short; one of 256 runs
    r = c.result(c.send(_hold_goal(Q0), kind=HUGE))
    assert r.result.error_code == codes.INVALID_GOAL, r.result.error_string[:300]
    assert "(1000000 characters)" in r.result.error_string and len(r.result.error_string) < MAX_REFUSAL
    r = c.result(c.send(_hold_goal(Q0), kind="k" * 256))
    assert r.result.error_code == codes.SUCCESSFUL, r.result.error_string[:300]
    # an enumerated parameter: an unknown value refused with the known ones, quoted short
    for bad in ("bogus", HUGE, "\x1b[2J"):
        res = _set(c.node, "ct_pid_controller", new_trajectory_policy=bad)
        assert not res.successful and "must be one of replace, reject, got '" in res.reason, res.reason[:300]
        assert len(res.reason) < MAX_REFUSAL
    res = _set(c.node, "ct_pid_controller", limit_checks=["position", HUGE])
    assert not res.successful and "one of position, velocity, acceleration, jerk, effort" in res.reason
    assert len(res.reason) < MAX_REFUSAL
    assert _set(c.node, "ct_pid_controller", new_trajectory_policy="reject").successful
    # the sim's Reset: plain reasons, the node's own words
    for positions, words in (([], "must have 6 values"), ([math.nan] * 6, "must be finite"),
                             ([0.0] * 10**6, "1000000 positions"), ([0.0] * 7, "must have 6 values"),
                             ([100.0] * 6, "outside the joint limits")):
        fut = c.reset_cli.call_async(c.Reset.Request(positions=positions))
        c.wait(fut.done, 30, "the reset's answer")
        m = fut.result().message
        assert not fut.result().success and words in m and len(m) < MAX_REFUSAL and "Error" not in m, m[:300]
    for proc in (c.sim, c.ctl):
        assert proc.alive() and _longest_line(proc) < MAX_LOG_LINE, proc.name
        assert HUGE[:1000] not in proc.output() and "Traceback" not in proc.output()
    print(f"longest log lines: sim {_longest_line(c.sim)}, controller {_longest_line(c.ctl)} characters")


def test_planner_requests_and_parameters(launch, rclpy_node):
    from minjerk_interfaces.srv import PlanMotion

    planner, node, spin, cli = planner_service(launch, rclpy_node, 60)

    def ask(**fields):
        req = PlanMotion.Request(start_joints=Q0.tolist(), goal_joints=(Q0 + 0.1).tolist(), kind="min_energy",
                                 omit_trajectory=True)
        for k, v in fields.items():
            setattr(req, k, v)
        return call_once(spin, cli, req, 30, alive=planner.alive)

    known = {"kind": ", ".join(KINDS), "timing": "kinematic, dynamic", "configuration": ", ".join(CONFIGURATIONS)}
    for field, words in known.items():
        for bad in (HUGE, "\xff", "\x1b[2J", "bogus"):
            r = ask(**{field: bad})
            assert not r.success and r.message.startswith(f"unknown {field} '"), (field, r.message[:300])
            assert words in r.message and len(r.message) < MAX_REFUSAL, r.message[:300]
            assert "\x1b" not in r.message
    # A string field ends at its first NUL on its way through rcl (rosidl's C strings): "\x00\xff"
    # reaches the planner as "", which is the default (kinematic timing), not an unknown value.
    r = ask(timing="\x00\xff")
    assert r.success and "kinematic timing" in r.message, r.message
    # TimeParameterize: its kind (a joint kind) and the path's joint names
    from minjerk_interfaces.srv import TimeParameterize

    tp = service_client(node, TimeParameterize, "/minjerk_planner/time_parameterize")
    await_service(spin, tp, 30, probe=TimeParameterize.Request(), alive=planner.alive)  # an empty path: refused
    path = [JointTrajectoryPoint(positions=(Q0 + d).tolist()) for d in (0.0, 0.1, 0.2)]
    for fields, words in ((dict(kind=HUGE, path=JointTrajectory(joint_names=NAMES, points=path)),
                           "known: minmax_jerk, min_energy"),
                          (dict(path=JointTrajectory(joint_names=[HUGE] + NAMES[1:], points=path)),
                           "(1000000 characters)")):
        r = call_once(spin, tp, TimeParameterize.Request(**fields), 30, alive=planner.alive)
        assert not r.success and words in r.message and len(r.message) < MAX_REFUSAL, r.message[:300]
    for bad in ("bogus", HUGE):
        res = _set(node, "minjerk_planner", default_kind=bad)
        assert not res.successful and f"default_kind must be one of {', '.join(KINDS)}, got '" in res.reason
        assert len(res.reason) < MAX_REFUSAL
    assert planner.alive() and _longest_line(planner) < MAX_LOG_LINE
    assert HUGE[:1000] not in planner.output() and "Traceback" not in planner.output()
    print(f"longest planner log line: {_longest_line(planner)} characters")
