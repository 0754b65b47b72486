"""FollowJointTrajectory's edges (jtc.py): our result codes as JTC reports them, and what
a JTC goal may carry that this controller refuses. The messages are the generated
control_msgs ones (no rclpy context needed)."""
import pytest
from control_msgs.action import FollowJointTrajectory
from control_msgs.msg import JointComponentTolerance
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ct_pid_controller import feasibility as codes
from ct_pid_controller import jtc

R = FollowJointTrajectory.Result


def test_the_jtc_codes_are_ours_by_number():
    assert (R.SUCCESSFUL, R.INVALID_GOAL, R.INVALID_JOINTS, R.OLD_HEADER_TIMESTAMP, R.PATH_TOLERANCE_VIOLATED,
            R.GOAL_TOLERANCE_VIOLATED) == (codes.SUCCESSFUL, codes.INVALID_GOAL, codes.INVALID_JOINTS,
                                           codes.OLD_HEADER_TIMESTAMP, codes.PATH_TOLERANCE_VIOLATED,
                                           codes.GOAL_TOLERANCE_VIOLATED)
    assert jtc.JTC_CODES == {0, -1, -2, -3, -4, -5}


@pytest.mark.parametrize("code, ran, cancel, want", [
    (codes.SUCCESSFUL, True, False, ("succeed", R.SUCCESSFUL)),
    (codes.INVALID_GOAL, False, False, ("abort", R.INVALID_GOAL)),
    (codes.INVALID_JOINTS, False, False, ("abort", R.INVALID_JOINTS)),
    (codes.OLD_HEADER_TIMESTAMP, False, False, ("abort", R.OLD_HEADER_TIMESTAMP)),
    (codes.PATH_TOLERANCE_VIOLATED, True, False, ("abort", R.PATH_TOLERANCE_VIOLATED)),
    (codes.GOAL_TOLERANCE_VIOLATED, True, False, ("abort", R.GOAL_TOLERANCE_VIOLATED)),
    # JTC aborts a preempted goal with INVALID_GOAL
    (codes.PREEMPTED, True, False, ("abort", R.INVALID_GOAL)),
    (codes.PREEMPTED, False, False, ("abort", R.INVALID_GOAL)),
    # JTC's canceled result is an empty one (code 0); a CANCELED nobody asked for is an abort
    (codes.CANCELED, True, True, ("canceled", R.SUCCESSFUL)),
    (codes.CANCELED, False, True, ("canceled", R.SUCCESSFUL)),
    (codes.CANCELED, False, False, ("abort", R.INVALID_GOAL)),
    # ours: the arm left its path once it ran; before, the goal could not start
    (codes.ABORTED_STATE_TIMEOUT, True, False, ("abort", R.PATH_TOLERANCE_VIOLATED)),
    (codes.ABORTED_STATE_JUMP, True, True, ("abort", R.PATH_TOLERANCE_VIOLATED)),
    (codes.ABORTED_BAD_STATE, True, False, ("abort", R.PATH_TOLERANCE_VIOLATED)),
    (codes.ABORTED_LOST_ARM, True, False, ("abort", R.PATH_TOLERANCE_VIOLATED)),
    (codes.ABORTED_LOST_ARM, False, False, ("abort", R.INVALID_GOAL)),
])
def test_our_codes_fold_into_jtcs_with_our_reason(code, ran, cancel, want):
    o = jtc.outcome(code, "why", ran, cancel)
    assert (o.status, o.error_code) == want and o.error_string == "why"


def test_multi_dof_goals_and_component_tolerances_are_refused_with_the_reason():
    g = FollowJointTrajectory.Goal()
    assert jtc.refusal(g) is None
    g.multi_dof_trajectory = MultiDOFJointTrajectory(points=[MultiDOFJointTrajectoryPoint()])
    e = jtc.refusal(g)
    assert e.code == codes.INVALID_JOINTS and "no planar or floating joint" in e.reason
    g = FollowJointTrajectory.Goal(component_goal_tolerance=[JointComponentTolerance(joint_name="base")])
    e = jtc.refusal(g)
    assert e.code == codes.INVALID_JOINTS and "component_goal_tolerance names ['base']" in e.reason


def test_feedback_has_jtcs_fields_and_empty_multi_dof_ones():
    ours = FollowJointTrajectory.Feedback()
    ours.joint_names = ["a"]
    ours.desired.positions = [1.0]
    fb = jtc.feedback(ours.header, ours.joint_names, ours.desired, ours.actual, ours.error)
    assert isinstance(fb, FollowJointTrajectory.Feedback)
    assert fb.joint_names == ["a"] and list(fb.desired.positions) == [1.0]
    assert fb.multi_dof_joint_names == [] and fb.multi_dof_desired.transforms == []
