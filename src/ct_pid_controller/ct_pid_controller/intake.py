"""``ct_pid_controller_intake``: the controller's front door, in a process of its own.

It serves the controller's public goal endpoints with their public names and types, so that
clients are unchanged:

* the action ``/ct_pid_controller/execute_trajectory`` (ExecuteTrajectory): every goal is
  accepted (a ROS 2 rejection carries no reason); the goal's cheap bounds are checked here,
  before anything is made from it (at most :data:`.feasibility.MAX_POINTS` points, at most
  64 joint names of at most 64 characters, a ``kind`` of at most 256), its trajectory is
  converted to flat rows and the message's points are dropped; the rows go to the controller
  in bounded pieces (:mod:`.pieces`, ``/ct_pid_controller/_goal_chunk``), which checks and runs
  the goal as before. Its feedback and result come back on ``/ct_pid_controller/_goal_event``,
  cancel goes to ``/ct_pid_controller/_goal_cancel``;
* the action ``/ct_pid_controller/follow_joint_trajectory`` (control_msgs'
  FollowJointTrajectory, for joint_trajectory_controller clients): the same path, a goal
  without a kind; :mod:`.jtc` maps its edges (multi-DOF refusals, feedback, result codes);
* the topic ``/ct_pid_controller/joint_trajectory`` (fire-and-forget, outcome on
  ``~/motion_summary``), relayed the same way.

Why a process: rclpy converts a message in one C call that holds the interpreter (a
250,000-point JointTrajectory: 5-6 s on the 2-core machine; threads do not help, the GIL is
not handed over inside it), so whatever process takes a huge goal stands still meanwhile.
Here that is this one, never the lockstep loop's: the controller only ever takes pieces of
at most 131,072 doubles (~1 MB). The goal state machine, the checks and the one-commander
rule stay in the controller. ``ct_pid_controller`` starts this process itself (parameter
``front_door_process``) and it dies with it.
"""
from __future__ import annotations

import os
from array import array
import sys
import uuid

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from unique_identifier_msgs.msg import UUID

from minjerk_common import names as N
from minjerk_common.quoting import quote
from minjerk_common.memory import payloads_freed_once_taken, release_freed
from minjerk_common.params import Param, ParameterSet
from minjerk_common.spin import run
from minjerk_common.stamps import durations_to_seconds, to_seconds
from minjerk_interfaces.action import ExecuteTrajectory
from minjerk_interfaces.msg import GoalEvent
from minjerk_interfaces.srv import GoalChunk

from . import feasibility as codes
from . import jtc
from .feasibility import GoalRefused, check_point_count
from .pieces import MAX_JOINTS, MAX_KIND, MAX_NAME, MAX_REFUSAL, piece_count, split

NODE_NAME = N.CONTROLLER_INTAKE_NODE
#: points above which a request is large enough to give its freed memory back at once
TRIM_POINTS = 10_000

SCHEMA = (
    Param("trajectory_topic", N.CONTROLLER_TRAJECTORY, "Fire-and-forget trajectory input served here for "
          "the controller (ct_pid_controller's own trajectory_topic: it passes it on).", read_only=True),
    Param("piece_timeout", 10.0, "Wall time the controller may take to answer one piece of a goal before the "
          "goal ends with the reason (the controller is gone or stuck).", unit="s", range=(0.0, 3600.0),
          exclusive_min=True, read_only=True),
)

EVENT_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def check_names(label: str, names) -> list[str]:
    """The joint names of a goal within GoalChunk's bounds, or GoalRefused(INVALID_JOINTS)."""
    if len(names) > MAX_JOINTS:
        raise GoalRefused(codes.INVALID_JOINTS, f"{label} has {len(names)} joint names; the controller drives "
                                                f"at most {MAX_JOINTS} joints")
    out = [str(x) for x in names]
    for x in out:
        if len(x) > MAX_NAME:
            raise GoalRefused(codes.INVALID_JOINTS, f"{label} has a joint name {quote(x)}; no joint name "
                                                    f"is longer than {MAX_NAME} characters")
    return out


#: points converted per block while the message's points are let go
BLOCK = 8192


def goal_table(msg: JointTrajectory) -> tuple[np.ndarray, bool, bool]:
    """The rows of a message's trajectory (:mod:`.pieces`: time_from_start, positions,
    [velocities], [accelerations] per point) and whether it carries velocities and
    accelerations; GoalRefused(INVALID_GOAL) when its points are ragged or do not carry one
    value per joint name. Consumes the message's points block by block, so that the message
    and its table are never both whole in memory (a 199,999-point message is ~200 MB of
    Python objects, its table 30 MB)."""
    pts = msg.points
    K, m = len(pts), len(msg.joint_names)
    fields = []
    for f in ("positions", "velocities", "accelerations"):
        lens = {len(getattr(p, f)) for p in pts}
        if f != "positions" and lens <= {0}:
            continue
        if len(lens) > 1:
            raise GoalRefused(codes.INVALID_GOAL, f"the points carry different numbers of {f} "
                                                  f"(from {min(lens)} to {max(lens)}); each needs one per joint name")
        if pts and lens != {m}:
            raise GoalRefused(codes.INVALID_GOAL, f"{f} must have one value per joint name at every point "
                                                  f"({m} names), got {lens.pop()}")
        fields.append(f)
    table = np.empty((K, 1 + m * len(fields)))
    done = 0
    while pts:
        block = pts[:BLOCK]
        k = len(block)
        table[done:done + k, 0] = durations_to_seconds(p.time_from_start for p in block)
        for i, f in enumerate(fields):
            buf = array("d")
            for p in block:
                buf.extend(getattr(p, f))  # array('d') from rclpy: a memcpy each
            table[done:done + k, 1 + i * m:1 + (i + 1) * m] = np.frombuffer(buf, dtype=float).reshape(k, m)
        del pts[:k], block
        done += k
    return table, "velocities" in fields, "accelerations" in fields


def _tolerances(label, rows_):
    names = check_names(label, [t.name for t in rows_])
    return names, [float(x) for t in rows_ for x in (t.position, t.velocity)]


def _requests(head, parts):
    """The GoalChunk requests of a goal's pieces, each made when it is sent (one piece's copy
    at a time)."""
    for i, data in enumerate(parts):
        r = head if i == 0 else GoalChunk.Request(goal_id=head.goal_id, from_action=head.from_action, index=i,
                                                  count=head.count)
        r.data = array("d", data.tobytes())  # the generated setter takes array('d') as it is
        yield r
        parts[i] = None


def goal_pieces(gid: bytes, from_action: bool, traj: JointTrajectory, kind: str, path=(), goal=(),
                goal_time=0.0):
    """The GoalChunk requests of a goal (made one by one as they are sent), or GoalRefused.
    Empties ``traj.points`` either way: the message's points are not needed any more."""
    head = GoalChunk.Request()
    head.goal_id = list(gid)
    head.from_action = from_action
    head.index, head.count = 0, 1
    try:
        if len(kind) > MAX_KIND:
            raise GoalRefused(codes.INVALID_GOAL, f"kind {quote(kind)} is too long; a "
                                                  f"kind is a label of at most {MAX_KIND}")
        head.kind = kind
        check_point_count(len(traj.points))  # before anything is made from the points
        head.joint_names = check_names("the trajectory", traj.joint_names)
        head.path_tolerance_names, head.path_tolerance = _tolerances("path_tolerance", path)
        head.goal_tolerance_names, head.goal_tolerance = _tolerances("goal_tolerance", goal)
        head.goal_time_tolerance = float(goal_time)
        head.stamp = traj.header.stamp
        table, head.has_velocities, head.has_accelerations = goal_table(traj)
    finally:
        traj.points = []
    head.points = len(table)
    head.count = piece_count(len(table), table.shape[1])
    return _requests(head, split(table))


class ControllerIntakeNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.params = p = ParameterSet(self, SCHEMA)
        # reentrant: while one goal's coroutine waits (pieces, its result), everything else runs
        self.group = g = ReentrantCallbackGroup()
        self.chunk_cli = self.create_client(GoalChunk, N.GOAL_CHUNK, callback_group=g)
        self.cancel_pub = self.create_publisher(UUID, N.GOAL_CANCEL, EVENT_QOS)
        self.create_subscription(GoalEvent, N.GOAL_EVENT, self.on_event, EVENT_QOS, callback_group=g)
        self.goals: dict[str, list] = {}  # goal id (hex) -> [goal handle, Future of the summary]
        self.jtc_goals: set[str] = set()  # the goals of those that came as FollowJointTrajectory
        self.action = self.jtc_action = None
        self._sending = False
        self._turns: list[Future] = []
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._ready = self.create_timer(0.05, self._serve_when_ready, clock=self._steady)
        self.get_logger().info(f"front door of {N.CONTROLLER_NODE}: serves {N.EXECUTE_TRAJECTORY} and "
                               f"{p.trajectory_topic} once {N.GOAL_CHUNK} answers")

    def _serve_when_ready(self) -> None:
        # The public endpoints appear only once the controller can take goals: a client that
        # waits for the action server finds the whole path there.
        if not self.chunk_cli.service_is_ready():
            return
        self.destroy_timer(self._ready)
        self.action = ActionServer(self, ExecuteTrajectory, N.EXECUTE_TRAJECTORY, execute_callback=self._execute,
                                   goal_callback=lambda _goal: GoalResponse.ACCEPT,
                                   cancel_callback=self._on_cancel, callback_group=self.group,
                                   # a client that falls behind a fast lockstep sim still gets every one
                                   feedback_pub_qos_profile=QoSProfile(depth=100))
        self.jtc_action = ActionServer(self, jtc.ACTION, N.FOLLOW_JOINT_TRAJECTORY, execute_callback=self._execute_jtc,
                                       goal_callback=lambda _goal: GoalResponse.ACCEPT,
                                       cancel_callback=self._on_cancel, callback_group=self.group,
                                       feedback_pub_qos_profile=QoSProfile(depth=100))
        self.create_subscription(JointTrajectory, self.params.trajectory_topic, self.on_trajectory, 10,
                                 callback_group=self.group)
        self.get_logger().info(f"serving {N.EXECUTE_TRAJECTORY}, {N.FOLLOW_JOINT_TRAJECTORY} and "
                               f"{self.params.trajectory_topic}")

    # ------------------------------------------------------------- converting
    @staticmethod
    def _refusal(gid: bytes, from_action: bool, kind: str, code: int, reason: str):
        r = GoalChunk.Request(from_action=from_action, index=0, count=1, refusal_code=int(code),
                              refusal=reason[:MAX_REFUSAL], kind=kind[:MAX_KIND])
        r.goal_id = list(gid)
        return [r]

    def _pieces(self, gid: bytes, from_action: bool, traj: JointTrajectory, kind: str, path=(), goal=(),
                goal_time=0.0) -> list:
        """The GoalChunk requests of a goal: its pieces, or one piece carrying its refusal."""
        try:
            return goal_pieces(gid, from_action, traj, kind, path, goal, goal_time)
        except GoalRefused as e:
            return self._refusal(gid, from_action, kind, e.code, e.reason)

    async def _relay(self, pieces, canceled=lambda: False) -> str:
        """Send the pieces one by one, each after the answer to the one before (at most one is
        ever waiting in the controller's queue); '' once all are taken, else why not."""
        while self._sending:  # one goal's pieces at a time: the controller assembles one goal
            turn = Future()
            self._turns.append(turn)
            await turn
        self._sending = True
        try:
            return await self._send(pieces, canceled)
        finally:
            self._sending = False
            if self._turns:
                self._turns.pop(0).set_result(None)

    async def _send(self, pieces, canceled) -> str:
        timeout = self.params.piece_timeout
        for r in pieces:
            if r.index == 0 and canceled():  # canceled while it waited for its turn: it never starts
                r = self._refusal(bytes(r.goal_id), r.from_action, r.kind, codes.CANCELED,
                                  "canceled before it started")[0]
            fut = self.chunk_cli.call_async(r)
            timer = self.create_timer(timeout, fut.cancel, clock=self._steady, callback_group=self.group)
            try:
                answer = await fut
            finally:
                self.destroy_timer(timer)
            if answer is None:
                self.chunk_cli.remove_pending_request(fut)
                return (f"{N.CONTROLLER_NODE} did not answer piece {r.index + 1} of {r.count} of the goal within "
                        f"{timeout:g} s (is it running?)")
            if not answer.ok or r.refusal_code:
                return ""  # refused: the controller ends the goal with its reason
        return ""

    # ------------------------------------------------------------------ goals
    async def _follow(self, gh, kind: str, refused: GoalRefused | None = None):
        """Run an action goal (either action: the same fields) through the controller:
        (our result code, the reason, the motion's summary or None when it never got there)."""
        gid = bytes(gh.goal_id.uuid)
        fut = Future()
        self.goals[gid.hex()] = [gh, fut]
        g = gh.request
        big = len(g.trajectory.points) > TRIM_POINTS
        try:
            if refused is not None:
                raise refused
            pieces = self._pieces(gid, True, g.trajectory, kind,
                                  [t for t in g.path_tolerance], [t for t in g.goal_tolerance],
                                  to_seconds(g.goal_time_tolerance))
        except GoalRefused as e:
            pieces = self._refusal(gid, True, kind, e.code, e.reason)
        except Exception as e:  # noqa: BLE001 - a refusal with the reason, never a lost goal
            pieces = self._refusal(gid, True, "", codes.INVALID_GOAL, f"cannot read the goal: {type(e).__name__}: {e}")
        # Nothing of the message is needed any more; the goal handle keeps the request for the
        # goal's whole life: let it go now.
        g.trajectory = JointTrajectory()
        g.path_tolerance, g.goal_tolerance = [], []
        if big:
            release_freed()
        why = await self._relay(pieces, lambda: gh.is_cancel_requested)
        del pieces
        if gh.is_cancel_requested:  # again: the first cancel may have reached the controller before the goal
            self.cancel_pub.publish(UUID(uuid=list(gid)))
        if big:
            release_freed(collect=True)
        if why:
            self.goals.pop(gid.hex(), None)
            return codes.INVALID_GOAL, why, None
        summary = await fut
        if summary is None:  # shutting down
            return codes.INVALID_GOAL, f"{NODE_NAME} stopped before the goal ended", None
        return int(summary.error_code), summary.error_string, summary

    async def _execute(self, gh):
        code, reason, summary = await self._follow(gh, gh.request.kind)
        if code == codes.SUCCESSFUL:
            gh.succeed()
        elif code == codes.CANCELED and gh.is_cancel_requested:
            gh.canceled()
        else:
            gh.abort()
        result = ExecuteTrajectory.Result(error_code=code, error_string=reason)
        if summary is not None:
            result.summary = summary
        return result

    async def _execute_jtc(self, gh):
        gid = bytes(gh.goal_id.uuid).hex()
        self.jtc_goals.add(gid)
        g = gh.request
        refused = jtc.refusal(g)
        # the parts of the message ours has no use for, let go as the trajectory is (_follow)
        g.multi_dof_trajectory = MultiDOFJointTrajectory()
        g.component_path_tolerance, g.component_goal_tolerance = [], []
        try:
            code, reason, summary = await self._follow(gh, "", refused)
        finally:
            self.jtc_goals.discard(gid)
        return jtc.finish(gh, code, reason, summary is not None and summary.samples > 0)

    def on_trajectory(self, msg: JointTrajectory) -> None:
        big = len(msg.points) > TRIM_POINTS
        pieces = self._pieces(uuid.uuid4().bytes, False, msg, "")
        self.executor.create_task(self._relay(pieces))
        del pieces
        if big:
            release_freed()

    def _on_cancel(self, gh):
        gid = bytes(gh.goal_id.uuid)
        if gid.hex() not in self.goals:
            return CancelResponse.REJECT
        self.cancel_pub.publish(UUID(uuid=list(gid)))
        return CancelResponse.ACCEPT

    def on_event(self, ev: GoalEvent) -> None:
        gid = bytes(ev.goal_id).hex()
        entry = self.goals.get(gid)
        if entry is None:
            return
        gh, fut = entry
        if ev.finished:
            self.goals.pop(gid, None)
            if not fut.done():
                fut.set_result(ev.summary)
            return
        if gid in self.jtc_goals:
            fb = jtc.feedback(ev.header, ev.joint_names, ev.desired, ev.actual, ev.error)
        else:
            fb = ExecuteTrajectory.Feedback(header=ev.header, joint_names=ev.joint_names,
                                            trajectory_time=ev.trajectory_time, desired=ev.desired, actual=ev.actual,
                                            error=ev.error)
        try:
            gh.publish_feedback(fb)
        except Exception:  # noqa: BLE001 - the goal just ended on the client's side
            pass

    def close(self) -> None:
        for gh, fut in list(self.goals.values()):
            if not fut.done():
                fut.cancel()


def main(args=None) -> None:
    # Bulk work, off the CPU the lockstep loop needs on a busy machine (converting a huge goal
    # takes seconds of a core).
    os.nice(10)
    payloads_freed_once_taken()  # a huge request leaves no payload behind
    # the SingleThreadedExecutor: goals are coroutines that await the controller's answers
    sys.exit(run(ControllerIntakeNode, NODE_NAME, args, executor="single"))


if __name__ == "__main__":
    main()
