"""A joint_trajectory_controller client drives the arm through FollowJointTrajectory.

The real sim and the real controller as their own processes, a plain rclpy
``ActionClient`` of control_msgs/action/FollowJointTrajectory in this one, sending what
MoveIt's simple controller manager or rqt_joint_trajectory_controller send: only the
target at a later time_from_start with stamp 0, positions-only waypoints, then cancel and
preempt. Every result's status, error_code and error_string is checked against what JTC
reports (README: "FollowJointTrajectory")."""
import numpy as np
import pytest
from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from minjerk_common import names as N
from minjerk_common.stamps import seconds_to_ns, set_ns, split_ns, to_ns
from test_action import NAMES, Q0, arm  # noqa: F401 - the arm fixture: sim + controller processes
from test_control_msgs_hash import EXPECTED

STEP = np.r_[0.1, -0.05, 0.08, 0.0, 0.1, -0.1]  # 0.1 rad at joint_1: what used to be "starts 0.1 rad away"


def points(times, positions, names=NAMES, stamp_ns=0):
    """A JointTrajectory with positions only (as MoveIt and rqt send them)."""
    msg = JointTrajectory(joint_names=list(names))
    set_ns(msg.header.stamp, stamp_ns)
    sec, nsec = split_ns(seconds_to_ns(np.asarray(times, float)))
    for k, q in enumerate(positions):
        msg.points.append(JointTrajectoryPoint(positions=[float(x) for x in q],
                                               time_from_start=Duration(sec=int(sec[k]), nanosec=int(nsec[k]))))
    return msg


class Jtc:
    """A FollowJointTrajectory client beside the test's Client (reset, streams)."""

    def __init__(self, c):
        from control_msgs.action import FollowJointTrajectory
        from rclpy.action import ActionClient
        from rclpy.qos import QoSProfile

        self.c, self.Action = c, FollowJointTrajectory
        self.client = ActionClient(c.node, FollowJointTrajectory, N.FOLLOW_JOINT_TRAJECTORY,
                                   feedback_sub_qos_profile=QoSProfile(depth=1000))
        c.wait(self.client.server_is_ready, 30, "the FollowJointTrajectory server")

    def send(self, traj, **fields):
        fb = []
        fut = self.client.send_goal_async(self.Action.Goal(trajectory=traj, **fields),
                                          feedback_callback=lambda m: fb.append(m.feedback))
        self.c.wait(fut.done, 20, "the goal response")
        gh = fut.result()
        assert gh.accepted  # every goal is accepted: a refusal comes as a result with its reason
        gh.feedback = fb
        gh.result_future = gh.get_result_async()
        return gh

    def result(self, gh, timeout=60):
        self.c.wait(gh.result_future.done, timeout, "the result")
        r = gh.result_future.result()
        return r.status, r.result


@pytest.fixture
def jtc(arm):  # noqa: F811
    c = arm("ideal")
    return c, Jtc(c)


def test_only_the_target_later_and_stamp_zero_runs_from_the_current_state(jtc):
    c, j = jtc
    target = Q0 + STEP
    gh = j.send(points([1.5], [target]))
    status, res = j.result(gh)
    assert (status, res.error_code, res.error_string) == (GoalStatus.STATUS_SUCCEEDED, res.SUCCESSFUL, "")
    fb = gh.feedback
    assert len(fb) >= 10
    f = fb[0]
    assert list(f.joint_names) == NAMES and f.multi_dof_joint_names == [] and f.multi_dof_desired.transforms == []
    assert len(f.desired.positions) == len(f.actual.positions) == len(f.error.positions) == 6
    # it started where the arm was (no jump: the first desired state is the held position) and ended at the target
    np.testing.assert_allclose(f.desired.positions, Q0, atol=1e-6)
    np.testing.assert_allclose(fb[-1].error.positions, np.subtract(fb[-1].desired.positions, fb[-1].actual.positions),
                               atol=1e-12)
    gid = bytes(gh.goal_id.uuid).hex()
    # the summary topic and the result come by different ways: wait for the summary
    c.wait(lambda: any(s.goal_id == gid for s in c.summaries), 10, "the motion's summary")
    ours = [s for s in c.summaries if s.goal_id == gid]
    assert ours[-1].outcome == "succeeded" and max(ours[-1].max_abs_error) < 0.05
    c.wait(lambda: c.latest and np.abs(np.subtract(c.latest[-1].position, target)).max() < 0.01, 10, "at the target")


def test_positions_only_waypoints_succeed(jtc):
    c, j = jtc
    P = [Q0, Q0 + 0.5 * STEP, Q0 + STEP, Q0 + 0.3 * STEP]
    status, res = j.result(j.send(points([0.0, 0.6, 1.2, 2.0], P)))
    assert (status, res.error_code, res.error_string) == (GoalStatus.STATUS_SUCCEEDED, 0, "")


def test_refusals_abort_with_jtc_codes_and_the_reason(jtc):
    c, j = jtc
    R = j.Action.Result
    # too little time for the way from the current state to the target: a limit breaks on the way
    gh = j.send(points([0.1], [Q0 + np.r_[1.0, 0, 0, 0, 0, 0]]))
    status, res = j.result(gh)
    assert status == GoalStatus.STATUS_ABORTED and res.error_code == R.INVALID_GOAL
    assert "beyond its limit" in res.error_string and "on the way from the arm's desired state" in res.error_string
    assert gh.feedback == []  # refused before it ran
    gh = j.send(points([1.0], [Q0], names=NAMES[:5] + ["elbow"]))
    status, res = j.result(gh)
    assert status == GoalStatus.STATUS_ABORTED and res.error_code == R.INVALID_JOINTS and "elbow" in res.error_string
    gh = j.send(points([1.0], [Q0], stamp_ns=1))
    status, res = j.result(gh)
    assert (status, res.error_code) == (GoalStatus.STATUS_ABORTED, R.OLD_HEADER_TIMESTAMP) and "not after" in \
        res.error_string
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    gh = j.send(points([1.0], [Q0]), multi_dof_trajectory=MultiDOFJointTrajectory(joint_names=["base"]))
    status, res = j.result(gh)
    assert (status, res.error_code) == (GoalStatus.STATUS_ABORTED, R.INVALID_JOINTS)
    assert "no planar or floating joint" in res.error_string


def test_tolerances_map_to_ours_and_a_path_violation_is_reported(jtc):
    c, j = jtc
    from control_msgs.msg import JointTolerance
    R = j.Action.Result
    # a path tolerance no real tracking meets: PATH_TOLERANCE_VIOLATED, naming the joint
    tight = [JointTolerance(name="joint_1", position=1e-9)]
    status, res = j.result(j.send(points([1.0], [Q0 + STEP]), path_tolerance=tight))
    assert (status, res.error_code) == (GoalStatus.STATUS_ABORTED, R.PATH_TOLERANCE_VIOLATED)
    assert res.error_string.startswith("joint_1: position error")
    c.reset()
    # an unknown joint in a tolerance: INVALID_JOINTS (JTC falls back to its defaults instead)
    status, res = j.result(j.send(points([1.0], [Q0 + STEP]), goal_tolerance=[JointTolerance(name="nope",
                                                                                              position=0.1)]))
    assert (status, res.error_code) == (GoalStatus.STATUS_ABORTED, R.INVALID_JOINTS) and "nope" in res.error_string


def test_cancel_stops_and_ends_canceled_with_the_reason(jtc):
    c, j = jtc
    gh = j.send(points([3.0], [Q0 + 3 * STEP]))
    c.wait(lambda: len(gh.feedback) >= 10, 20, "the goal running")
    cf = gh.cancel_goal_async()
    c.wait(cf.done, 10, "the cancel response")
    status, res = j.result(gh)
    # JTC's canceled result carries error_code 0; the reason is ours
    assert (status, res.error_code) == (GoalStatus.STATUS_CANCELED, 0)
    assert res.error_string.startswith("canceled by the client at") and "at rest and holding" in res.error_string


def test_a_new_goal_preempts_the_running_one(jtc):
    c, j = jtc
    R = j.Action.Result
    first = j.send(points([3.0], [Q0 + 3 * STEP]))
    c.wait(lambda: len(first.feedback) >= 10, 20, "the first goal running")
    here = np.array(first.feedback[-1].desired.positions)
    second = j.send(points([1.5], [here - STEP]))
    status, res = j.result(first)
    assert (status, res.error_code) == (GoalStatus.STATUS_ABORTED, R.INVALID_GOAL), res.error_string
    assert res.error_string.startswith(f"preempted by goal {bytes(second.goal_id.uuid).hex()} at")
    status, res = j.result(second)
    assert (status, res.error_code, res.error_string) == (GoalStatus.STATUS_SUCCEEDED, 0, "")
    # the second took over from the first's desired state: no jump in the desired position
    d = [np.array(f.desired.positions) for f in first.feedback + second.feedback]
    assert max(np.abs(np.diff(d, axis=0)).max(axis=1)) < 0.05


def test_the_server_on_the_graph_has_control_msgs_types(jtc):
    """What a stock client matches on: the types by name and, on the feedback topic, by hash
    (the controller turns rclpy's type description service off; test_control_msgs_hash.py
    asks a server of the same build for the services' hashes)."""
    c, j = jtc
    node = c.node
    base = N.FOLLOW_JOINT_TRAJECTORY + "/_action/"
    hosts = [(name, ns) for name, ns in node.get_node_names_and_namespaces()
             if any(s == base + "send_goal" for s, _ in node.get_service_names_and_types_by_node(name, ns))]
    assert len(hosts) == 1, hosts
    services = dict(node.get_service_names_and_types_by_node(*hosts[0]))
    assert services[base + "send_goal"] == ["control_msgs/action/FollowJointTrajectory_SendGoal"]
    assert services[base + "get_result"] == ["control_msgs/action/FollowJointTrajectory_GetResult"]
    infos = node.get_publishers_info_by_topic(base + "feedback")
    assert [str(i.topic_type_hash) for i in infos] == [EXPECTED["control_msgs/action/FollowJointTrajectory_FeedbackMessage"]]
