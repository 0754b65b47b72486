"""Protocol 3, the controller's side: when /puma_sim/commander names someone else, the running
goal ends ABORTED_LOST_ARM and the controller stops commanding; when the arm is free again
it commands (holds) again. The holder is published from this test (the sim on this branch
may not publish it), as the sim would: reliable, transient local, depth 1."""
import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from conftest import spin_until
from minjerk_common import names as N
from minjerk_common.stamps import to_ns
from test_action import Q0, arm, planned, trajectory_msg  # noqa: F401 - the arm fixture


def test_lost_arm_aborts_and_stops_commanding_until_free(arm, rclpy_node):
    c = arm("ideal")
    cmds = []
    rclpy_node.create_subscription(JointState, N.EFFORT_COMMAND, cmds.append, 1000)
    holder = rclpy_node.create_publisher(String, N.SIM_COMMANDER, QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    c.wait(lambda: cmds, 10, "commands")
    ours = cmds[-1].header.frame_id
    holder.publish(String(data=ours))  # we hold it: nothing changes
    gh = c.send(trajectory_msg(planned(Q0, Q0 + 0.3, duration=3.0)))
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.2, 30, "the motion")
    holder.publish(String(data="/intruder#deadbeef"))
    res = c.result(gh).result
    assert res.error_code == res.ABORTED_LOST_ARM and "/intruder#deadbeef" in res.error_string, res.error_string
    # a new goal is refused while someone else holds the arm
    r2 = c.result(c.send(trajectory_msg(planned(Q0, Q0 + 0.1)))).result
    assert r2.error_code == r2.ABORTED_LOST_ARM
    # nothing is commanded while the arm is someone else's: the lockstep sim, unanswered,
    # stops stepping and the newest command stamp stops advancing
    spin_until(rclpy_node, lambda: False, 1.0)  # drain what was in flight
    newest = max(to_ns(m.header.stamp) for m in cmds)
    t_sim = c.now_ns
    spin_until(rclpy_node, lambda: False, 1.0)
    assert max(to_ns(m.header.stamp) for m in cmds) == newest and c.now_ns == t_sim
    cmds.clear()
    holder.publish(String(data=""))  # free again: the controller holds where the arm is
    c.wait(lambda: len(cmds) > 10, 10, "commands again")
    assert all(m.header.frame_id == ours for m in cmds)
    c.now_ns  # noqa: B018 - refreshes c.latest
    q_now = np.array(c.latest[-1].position)
    r3 = c.result(c.send(trajectory_msg(planned(q_now, q_now + 0.1, duration=0.5)))).result
    assert r3.error_code == r3.SUCCESSFUL, r3.error_string
