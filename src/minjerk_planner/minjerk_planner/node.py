"""The ``minjerk_planner`` node: a thin ROS shell over :mod:`minjerk_planner.planning`.

Service ``/minjerk_planner/plan_motion`` (minjerk_interfaces/srv/PlanMotion) plans a
motion from the request's start joints, or the latest ``/joint_states``. With
``execute`` the plan is sent as an ExecuteTrajectory goal to the controller
(``/ct_pid_controller/execute_trajectory``, the kind in the goal) and the answer comes
once the controller accepted it (its first feedback: success + goal_id) or refused it
(a result before any feedback: success = false + the controller's error_string), or
after ``execute_timeout`` (success = false, the reason). ``omit_trajectory`` leaves the
trajectory out of the response. Bad requests get ``success = false`` and a message;
the node keeps serving. The request's start velocities/accelerations, vias, timing and
cost weights go to planning.plan as they are; the response reports via_times, the jerk
and effort limits, peak_effort (dynamic timing, Section 5 kinds) and binding_limit.

Execute without start joints, when the controller serves ``/ct_pid_controller/desired_state``:
the plan starts from the controller's own desired state, so position, velocity and
acceleration are continuous where the new goal takes over. Holding: from the hold
position at rest (stamp 0, the first tick after acceptance). While a goal runs: from its
desired (q, q', q'') ``replan_lead`` s of sim time after the latest tick, and the new
trajectory is stamped there (``start_stamp``), so the controller splices it in at that
tick; planning and sending must fit in the lead, or the controller refuses the old stamp.
Without the service the start is the latest ``/joint_states`` at rest, as before.

Service ``/minjerk_planner/time_parameterize`` (TimeParameterize) times a geometric
waypoint path (a JointTrajectory of positions only, mapped by joint name; at most
``max_waypoints``, so the cost of one request is bounded) with planning.plan_waypoints,
in the planning pool.

One node, ``/minjerk_planner``, on an executor of its own: the parameters, both services,
the ExecuteTrajectory and DesiredState clients and the on-demand ``/joint_states`` reader are
all on it (``ros2 node info /minjerk_planner`` shows them), and no other node is made.

* It spins itself (``spins_itself``): a SingleThreadedExecutor in a thread of its own,
  whoever runs it (``minjerk_common.spin.run`` alone, or ``./minjerk bringup
  --single-process`` beside the simulator and controller, which then leaves it off its
  EventsExecutor). The service callbacks are coroutines in a reentrant group, so a request
  waits for planning (done in a small thread pool) and for the controller's answer
  without blocking anything: rclpy's EventsExecutor cannot defer a service response, and
  a callback that blocked the single-process bringup's executor would deadlock it, the
  controller's action server waiting on that same executor. Requests of several clients
  proceed concurrently; a long plan occupies one pool thread, not the service. Parameter
  changes are applied on the same thread, between two steps of a request.
* ``/joint_states`` is a depth-1 raw subscription in a callback group no executor runs
  (``Untaken``): DDS keeps the newest sample; it is taken and deserialised only when a
  request has no start joints, so a 1 kHz state stream costs no Python work; and it
  exists only while such requests come (see JointStateReader).
"""
from __future__ import annotations

import array
import concurrent.futures
import threading
import time
import traceback
import warnings

import numpy as np
import rclpy
from rclpy.action import ActionClient
from rclpy.callback_groups import CallbackGroup, ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import JointState
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from minjerk_common import names
from minjerk_common.joints import JointMismatch, vector_by_name
from minjerk_common.memory import payloads_freed_once_taken, release_freed
from minjerk_common.params import Param, ParameterError, ParameterSet
from minjerk_common.quoting import quote
from minjerk_common.spin import run
from minjerk_common.stamps import seconds_to_ns, set_ns, split_ns, to_ns
from minjerk_interfaces.action import ExecuteTrajectory
from minjerk_interfaces.srv import DesiredState, PlanMotion, TimeParameterize
from puma_description.robot import RobotFileError, load_robot

from .planning import (JOINT_KINDS, KINDS, MAX_VIAS, MotionRequest, PlanningError, goal_pose_of, plan, plan_waypoints,
                       prebuild_section5)
from .profiles import MIN_ENERGY


SCHEMA = (
    Param("robot", "puma560", "The robot: a name in config/robots (puma560, ur5, panda, ...) or a robot file's "
          "path (URDF, chain, joint limits, actuators, IK); planning's kinematics, limits and joint names come "
          "from it.", type="string", read_only=True),
    Param("default_kind", "minmax_jerk", "Profile used when a request leaves kind empty.", choices=KINDS),
    Param("sample_period", 0.01, "Sample period of returned trajectories when a request gives 0. The "
          "controller interpolates between samples with quintic Hermite splines.", unit="s",
          range=(0.0, float("inf")), exclusive_min=True),
    Param("max_waypoints", 50, "Most waypoints a time_parameterize request may carry (its spline system and, "
          "for minmax_jerk, its LP grow with them).", range=(2, MAX_VIAS)),
    Param("replan_lead", 0.6, "With execute and no start joints while a goal runs: the new trajectory starts "
          "this much sim time after the controller's latest tick, from the controller's desired state there "
          "(planning and sending must fit in it; the lockstep sim can run faster than real time).", unit="s",
          range=(0.0, 60.0), exclusive_min=True),
    Param("execute_timeout", 10.0, "How long plan_motion with execute waits for the controller to accept "
          "or refuse the goal (and for its action server to appear).", unit="s",
          range=(0.0, 600.0), exclusive_min=True),
    Param("prebuild_section5", False, "Build the Section 5 solvers (cartesian_minmax_jerk, cartesian_min_energy, "
          "their minimum time) in a background thread at start-up, so that the first such request does not "
          "pay for them (the build time is in bench/README.md). Not set: built on first use.",
          read_only=True),
)

#: rclpy's service default keeps 10 samples, on the request reader and on the response
#: writer alike. The one response writer serves every client: a response that must be
#: repaired (reliable resend) is gone once ten newer responses to other clients pushed
#: it out of the writer's history. Deeper on both sides (clients:
#: minjerk_bringup.actions.service_qos); bench_service.py counts lost responses.
SERVICE_QOS = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
#: Planning threads: a long plan occupies one, the others keep serving.
PLAN_WORKERS = 2
#: A joint-space plan with a given duration and at most this many samples is planned
#: on the service thread itself (cheaper than the hand-over to a planning thread:
#: bench/README.md); every other request goes to the pool.
INLINE_SAMPLES = 2000
#: values in a request's arrays above which its freed memory is given back once it is answered
TRIM_VALUES = 100_000


ERROR_CODES = ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP", "PATH_TOLERANCE_VIOLATED",
               "GOAL_TOLERANCE_VIOLATED", "PREEMPTED", "CANCELED", "ABORTED_STATE_TIMEOUT", "ABORTED_STATE_JUMP",
               "ABORTED_BAD_STATE", "ABORTED_LOST_ARM")


def error_code_name(code: int) -> str:
    """The ExecuteTrajectory result constant's name for ``code`` (e.g. -1 -> INVALID_GOAL)."""
    for name in ERROR_CODES:
        if getattr(ExecuteTrajectory.Result, name) == code:
            return name
    return f"error code {code}"


# The generated message classes keep their fields in slots; their __init__ checks
# every keyword and builds a default Duration per point, which is most of the cost
# of a 181-point message. Filling the slots directly is the least per-point Python
# work the generated API leaves; used only if the slots are the ones expected.
_POINT_SLOTS = {"_positions", "_velocities", "_accelerations", "_effort", "_time_from_start", "_check_fields"}
_FAST_POINTS = (_POINT_SLOTS <= set(getattr(JointTrajectoryPoint, "__slots__", ()))
                and {"_sec", "_nanosec", "_check_fields"} <= set(getattr(Duration, "__slots__", ())))


def to_joint_trajectory(p, joint_names) -> JointTrajectory:
    """The plan as a JointTrajectory (positions, velocities, accelerations; header.stamp zero)."""
    msg = JointTrajectory()
    msg.joint_names = list(joint_names)
    sec, nsec = split_ns(seconds_to_ns(p.time))
    rows = zip(p.q.tolist(), p.qd.tolist(), p.qdd.tolist(), sec.tolist(), nsec.tolist())
    if not _FAST_POINTS:
        msg.points = [JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                                           time_from_start=Duration(sec=s, nanosec=n))
                      for q, qd, qdd, s, n in rows]
        return msg
    new_point, new_duration, doubles = JointTrajectoryPoint.__new__, Duration.__new__, array.array
    points = []
    for q, qd, qdd, s, n in rows:
        d = new_duration(Duration)
        d._check_fields, d._sec, d._nanosec = False, s, n
        pt = new_point(JointTrajectoryPoint)
        pt._check_fields = False
        pt._positions, pt._velocities, pt._accelerations = doubles("d", q), doubles("d", qd), doubles("d", qdd)
        pt._effort, pt._time_from_start = doubles("d"), d
        points.append(pt)
    msg.points = points
    return msg


class Untaken(CallbackGroup):
    """A callback group whose entities no executor runs (rclpy's executors leave out of their
    wait set what ``can_execute`` refuses): their data wait in DDS until taken by hand."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class JointStateReader:
    """The newest ``/joint_states``, read on demand (see the module docstring).

    The subscription exists only while requests need it: even untaken, a 1 kHz stream
    costs the DDS receive path a few per cent of a core, so it is created by the first
    request without start joints and dropped after ``linger`` s without one. Used from
    the node's executor thread only.
    """

    def __init__(self, node: Node, joint_names, linger: float = 30.0):
        self.joint_names = tuple(joint_names)
        self.linger = linger
        self.node = node
        self.group = Untaken()
        self.qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
        self.sub = None
        self.last_used = 0.0
        self._last: bytes | None = None

    def take(self) -> np.ndarray | None:
        """Our joints' positions from the newest message taken so far, or None."""
        self.last_used = time.monotonic()
        if self.sub is None:
            self.sub = self.node.create_subscription(JointState, names.JOINT_STATES, lambda _m: None, self.qos,
                                                     callback_group=self.group, raw=True)
        while True:  # depth 1: at most one waits; drain to be sure it is the newest
            taken = self.sub.handle.take_message(self.sub.msg_type, True)
            if taken is None:
                break
            self._last = taken[0]
        if self._last is None:
            return None
        msg = deserialize_message(self._last, JointState)
        try:
            return vector_by_name(msg.name, msg.position, self.joint_names, "/joint_states position")
        except JointMismatch as e:
            raise PlanningError(f"the latest /joint_states cannot give the start: {e}") from None

    def drop_if_unused(self):
        if self.sub is not None and time.monotonic() - self.last_used > self.linger:
            self.node.destroy_subscription(self.sub)
            self.sub, self._last = None, None

    def close(self):
        if self.sub is not None:
            self.node.destroy_subscription(self.sub)
            self.sub = None


class PlanService:
    """The planner node's services and clients, and the executor thread that spins the node."""

    def __init__(self, owner: "PlannerNode"):
        self.owner = owner
        self.node = owner
        self.log = owner.get_logger()
        self.pool = concurrent.futures.ThreadPoolExecutor(PLAN_WORKERS, thread_name_prefix="minjerk_plan")
        self.executor = SingleThreadedExecutor(context=owner.context)
        # Reentrant: while one request's coroutine waits, the executor must still run
        # other requests, the action client's responses and the timers (the default
        # mutually exclusive group would hold them all until the first one returned).
        self.group = ReentrantCallbackGroup()
        self.action = ActionClient(self.node, ExecuteTrajectory, names.EXECUTE_TRAJECTORY, callback_group=self.group)
        self.desired = self.node.create_client(DesiredState, names.DESIRED_STATE, callback_group=self.group)
        self.service = self.node.create_service(PlanMotion, names.PLAN_MOTION, self._on_plan,
                                                qos_profile=SERVICE_QOS, callback_group=self.group)
        self.service.send_response = self._send_response(self.service.send_response)
        self.tp_service = self.node.create_service(TimeParameterize, names.TIME_PARAMETERIZE,
                                                   self._on_time_parameterize, qos_profile=SERVICE_QOS,
                                                   callback_group=self.group)
        self.tp_service.send_response = self._send_response(self.tp_service.send_response)
        self.undelivered = 0  # responses the middleware gave up on, even after retries
        self.node.create_timer(5.0, owner.state.drop_if_unused, callback_group=self.group)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name="minjerk_planner_executor", daemon=True)
        self.thread.start()

    def _send_response(self, send, attempts: int = 5):
        """``send`` retried when the middleware reports that the client would not receive
        it (rmw_fastrtps waits 100 ms for the client's response reader to be matched, then
        drops the response with a RuntimeWarning; under load, or for a client that just
        appeared, that happens). Resending a response repeats no work."""
        def send_response(response, header):
            for _ in range(attempts):
                # catch_warnings is process-wide; only this thread sends responses
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    send(response, header)
                if not any("will not receive response" in str(w.message) for w in caught):
                    return
            self.undelivered += 1
            self.log.warning(f"a plan_motion response was not delivered after {attempts} attempts: the client's "
                             "response reader is not matched")
        return send_response

    def _spin(self):
        while not self._stop.is_set() and self.owner.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except rclpy.executors.ExternalShutdownException:
                break
            except Exception as e:  # noqa: BLE001 - the service must survive one bad turn
                if self._stop.is_set() or not self.owner.context.ok():
                    break
                self.log.error(f"{names.PLANNER_NODE} executor: {type(e).__name__}: {e}")

    def close(self):
        self._stop.set()
        self.executor.wake()
        self.thread.join(timeout=2.0)
        self.executor.shutdown(timeout_sec=0)
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.action.destroy()

    # ------------------------------------------------------------------ awaitables
    def _in_pool(self, fn, *args) -> Future:
        """An rclpy Future for ``fn(*args)`` run in the planning pool."""
        fut = Future(executor=self.executor)

        def done(cf):
            try:
                fut.set_result(cf.result())
            except BaseException as e:  # noqa: BLE001 - handed to the awaiting coroutine
                fut.set_exception(e)
            self.executor.wake()  # the awaiting task is resumed on the executor's next turn

        self.pool.submit(fn, *args).add_done_callback(done)
        return fut

    def _release_later(self) -> None:
        """Give the freed heap back (malloc_trim) once rclpy has let a huge request go: its
        arrays would otherwise stay resident (README, "Huge requests": +77 MB after 10^7 goal
        joints)."""
        timer = None

        def fire():
            self.node.destroy_timer(timer)
            release_freed(collect=True)

        timer = self.node.create_timer(0.5, fire, callback_group=self.group)

    def _after(self, seconds: float, fut: Future | None = None, value=None):
        """(future, timer): the future is done with ``value`` after ``seconds`` unless
        something else settled it first; cancel the timer when it is not needed."""
        fut = fut if fut is not None else Future(executor=self.executor)
        timer = None

        def fire():
            self.node.destroy_timer(timer)
            if not fut.done():
                fut.set_result(value)

        timer = self.node.create_timer(max(seconds, 1e-6), fire, callback_group=self.group)
        return fut, timer

    def _sleep(self, seconds: float) -> Future:
        return self._after(seconds)[0]

    # ------------------------------------------------------------------ the service
    def _refused(self, resp, what: str, e: Exception):
        """The response of a request that failed: a PlanningError's reason as it is (the
        caller's input was wrong), anything else as an internal error with its traceback logged."""
        resp.success = False
        if isinstance(e, PlanningError):
            resp.message = str(e)
            self.log.warning(f"{what} refused: {e}")
        else:  # the frames, and the exception's text quoted short: it may hold the client's data
            resp.message = f"internal error (logged): {type(e).__name__}: {quote(str(e), 200)}"
            frames = "".join(traceback.format_tb(e.__traceback__))
            self.log.error(f"{what} failed: {frames}{type(e).__name__}: {quote(str(e), 200)}")
        return resp

    async def _on_plan(self, req, resp):
        owner = self.owner
        if sum(map(len, (req.goal_joints, req.start_joints, req.via_joints, req.via_poses))) > TRIM_VALUES:
            self._release_later()
        if not (len(req.goal_joints) or len(req.goal_p) or len(req.goal_n) or len(req.goal_o) or len(req.goal_a)):
            # what clients send to check that responses reach them: answered at once, not logged
            resp.success, resp.message = False, "no goal: give goal_joints or goal_p, goal_n, goal_o, goal_a"
            return resp
        stamp_ns = 0
        try:
            if len(req.start_joints):
                start = np.asarray(req.start_joints)
                mreq = owner.motion_request(req, start)
            elif req.execute and self.desired.service_is_ready():
                # Execute from the controller's own desired state: continuous at the splice.
                start, qd, qdd, stamp_ns = await self._desired_start()
                mreq = owner.motion_request(req, start)
                if qd is not None and mreq.start_velocities is None and mreq.start_accelerations is None:
                    mreq.start_velocities, mreq.start_accelerations = qd, qdd
            else:
                start = await self._joint_state()
                mreq = owner.motion_request(req, start)
            want_msg = bool(req.execute or not req.omit_trajectory)
            if _small(mreq):
                p, traj = owner.plan_and_build(mreq, want_msg)
            else:
                p, traj = await self._in_pool(owner.plan_and_build, mreq, want_msg)
        except Exception as e:  # noqa: BLE001 - a bug must not take the service down
            return self._refused(resp, "plan", e)
        resp.success, resp.message, resp.kind = True, p.message, p.kind
        if not req.omit_trajectory:
            resp.trajectory = traj
        resp.duration, resp.t_min = float(p.duration), float(p.t_min)
        resp.t_min_per_joint = p.t_min_per_joint.tolist()
        resp.peak_velocity = p.peak_velocity.tolist()
        resp.peak_acceleration = p.peak_acceleration.tolist()
        resp.peak_jerk = p.peak_jerk.tolist()
        resp.configuration = p.configuration
        resp.via_times = p.via_times.tolist()
        resp.jerk_limits = p.jerk_limits.tolist()
        resp.effort_limits = p.effort_limits.tolist()
        resp.peak_effort = [] if p.peak_effort is None else p.peak_effort.tolist()
        resp.binding_limit = p.binding_limit
        if req.execute:
            set_ns(traj.header.stamp, stamp_ns)
            ok, goal_id, text, start_ns = await self._execute(traj, p.kind)
            set_ns(resp.start_stamp, start_ns)
            resp.success, resp.goal_id = ok, goal_id
            resp.message = f"{p.message}; {text}" if p.message else text
        return resp

    async def _on_time_parameterize(self, req, resp):
        owner = self.owner
        try:
            P = owner.waypoints(req.path)
            dt = req.sample_period or owner.params.sample_period
            p, traj = await self._in_pool(owner.parameterize_and_build, P, req.kind or MIN_ENERGY, req.duration,
                                          dt, not req.omit_trajectory)
        except Exception as e:  # noqa: BLE001 - a bug must not take the service down
            return self._refused(resp, "time_parameterize", e)
        resp.success, resp.message = True, p.message
        if not req.omit_trajectory:
            resp.trajectory = traj
        resp.duration = float(p.duration)
        resp.waypoint_times = p.via_times.tolist()
        resp.peak_velocity = p.peak_velocity.tolist()
        resp.peak_acceleration = p.peak_acceleration.tolist()
        resp.peak_jerk = p.peak_jerk.tolist()
        return resp

    async def _desired(self, stamp_ns: int):
        req = DesiredState.Request()
        set_ns(req.stamp, stamp_ns)
        fut = self.desired.call_async(req)
        _, timer = self._after(self.owner.params.execute_timeout, fut, None)
        r = await fut
        self.node.destroy_timer(timer)
        if r is None:
            raise PlanningError(f"no answer from {names.DESIRED_STATE} within "
                                f"{self.owner.params.execute_timeout:g} s: cannot plan from the controller's state")
        if not r.success:
            raise PlanningError(f"{names.DESIRED_STATE}: {r.message}")
        return r

    async def _desired_start(self):
        """(q, qd, qdd, stamp_ns) to plan from: the hold position (at rest, stamp 0 = the first tick
        after acceptance), or, while a goal runs, its desired state ``replan_lead`` s after the
        latest tick, where the new trajectory takes over."""
        now = await self._desired(0)
        names_ = self.owner.joint_names
        pick = lambda r, f: vector_by_name(r.joint_names, getattr(r, f), names_, f"desired {f}")  # noqa: E731
        if not now.moving:
            return pick(now, "position"), None, None, 0
        at = to_ns(now.stamp) + int(seconds_to_ns(self.owner.params.replan_lead))
        x = await self._desired(at)
        return pick(x, "position"), pick(x, "velocity"), pick(x, "acceleration"), at

    async def _joint_state(self, wait: float = 5.0) -> np.ndarray:
        """The latest /joint_states (a first request waits up to ``wait`` s for one: the
        subscription is made on demand, and DDS matching it can take seconds on a loaded machine)."""
        state = self.owner.state
        t_end = time.monotonic() + wait
        while (q := state.take()) is None:
            if time.monotonic() > t_end:
                raise PlanningError(f"no start joints in the request and no {names.JOINT_STATES} received "
                                    f"within {wait:g} s")
            await self._sleep(0.005)
        return q

    async def _execute(self, traj: JointTrajectory, kind: str):
        """Send the goal; (success, goal_id, message, start_ns) once the controller accepted or
        refused it (protocol 1 of CONTRACTS.md: first feedback = accepted, a result before any =
        refused). ``start_ns``: the sim time of the goal's first tick, 0 when it did not run. A
        stamped goal starts at its stamp; a stamp-0 goal at the first tick after acceptance, which
        the acceptance feedback cannot know: the answer waits for the next feedback (that tick's,
        trajectory_time 0) or for the result of a goal that ended there."""
        timeout = self.owner.params.execute_timeout
        t_end = time.monotonic() + timeout
        while not self.action.server_is_ready():
            if time.monotonic() > t_end:
                return False, "", (f"planned, but no action server {names.EXECUTE_TRAJECTORY} after "
                                   f"{timeout:g} s: is the controller running? (not executed)"), 0
            await self._sleep(0.05)
        answer = Future(executor=self.executor)
        stamp_ns = to_ns(traj.header.stamp)
        accepted = []  # the acceptance feedback's goal id, once it came

        def settle(*value):
            if not answer.done():
                answer.set_result(value)

        def on_feedback(fb):
            if stamp_ns:
                settle("accepted", fb.goal_id, stamp_ns)
            elif not accepted:
                accepted.append(fb.goal_id)
            else:  # the first tick it ran: header.stamp - trajectory_time is its t = 0
                f = fb.feedback
                settle("accepted", fb.goal_id, to_ns(f.header.stamp) - int(round(f.trajectory_time * 1e9)))

        def on_goal_response(f):
            handle = f.result()
            if not handle.accepted:
                settle("rejected", handle.goal_id)
                return
            handle.get_result_async().add_done_callback(
                lambda r: settle("result", handle.goal_id, r.result().result))

        sent = self.action.send_goal_async(ExecuteTrajectory.Goal(trajectory=traj, kind=kind),
                                           feedback_callback=on_feedback)
        sent.add_done_callback(on_goal_response)
        _, timer = self._after(t_end - time.monotonic(), answer, ("timeout", None))
        what, uuid, *result = await answer
        self.node.destroy_timer(timer)
        if what == "timeout" and accepted:  # accepted, but its first tick not seen (the sim stalled?)
            goal_id = bytes(accepted[0].uuid).hex()
            return True, goal_id, (f"executing: goal {goal_id} accepted by the controller; its first tick not "
                                   f"seen within {timeout:g} s (start_stamp unknown)"), 0
        goal_id = bytes(uuid.uuid).hex() if uuid is not None else ""
        if what == "accepted":
            return True, goal_id, f"executing: goal {goal_id} accepted by the controller", result[0]
        if what == "rejected":
            return False, "", f"planned, but the controller rejected goal {goal_id} (not executed)", 0
        if what == "timeout":
            return False, goal_id, (f"planned and sent, but the controller neither accepted nor refused the goal "
                                    f"within {timeout:g} s (it may still run it: check the goal status)"), 0
        result = result[0]
        # ended before its start could be told (accepted, and over at its first tick): the summary's stamp
        start_ns = (stamp_ns or to_ns(result.summary.header.stamp)) if accepted and result.summary.samples else 0
        if result.error_code == ExecuteTrajectory.Result.SUCCESSFUL:
            return True, goal_id, f"executed: goal {goal_id} succeeded", start_ns
        if accepted:
            return False, goal_id, (f"executed: goal {goal_id} ended {error_code_name(result.error_code)}: "
                                    f"{result.error_string}"), start_ns
        return False, goal_id, (f"planned, but the controller refused goal {goal_id} "
                                f"({error_code_name(result.error_code)}): {result.error_string}"), 0


def _given(values):
    """A request's optional array: None when empty."""
    return np.asarray(values, dtype=float) if len(values) else None


def _small(m: MotionRequest) -> bool:
    """Rest-to-rest joint kinds with kinematic timing (closed form): cheap enough inline."""
    try:
        beyond = (m.start_velocities is not None or m.start_accelerations is not None or m.via_joints is not None
                  or m.via_poses is not None or (m.timing or "kinematic") != "kinematic")
        return bool(m.kind in JOINT_KINDS and not beyond and m.duration > 0 and m.sample_period > 0
                    and m.duration / m.sample_period <= INLINE_SAMPLES)
    except TypeError:
        return False  # let the planner say what is wrong with it


class PlannerNode(Node):
    #: spun by its own executor thread (PlanService): whoever runs it must not add it to another
    spins_itself = True

    def __init__(self, **kwargs):
        super().__init__(names.PLANNER_NODE, **kwargs)
        self.params = ParameterSet(self, SCHEMA)
        try:
            self.table = load_robot(self.params.robot)
        except (RobotFileError, OSError) as e:
            raise ParameterError(f"parameter robot {self.params.robot!r}: {e}") from None
        self.joint_names = tuple(self.table.joint_names)
        self.state = JointStateReader(self, self.joint_names)
        self.service = PlanService(self)
        if self.params.prebuild_section5:
            threading.Thread(target=self._prebuild_section5, name="prebuild_section5", daemon=True).start()
        self.get_logger().info(
            f"serving {names.PLAN_MOTION}; robot {self.table.describe()}; default kind {self.params.default_kind}, "
            f"sample period {self.params.sample_period} s; execute via {names.EXECUTE_TRAJECTORY}")

    def _prebuild_section5(self):
        # A request that comes first waits only for the solver it needs (section5.shared_solver).
        try:
            seconds = prebuild_section5(self.table)
        except Exception as e:  # noqa: BLE001 - the first request builds on demand instead
            self.get_logger().warning(f"prebuild_section5 failed ({type(e).__name__}: {e}); Section 5 solvers "
                                      "are built on first use")
            return
        self.get_logger().info(f"Section 5 solvers built in {seconds:.1f} s")

    def motion_request(self, req, start) -> MotionRequest:
        pose = goal_pose_of(req.goal_p, req.goal_n, req.goal_o, req.goal_a,
                            names=("goal_p", "goal_n", "goal_o", "goal_a"))
        return MotionRequest(
            start_joints=start,
            kind=req.kind or self.params.default_kind,
            sample_period=req.sample_period or self.params.sample_period,
            goal_joints=np.asarray(req.goal_joints) if len(req.goal_joints) else None,
            goal_pose=None if pose is None else tuple(np.asarray(v) for v in pose),
            duration=req.duration,
            configuration=req.configuration,
            start_velocities=_given(req.start_velocities),
            start_accelerations=_given(req.start_accelerations),
            via_joints=_given(req.via_joints),
            via_poses=_given(req.via_poses),
            timing=req.timing,
            cost_weights=_given(req.cost_weights),
        )

    def waypoints(self, path) -> np.ndarray:
        """The positions of a geometric path (JointTrajectory, positions only) in our joint order."""
        m = len(path.points)
        cap = self.params.max_waypoints
        if m > cap:
            raise PlanningError(f"{m} waypoints: the cap is {cap} per request (parameter max_waypoints)")
        names_ = list(path.joint_names) or list(self.joint_names)
        out = np.empty((m, len(self.joint_names)))
        for k, pt in enumerate(path.points):
            if len(pt.velocities) or len(pt.accelerations):
                raise PlanningError(f"waypoint {k + 1} carries velocities or accelerations: time_parameterize "
                                    "takes a geometric path, positions only (its timing is what it computes)")
            try:
                out[k] = vector_by_name(names_, pt.positions, self.joint_names, f"waypoint {k + 1} positions")
            except JointMismatch as e:
                raise PlanningError(str(e)) from None
        return out

    def parameterize_and_build(self, P, kind, duration, sample_period, want_msg: bool):
        """Time the waypoints and build the message if it is wanted (runs in a planning thread)."""
        p = plan_waypoints(P, self.table, kind, duration, sample_period)
        return p, (to_joint_trajectory(p, self.joint_names) if want_msg else None)

    def plan_and_build(self, mreq: MotionRequest, want_msg: bool):
        """Plan, and build the message if it is wanted (runs in a planning thread)."""
        p = plan(mreq, self.table)
        return p, (to_joint_trajectory(p, self.joint_names) if want_msg else None)

    def close(self):
        self.service.close()
        self.state.close()


def main(args=None):
    import sys

    payloads_freed_once_taken()  # a huge request leaves no payload behind (minjerk_common.memory)
    sys.exit(run(lambda: PlannerNode(), names.PLANNER_NODE, args))


if __name__ == "__main__":
    main()
