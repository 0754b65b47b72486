"""control_msgs/action/FollowJointTrajectory on the controller's own goal path.

A joint_trajectory_controller client (MoveIt's simple controller manager,
rqt_joint_trajectory_controller, a script) drives the arm unchanged through
``/ct_pid_controller/follow_joint_trajectory``. The action is served beside
ExecuteTrajectory by the same host (the same checks, the same goal state machine, the same
one commander): a FollowJointTrajectory goal is an ExecuteTrajectory goal without a
``kind``; what differs is only at the edges, and is mapped here:

* the goal: ``trajectory``, ``path_tolerance``, ``goal_tolerance`` (JointTolerance: name,
  position, velocity as ours; ``acceleration`` is not checked, the arm's acceleration is not
  measured, as JTC skips it without an acceleration state), ``goal_time_tolerance``; a goal
  with multi-DOF joints or component tolerances is refused (INVALID_JOINTS: this controller
  has no planar or floating joint; JTC ignores them);
* the feedback: header, joint_names, desired, actual, error; the multi_dof fields empty;
* the result: our codes fold into JTC's (:func:`outcome`), our reason in ``error_string``.
"""
from __future__ import annotations

from typing import NamedTuple

from control_msgs.action import FollowJointTrajectory

from minjerk_common.quoting import quote_items

from . import feasibility as codes
from .feasibility import GoalRefused

ACTION = FollowJointTrajectory
R = FollowJointTrajectory.Result

#: the codes JTC has; ours mirror their numbers (test_jtc.py checks it), the others fold (:func:`outcome`)
JTC_CODES = frozenset((codes.SUCCESSFUL, codes.INVALID_GOAL, codes.INVALID_JOINTS, codes.OLD_HEADER_TIMESTAMP,
                       codes.PATH_TOLERANCE_VIOLATED, codes.GOAL_TOLERANCE_VIOLATED))


class Outcome(NamedTuple):
    """How a goal ends on the FollowJointTrajectory side: the goal status ("succeed",
    "canceled", "abort"), JTC's error code and the reason."""

    status: str
    error_code: int
    error_string: str


def outcome(code: int, reason: str, ran: bool, cancel_requested: bool) -> Outcome:
    """Our result ``code`` (:mod:`.feasibility`) as JTC reports it.

    * SUCCESSFUL, the refusals and the tolerance violations: the same code (JTC rejects a
      goal it refuses, without a reason; here it is accepted and aborted with the reason);
    * PREEMPTED: aborted, INVALID_GOAL (JTC: "Current goal preempted by new incoming action");
    * CANCELED after the client's cancel: canceled, error_code SUCCESSFUL (0; JTC's canceled
      result is an empty one); otherwise (it was to follow a goal that was canceled, or the
      front door refused it) aborted, INVALID_GOAL;
    * the aborts of ours (states timed out, jumped, bad, the arm lost to another commander):
      aborted, PATH_TOLERANCE_VIOLATED once the goal ran (the arm left the path it was
      following), INVALID_GOAL when it never started (``ran``: it had ticks).
    """
    code = int(code)
    if code == codes.SUCCESSFUL:
        return Outcome("succeed", R.SUCCESSFUL, reason)
    if code in JTC_CODES:
        return Outcome("abort", code, reason)
    if code == codes.CANCELED and cancel_requested:
        return Outcome("canceled", R.SUCCESSFUL, reason)
    if code in (codes.PREEMPTED, codes.CANCELED):
        return Outcome("abort", R.INVALID_GOAL, reason)
    return Outcome("abort", R.PATH_TOLERANCE_VIOLATED if ran else R.INVALID_GOAL, reason)


def finish(gh, code: int, reason: str, ran: bool) -> FollowJointTrajectory.Result:
    """End the goal handle as :func:`outcome` says; its Result."""
    o = outcome(code, reason, ran, gh.is_cancel_requested)
    getattr(gh, o.status)()
    return R(error_code=o.error_code, error_string=o.error_string)


def refusal(goal) -> GoalRefused | None:
    """What a FollowJointTrajectory goal carries that this controller cannot follow, before
    its trajectory is looked at (None: nothing)."""
    md = goal.multi_dof_trajectory
    if md.joint_names or md.points:
        return GoalRefused(codes.INVALID_JOINTS, f"multi_dof_trajectory names {quote_items(md.joint_names)} with "
                                                 f"{len(md.points)} points; this controller has no planar or floating "
                                                 "joint (leave it empty)")
    for label in ("component_path_tolerance", "component_goal_tolerance"):
        rows = getattr(goal, label)
        if rows:
            return GoalRefused(codes.INVALID_JOINTS, f"{label} names {quote_items(t.joint_name for t in rows)}; component "
                                                     "tolerances are for multi-DOF joints, which this controller has "
                                                     "none of (leave it empty)")
    return None


def feedback(header, joint_names, desired, actual, error) -> FollowJointTrajectory.Feedback:
    """JTC's feedback from ours (the multi_dof fields stay empty)."""
    return FollowJointTrajectory.Feedback(header=header, joint_names=joint_names, desired=desired, actual=actual,
                                          error=error)
