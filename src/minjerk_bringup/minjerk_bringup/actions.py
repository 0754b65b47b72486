"""Clients of the suite's service and action, written once: one request, one wait.

* :func:`call_once` sends one service request and waits for its response up to the
  timeout; it never sends it again (a PlanMotion with ``execute`` is not idempotent).
  :func:`await_service` first waits for the server and proves the response path
  with an idempotent probe (an empty PlanMotion, refused at once): DDS can lose the
  response to a client whose reader the server has not matched yet, and only a
  probe that is safe to repeat may be repeated.
* :class:`GoalRun` sends one ExecuteTrajectory goal and follows it by its goal id:
  accepted by the controller (first feedback, protocol 1 of CONTRACTS.md), progress
  from feedback, the result's error code and the motion's statistics.
* :func:`server_watch` and :func:`feedback_watch` make a waiting client give up
  (NoAnswer: exit status 3) soon after the server goes away: it has left the graph
  for :data:`SERVER_GONE_GRACE` s, or a goal that started sent no feedback for
  :data:`FEEDBACK_SILENCE` s of wall time (the controller sends feedback every 50 ms
  of sim time while a goal runs; a sim or controller that died sends none).

Both take ``spin(timeout)``, one turn of whatever executor the caller spins, so the
CLI (a plain node) and ``reproduce`` (an EventsExecutor) share them.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from minjerk_common import names

#: exit status of a run whose goal ended with this ExecuteTrajectory error code
EXIT_SUCCESS, EXIT_FAILED, EXIT_NO_ANSWER = 0, 1, 3
#: exit status after Ctrl-C (128 + SIGINT, as a shell reports it)
EXIT_INTERRUPTED = 130
#: s a server must stay absent from the graph before a waiting client gives up on it
SERVER_GONE_GRACE = 1.0
#: s of wall time without feedback from a running goal before a waiting client gives up on it:
#: 100 feedback periods of the controller's default 20 Hz (sim time) at real-time speed
FEEDBACK_SILENCE = 5.0
ERROR_CODES = ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP", "PATH_TOLERANCE_VIOLATED",
               "GOAL_TOLERANCE_VIOLATED", "PREEMPTED", "CANCELED", "ABORTED_STATE_TIMEOUT", "ABORTED_STATE_JUMP",
               "ABORTED_BAD_STATE", "ABORTED_LOST_ARM")


def service_qos(depth: int = 100):
    """The QoS of our service clients. A client's response reader also receives the
    responses the server sends to the other clients (it drops them itself); with rclpy's
    default depth of 10, eight busy clients can push ours out of its history before it is
    taken: a lost response (measured in bench/bench_service.py)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)


def service_client(node, srv_type, name: str):
    return node.create_client(srv_type, name, qos_profile=service_qos())


class NoAnswer(TimeoutError):
    """The server did not appear, or did not answer within the timeout."""


def error_code_name(code: int) -> str:
    from minjerk_interfaces.action import ExecuteTrajectory

    for n in ERROR_CODES:
        if getattr(ExecuteTrajectory.Result, n) == code:
            return n
    return f"error code {code}"


def goal_id_hex(uuid_msg) -> str:
    return bytes(uuid_msg.uuid).hex()


def spin_until(spin: Callable[[float], None], done: Callable[[], bool], timeout: float,
               what: str, alive: Callable[[], None] | None = None) -> None:
    """Turn ``spin`` until ``done()``; NoAnswer naming ``what`` after ``timeout`` s.
    ``alive()`` may raise to stop early (e.g. a node of the bringup died)."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise NoAnswer(f"{what}: no answer within {timeout:g} s")
        if alive is not None:
            alive()
        spin(min(0.05, max(0.0, deadline - time.monotonic())))


def call_once(spin, client, request, timeout: float, alive=None):
    """One request, one wait up to ``timeout``; the response, or NoAnswer."""
    fut = client.call_async(request)
    try:
        spin_until(spin, fut.done, timeout, client.srv_name, alive)
    except NoAnswer:
        client.remove_pending_request(fut)
        raise
    return fut.result()


def call_idempotent(spin, client, request, timeout: float, alive=None):
    """The response to an idempotent ``request``, asked again while unanswered (waits of
    1, 2, 4 ... s up to ``timeout`` in all): a response sent before the server matched this
    client's reader is lost (the DDS discovery race), and asking again does no harm."""
    deadline = time.monotonic() + timeout
    wait = 1.0
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise NoAnswer(f"{client.srv_name}: no answer within {timeout:g} s")
        try:
            return call_once(spin, client, request, min(wait, left), alive)
        except NoAnswer:
            wait *= 2


def await_service(spin, client, timeout: float, probe=None, alive=None) -> None:
    """Until ``client``'s server is there and has answered an idempotent ``probe``
    (repeated while unanswered: it does no work)."""
    deadline = time.monotonic() + timeout
    spin_until(spin, client.service_is_ready, timeout,
               f"{client.srv_name}: no server (is it running?)", alive)
    if probe is None:
        return
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise NoAnswer(f"{client.srv_name}: the server is there but answers nothing within {timeout:g} s")
        try:
            call_once(spin, client, probe, min(1.0, left), alive)
            return
        except NoAnswer:
            continue


def plan_probe():
    """A PlanMotion request the planner refuses at once without planning."""
    from minjerk_interfaces.srv import PlanMotion

    return PlanMotion.Request(start_joints=[0.0] * 6)


@dataclass
class GoalRun:
    """One ExecuteTrajectory goal, followed from send to result."""

    goal_id: str = ""
    accepted_by_server: bool | None = None
    #: the controller's first feedback came (protocol 1: it passed validation)
    started: bool = False
    feedback: object | None = None
    feedback_count: int = 0
    #: time.monotonic() of the latest feedback
    last_feedback: float = 0.0
    result: object | None = None
    _handle: object | None = field(default=None, repr=False)

    @property
    def done(self) -> bool:
        return self.result is not None or self.accepted_by_server is False

    @property
    def error_code(self) -> int | None:
        return None if self.result is None else int(self.result.error_code)

    def describe(self) -> str:
        if self.accepted_by_server is False:
            return f"goal {self.goal_id} rejected by the action server"
        if self.result is None:
            return f"goal {self.goal_id} still running"
        r = self.result
        return (f"goal {self.goal_id} {error_code_name(r.error_code)}"
                + (f": {r.error_string}" if r.error_string else ""))


def send_goal(action_client, goal, spin, timeout: float, alive=None,
              on_feedback: Callable[[object], None] | None = None) -> GoalRun:
    """Send ``goal`` once and wait for the server's goal response (up to ``timeout``)."""
    run = GoalRun()
    spin_until(spin, action_client.server_is_ready, timeout,
               f"{names.EXECUTE_TRAJECTORY}: no action server (is the controller running?)", alive)

    def feedback(msg):
        run.started = True
        run.last_feedback = time.monotonic()
        run.feedback = msg.feedback
        run.feedback_count += 1
        if not run.goal_id:
            run.goal_id = goal_id_hex(msg.goal_id)
        if on_feedback is not None:
            on_feedback(msg.feedback)

    sent = action_client.send_goal_async(goal, feedback_callback=feedback)
    try:
        spin_until(spin, sent.done, timeout, f"{names.EXECUTE_TRAJECTORY} goal response", alive)
    except NoAnswer:
        raise NoAnswer(f"{names.EXECUTE_TRAJECTORY}: the goal got no response within {timeout:g} s "
                       "(not sent again: it may be running)") from None
    handle = sent.result()
    run._handle = handle
    run.goal_id = goal_id_hex(handle.goal_id)
    run.accepted_by_server = bool(handle.accepted)
    if handle.accepted:
        handle.get_result_async().add_done_callback(lambda f: setattr(run, "result", f.result().result))
    return run


def wait_result(run: GoalRun, spin, timeout: float, alive=None) -> GoalRun:
    """Until the goal's result (or NoAnswer after ``timeout``)."""
    spin_until(spin, lambda: run.done, timeout, f"the result of goal {run.goal_id}", alive)
    return run


def cancel(run: GoalRun, spin, timeout: float = 5.0) -> None:
    """Ask the controller to cancel the goal (best effort, e.g. on Ctrl-C)."""
    if run._handle is not None and run.result is None:
        fut = run._handle.cancel_goal_async()
        try:
            spin_until(spin, fut.done, timeout, f"cancel of goal {run.goal_id}")
        except NoAnswer:
            pass


def server_watch(ready: Callable[[], bool], what: str, grace: float = SERVER_GONE_GRACE) -> Callable[[], None]:
    """An ``alive`` for :func:`spin_until`: NoAnswer once ``ready()`` (a client's
    ``service_is_ready`` / ``server_is_ready``: the server is in the graph) has been false
    for ``grace`` s after it was true once."""
    state = {"seen": False, "gone_since": None}

    def alive():
        if ready():
            state["seen"], state["gone_since"] = True, None
            return
        if not state["seen"]:
            return  # not there yet: the caller's timeout covers a server that never comes
        now = time.monotonic()
        if state["gone_since"] is None:
            state["gone_since"] = now
        elif now - state["gone_since"] >= grace:
            raise NoAnswer(f"{what}: the server left the graph (gone for {grace:g} s)")

    return alive


def feedback_watch(run: GoalRun, silence: float = FEEDBACK_SILENCE) -> Callable[[], None]:
    """An ``alive`` for :func:`wait_result`: NoAnswer once a goal that started (its first
    feedback came) has sent no feedback for ``silence`` s of wall time."""
    def alive():
        if run.started and run.result is None and time.monotonic() - run.last_feedback > silence:
            raise NoAnswer(f"goal {run.goal_id}: no feedback for {silence:g} s while it runs (the controller or "
                           "the simulator stopped?); it may have no result")

    return alive


def all_of(*checks: Callable[[], None] | None) -> Callable[[], None]:
    """One ``alive`` that runs each of ``checks`` (None ones skipped)."""
    checks = [c for c in checks if c is not None]

    def alive():
        for c in checks:
            c()

    return alive


def summary_dict(s) -> dict:
    """A MotionSummary as plain JSON values."""
    return {
        "goal_id": s.goal_id, "kind": s.kind, "outcome": s.outcome, "error_code": int(s.error_code),
        "error_string": s.error_string, "duration": float(s.duration), "samples": int(s.samples),
        "joint_names": list(s.joint_names), "max_abs_error": [float(x) for x in s.max_abs_error],
        "rms_error": [float(x) for x in s.rms_error], "peak_effort": [float(x) for x in s.peak_effort],
        "saturation_count": [int(x) for x in s.saturation_count],
    }
