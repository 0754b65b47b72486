"""ct_pid_controller node: the ROS shell around :class:`.supervisor.Supervisor`.

It converts messages and calls the ROS-free core; what the arm does is decided there.
The arm is the parameter ``robot`` (a name in config/robots or a robot file's path,
:func:`puma_description.robot.load_robot`): its joints (names and order of every
command and report), its model, limits and friction come from there.

* ``/joint_states`` -> one ``/effort_command`` per state (lockstep; header.stamp = the
  state's stamp, header.frame_id = this controller's commander id
  ``<fully qualified node name>#<8 hex>``), ``~/tracking_error`` every tick.
* ``/ct_pid_controller/execute_trajectory`` (minjerk_interfaces/action/ExecuteTrajectory),
  ``/ct_pid_controller/follow_joint_trajectory`` (control_msgs/action/FollowJointTrajectory,
  for joint_trajectory_controller clients: :mod:`.jtc`) and
  ``/ct_pid_controller/joint_trajectory`` (trajectory_msgs/JointTrajectory, fire-and-forget,
  kind "", outcome on the summary topic only) are served by the front door
  ``ct_pid_controller_intake`` (:mod:`.intake`), a process this node starts
  (``front_door_process``): this process never takes an unbounded message. The front door
  hands each goal over in bounded pieces (``/ct_pid_controller/_goal_chunk``, :mod:`.pieces`);
  here every goal is checked off the control path (a worker thread:
  :func:`.feasibility.check_trajectory`); a refused goal ends at once (abort) with its code
  and reason and no feedback before; a goal that passes gets one feedback at once
  (trajectory_time <= 0 while it waits for its start stamp), then feedback at
  ``feedback_rate`` Hz of sim time while it runs; cancel (``~/_goal_cancel``) stops the arm
  smoothly; feedback and the result (the motion's summary) go back in order on
  ``~/_goal_event``.
* ``header.stamp`` of a trajectory is its start in sim time: zero = the first tick after it
  passed its checks; a stamp not after the controller's time is refused
  (OLD_HEADER_TIMESTAMP); a later stamp waits.
* ``/puma_sim/commander`` (std_msgs/String, transient local): when another commander holds
  the arm, the running goal ends ABORTED_LOST_ARM and nothing is commanded until the arm
  is free. Never published (a sim without the claim): the controller just commands.
* ``/puma_sim/resets`` (sensor_msgs/JointState, transient local): the sim announces each
  reset (the stamp of the state it made). A reset announced aborts the goal
  (ABORTED_STATE_JUMP) and holds the new state; a position jump or a stamp going back that
  no announcement explains within :data:`RESET_GRACE` s of wall time is a fault: the goal
  aborts with the reason and nothing is commanded until a reset is announced.
* ``/ct_pid_controller/desired_state`` (minjerk_interfaces/srv/DesiredState): the desired
  (q, q', q'') at a sim time from the latest tick on (0 = the latest tick), for a planner
  that splices a new goal at a stamp ahead (:meth:`.supervisor.Supervisor.desired_state`).
* A trajectory may carry positions only, or positions and velocities: the rest is fitted
  (:mod:`.fitting`) from the desired state at its start, then checked like any goal.
* ``~/motion_summary`` (reliable, transient local, depth 1: a late subscriber gets the
  latest) when a goal ends, and
  ``/diagnostics``.

Parameters: :data:`SCHEMA` (values in config/controller.yaml); what can change at run
time (gains, tolerances, integral limit, policy, checks, feedback rate) takes effect
through ``ros2 param set`` or is refused with the reason; the rest is read-only.
"""
from __future__ import annotations

import math
import queue
import secrets
import sys
import time
import traceback
from array import array
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectoryPoint
from unique_identifier_msgs.msg import UUID

from minjerk_common import names as N
from minjerk_common.companion import Companion
from minjerk_common.memory import release_freed
from minjerk_common.joints import JointMismatch, order, pick
from minjerk_common.params import Param, ParameterError, ParameterSet
from minjerk_common.quoting import quote
from minjerk_common.spin import run
from minjerk_common.stamps import set_ns, to_ns
from minjerk_interfaces.msg import GoalEvent, MotionSummary, TrackingError
from minjerk_interfaces.srv import DesiredState, GoalChunk
from puma_description.robot import DEFAULT_ROBOT, RobotFileError, load_robot

from . import feasibility as codes
from .feasibility import GoalRefused, Limits, check_trajectory, model_dynamics
from .law import Controller, Friction, make_gains
from .model import build_model
from .pieces import Assembly, row_width
from .supervisor import POLICIES, Finished, Feedback, Goal, Supervisor, SupervisorConfig, Tolerances, resolve_tolerances

NODE_NAME = N.CONTROLLER_NODE
CHECKS = ("position", "velocity", "acceleration", "jerk", "effort")
INF = math.inf

SCHEMA = (
    Param("robot", DEFAULT_ROBOT, "The arm: a robot name of config/robots (puma560, ur5, panda, ...) or a robot "
          "file's path. Its joints (in chain order: the order of commands and reports), URDF, limits, armature "
          "and friction are the controller's.", read_only=True,
          check=lambda v: None if v.strip() else "robot must name a robot or a robot file, got an empty string"),
    Param("rate", 1000.0, "Nominal lockstep control rate; integrator steps are capped at 2/rate.", unit="Hz",
          range=(0.0, 100000.0), exclusive_min=True, read_only=True),
    Param("natural_frequency", 40.0, "w: all three closed-loop poles of s^3 + Kv s^2 + Kp s + Ki at -w "
          "(Kv = 3w, Kp = 3w^2, Ki = w^3).", unit="rad/s", range=(0.0, 1000.0), exclusive_min=True),
    Param("kp", [-1.0], "Kp: one value (all joints) or one per joint of the robot; a negative value (-1, the "
          "default) = 3 w^2 from natural_frequency, for that joint or all.", unit="1/s^2"),
    Param("kv", [-1.0], "Kv: one value (all joints) or one per joint of the robot; a negative value (-1, the "
          "default) = 3 w from natural_frequency, for that joint or all.", unit="1/s"),
    Param("ki", [-1.0], "Ki: one value (all joints) or one per joint of the robot; a negative value (-1, the "
          "default) = w^3 from natural_frequency, for that joint or all; 0 = no I term.", unit="1/s^3"),
    Param("integral_limit", 0.005, "Clamp of |integral of e| per joint (plus conditional integration).",
          unit="rad s", range=(0.0, 10.0)),
    Param("payload_mass", 0.0, "Payload estimate at the robot's tip_link, a point mass in the controller's "
          "model.", unit="kg", range=(0.0, 1000.0), read_only=True),
    Param("payload_com", [0.0, 0.0, 0.0], "Payload centre of mass in the robot's tip_link frame (the PUMA's "
          "tool0 = flange, DH frame 6).", unit="m", length=(3,), read_only=True),
    Param("mass_scale", 1.0, "Scale of link masses and inertias in the controller's model.",
          range=(0.0, 100.0), exclusive_min=True, read_only=True),
    Param("armature_compensation", True, "Model the robot's reflected rotor inertia (armature, Jm G^2).",
          read_only=True),
    Param("friction_compensation", True, "Feedforward of joint-side viscous + Coulomb friction at the "
          "desired velocity.", read_only=True),
    Param("friction_velocity_epsilon", 0.01, "Coulomb sign smoothing tanh(qd_d / epsilon).", unit="rad/s",
          range=(0.0, 10.0), exclusive_min=True, read_only=True),
    Param("start_tolerance", 0.01, "Max |first point - desired state at its start| per joint.", unit="rad",
          range=(0.0, 10.0)),
    Param("path_position_tolerance", 0.05, "Default |e| bound while a goal runs (JointTolerance 0 = this).",
          unit="rad", range=(0.0, INF), exclusive_min=True),
    Param("path_velocity_tolerance", 0.0, "Default |e'| bound while a goal runs; 0 (the default) = no check.",
          unit="rad/s", range=(0.0, INF)),
    Param("goal_position_tolerance", 0.01, "Default |e| bound at the end for SUCCESSFUL.", unit="rad",
          range=(0.0, INF), exclusive_min=True),
    Param("goal_velocity_tolerance", 0.05, "Default |e'| bound at the end for SUCCESSFUL.", unit="rad/s",
          range=(0.0, INF), exclusive_min=True),
    Param("goal_time_tolerance", 0.5, "Default time after the end for the goal tolerance to be met.", unit="s",
          range=(0.0, 3600.0)),
    Param("limit_checks", ["position", "velocity", "acceleration", "jerk", "effort"],
          "Limits of the robot every goal's interpolated curve is checked against (effort: the feedforward "
          "torque of the controller's model).", choices=CHECKS),
    Param("limit_slack", 0.01, "Fraction by which a goal's interpolated velocity, acceleration, jerk and "
          "feedforward torque may pass the robot's limits (a t_min plan touches them).", range=(0.0, 1.0)),
    Param("state_timeout", 1.0, "Wall time without /joint_states before the goal aborts and commanding stops.",
          unit="s", range=(0.0, 3600.0), exclusive_min=True, read_only=True),
    Param("state_jump_threshold", 0.05, "A position change between consecutive states above this that no "
          "reset announced by the sim (/puma_sim/resets) explains is a fault: abort, stop commanding until a "
          "reset.", unit="rad", range=(0.0, 10.0), exclusive_min=True),
    Param("new_trajectory_policy", "replace", "A goal arriving while one runs: replace (the old one is "
          "PREEMPTED when the new one starts) or reject (the new one is refused).", choices=POLICIES),
    Param("feedback_rate", 20.0, "Action feedback rate in sim time.", unit="Hz", range=(10.0, 1000.0)),
    Param("diagnostics_period", 1.0, "Wall time between /diagnostics reports.", unit="s",
          range=(0.0, 3600.0), exclusive_min=True, read_only=True),
    Param("joint_states_topic", N.JOINT_STATES, "Measured joint state.", read_only=True),
    Param("effort_command_topic", N.EFFORT_COMMAND, "Commanded joint torques.", read_only=True),
    Param("trajectory_topic", N.CONTROLLER_TRAJECTORY, "Fire-and-forget trajectory input (served by the front "
          "door).", read_only=True),
    Param("front_door_process", True, "Start the front door ct_pid_controller_intake (python -m "
          "ct_pid_controller.intake) as a process of its own that lives and dies with this node: it serves the "
          "execute_trajectory action and the trajectory topic, so that no unbounded message reaches this "
          "process. false: whoever starts this node starts the front door (bringup --single-process).",
          read_only=True),
)

#: goals of at least this many points give their freed memory back when they end
TRIM_POINTS = 10_000
#: s, the interpreter's thread switch interval in this process (the default is 5 ms)
SWITCH_INTERVAL = 0.0005

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
#: wall time a state jump waits for the sim's reset announcement (another topic: either may
#: come first) before it is a fault; far above a delivery on one machine, below state_timeout
RESET_GRACE = 0.5


def _f64(x) -> array:
    # The generated float64[] setters take an array('d') as it is: no per-element work.
    return array("d", np.ascontiguousarray(x, dtype=float).tobytes())


class CtPidControllerNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        self.params = p = ParameterSet(self, SCHEMA, apply=self._apply)
        try:
            self.robot = robot = load_robot(p.robot)
        except RobotFileError as e:
            raise ParameterError(f"parameter robot: {e}") from None
        self.n = robot.n
        self.joint_names = list(robot.joint_names)
        kw = dict(payload_mass=p.payload_mass, payload_com=list(p.payload_com), mass_scale=p.mass_scale,
                  armature=p.armature_compensation)
        try:
            model, data = build_model(robot, **kw)
        except (ValueError, RuntimeError) as e:  # Pinocchio reports a URDF it cannot read as RuntimeError
            raise ParameterError(f"the controller's model of robot {robot.name} ({robot.source}): {e}") from None
        try:
            gains = make_gains(p.natural_frequency, self.n, p.kp, p.kv, p.ki)
        except ValueError as e:
            raise ParameterError(f"gains for robot {robot.name} ({self.n} joints): {e}") from None
        self.friction = (Friction.from_robot(robot, p.friction_velocity_epsilon)
                         if p.friction_compensation else None)
        self.controller = Controller(model, data, gains, robot.tau_max, integral_limit=p.integral_limit,
                                     friction=self.friction, max_dt=2.0 / p.rate)
        # The checks run in a worker thread with their own model data (Pinocchio Data is per thread).
        check_model, check_data = build_model(robot, **kw)
        self._dynamics = model_dynamics(check_model, check_data, self.friction)
        self.supervisor = Supervisor(self.controller, self._config(p.values), log=self._log)
        self.commander_id = f"{self.get_fully_qualified_name()}#{secrets.token_hex(4)}"
        self.holder = None  # never heard from the sim
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="goal-checks")
        # A tick that needs the GIL while the checks hold it waits up to the switch interval,
        # several times per tick (5 ms by default: tens of ms while a 200,000-point goal is checked).
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL))
        self._checked: queue.SimpleQueue = queue.SimpleQueue()
        self._early: list = []  # (wall time, Goal) checked before the first state
        self._goals = {}  # goal id -> [from the action (else the topic), None, cancel requested]
        self._assembly: tuple[str, Assembly] | None = None  # the goal whose pieces are coming in
        self._state_idx = None
        self._state_names = None
        self._last_state_wall = None
        self.last_refusal = ""

        self.cmd_pub = self.create_publisher(JointState, p.effort_command_topic, 10)
        # Deep history, 10 s of ticks: a subscriber that stalls while the lockstep loop runs several times
        # faster than real time must not lose ticks from a reliable stream
        self.err_pub = self.create_publisher(TrackingError, "~/tracking_error", 10000)
        # latched, depth 1: a late subscriber (``ros2 topic echo --once``) gets the latest motion's
        # summary, not the oldest of a history; a client that wants every one subscribes before it sends
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.sum_pub = self.create_publisher(MotionSummary, "~/motion_summary", latched)
        self.diag_pub = self.create_publisher(DiagnosticArray, N.DIAGNOSTICS, 10)
        self.create_subscription(JointState, p.joint_states_topic, self.on_joint_state, 10)
        holder_qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.create_subscription(String, N.SIM_COMMANDER, self.on_commander, holder_qos)
        self._jump_wall = None  # wall time a pending state jump was first seen
        self.create_subscription(JointState, N.SIM_RESETS, self.on_reset_announced, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # The front door's endpoints: bounded types only (README, "Huge requests"). Events are
        # reliable and deep (50 s of feedback at 20 Hz), so that a front door busy converting a
        # huge goal loses none, and never block a tick.
        events = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.event_pub = self.create_publisher(GoalEvent, N.GOAL_EVENT, events)
        self.create_subscription(UUID, N.GOAL_CANCEL, self.on_cancel, events)
        self.create_service(GoalChunk, N.GOAL_CHUNK, self.on_goal_chunk)
        self.create_service(DesiredState, N.DESIRED_STATE, self.on_desired_state)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.01, self.on_watchdog, clock=steady)
        self.create_timer(p.diagnostics_period, self.publish_diagnostics, clock=steady)
        self.front_door = (Companion("ct_pid_controller.intake",
                                     ["-p", f"trajectory_topic:={p.trajectory_topic}"])
                           if p.front_door_process else None)
        g = self.controller.gains
        self.get_logger().info(
            f"ready as commander {self.commander_id}: robot {robot.describe()}; w = {p.natural_frequency} rad/s, kp = "
            f"{np.round(g.kp, 3).tolist()}, kv = {np.round(g.kv, 3).tolist()}, ki = {np.round(g.ki, 3).tolist()}, "
            f"policy {p.new_trajectory_policy}, payload {p.payload_mass} kg, mass_scale {p.mass_scale}, armature "
            f"{p.armature_compensation}, friction {p.friction_compensation}; waiting for {p.joint_states_topic}")

    # ------------------------------------------------------------ parameters
    def _config(self, v) -> SupervisorConfig:
        n = self.n
        tol = Tolerances(np.full(n, v["path_position_tolerance"]),
                         np.full(n, v["path_velocity_tolerance"] if v["path_velocity_tolerance"] else INF),
                         np.full(n, v["goal_position_tolerance"]), np.full(n, v["goal_velocity_tolerance"]),
                         v["goal_time_tolerance"])
        return SupervisorConfig(tol, self.robot.v_max, self.robot.a_max, self.robot.j_max,
                                policy=v["new_trajectory_policy"], start_tolerance=v["start_tolerance"],
                                jump_threshold=v["state_jump_threshold"], feedback_period=1.0 / v["feedback_rate"])

    def _apply(self, changes, v):
        """Make a run-time change take effect, or say why not (then nothing changes)."""
        try:
            gains = make_gains(v["natural_frequency"], self.n, v["kp"], v["kv"], v["ki"])
        except ValueError as e:
            return str(e)
        self.controller.gains = gains
        self.controller.integral_limit = float(v["integral_limit"])
        self.supervisor.config = self._config(v)
        self.get_logger().info(f"parameters changed: {dict(changes)}")
        return None

    def _limits(self) -> tuple[Limits | None, object]:
        checks = set(self.params.limit_checks)
        r = self.robot
        big = np.full(self.n, INF)
        lim = Limits(r.q_min if "position" in checks else -big, r.q_max if "position" in checks else big,
                     r.v_max if "velocity" in checks else big, r.a_max if "acceleration" in checks else big,
                     r.tau_max, r.j_max if "jerk" in checks else None)
        return lim, (self._dynamics if "effort" in checks else None)

    # ----------------------------------------------------------------- goals
    def _log(self, level: str, text: str) -> None:
        # one call site per severity: rclpy refuses a site whose severity changes
        if level == "info":
            self.get_logger().info(text)
        elif level == "warn":
            self.get_logger().warning(text)
        else:
            self.get_logger().error(text)

    def _fit_start(self, stamp_ns: int):
        """The desired state a fit begins from: the one the goal must join at its stamp (0 = the
        latest tick), as the supervisor has it now; None before any state or for a past stamp
        (refused later anyway)."""
        s = self.supervisor
        if s.last_t_ns is None or (stamp_ns and stamp_ns <= s.last_t_ns):
            return None
        return s.join_state(stamp_ns)

    def _submit(self, gid: str, asm: Assembly) -> None:
        """Check the assembled goal in the worker; the result comes back through ``_checked``."""
        limits, dynamics = self._limits()
        slack = self.params.limit_slack
        defaults = self.supervisor.config.tolerances
        names = self.joint_names
        h = asm.header
        start = self._fit_start(h.stamp_ns)  # here, not in the worker: the supervisor is not shared
        big = asm.points >= TRIM_POINTS

        def check():
            try:
                times, pos, vel, acc = asm.arrays()
                t = check_trajectory(h.joint_names, names, times, pos, vel, acc, limits, dynamics, slack,
                                     start=start)
                tol = resolve_tolerances(defaults, names, h.path, h.goal, h.goal_time)
                self._checked.put(Goal(gid, t, h.kind, h.stamp_ns, tol))
            except GoalRefused as e:
                self._checked.put((gid, h.kind, e.code, e.reason))
            except Exception as e:  # noqa: BLE001 - a bug: refused (never a lost goal), the details logged
                where = traceback.extract_tb(e.__traceback__)[-1]
                self.get_logger().error(f"goal {gid}: the check failed (a bug): {type(e).__name__}: "
                                        f"{quote(str(e), 200)} at {where.filename}:{where.lineno}")
                self._checked.put((gid, h.kind, codes.INVALID_GOAL, "the controller could not check the goal "
                                                                  "(an internal error, logged): refused"))
            finally:
                asm.table = None  # the trajectory keeps what it needs
                if big:
                    release_freed()

        self._worker.submit(check)

    def _drain(self) -> None:
        while True:
            try:
                item = self._checked.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, Goal):
                self._early.append((time.monotonic(), item))
            else:
                self._handle(self.supervisor.refuse(*item))
        # A goal checked before the controller's first state (it has just started) waits for
        # that state, up to state_timeout of wall time, instead of being refused at once.
        while self._early:
            since, item = self._early[0]
            if self.supervisor.last_t_ns is None and time.monotonic() - since <= self.params.state_timeout:
                return
            self._early.pop(0)
            if self._goals.get(item.goal_id, [None, None, False])[2]:
                self._handle([Finished(item.goal_id, item.kind, codes.CANCELED,
                                       "canceled by the client before it started",
                                       self.supervisor.last_t_ns or 0, item.trajectory.duration)])
            else:
                self._handle(self.supervisor.offer(item))  # with no state yet: refused, with the reason

    def on_goal_chunk(self, req, res):
        """One piece of a goal from the front door (:mod:`.pieces`): bounded, so taking it costs a
        tick at most a copy of ~1 MB. The last piece submits the goal to the checks."""
        gid = bytes(req.goal_id).hex()
        res.ok, res.message = True, ""
        if req.index == 0:
            self._goals[gid] = [bool(req.from_action), None, False]
            if req.refusal_code:
                self._handle(self.supervisor.refuse(gid, req.kind, req.refusal_code, req.refusal))
                return res
            if self._assembly is not None:  # its front door gave up on it (no answer in time)
                self._refuse_assembly("a newer goal arrived before all of its pieces")
            try:
                asm = Assembly(int(req.points), len(req.joint_names), req.has_velocities, req.has_accelerations,
                               int(req.count), codes.MAX_POINTS * row_width(self.n, True, True))
                asm.header = _Header(req)
            except ValueError as e:
                self._handle(self.supervisor.refuse(gid, req.kind, codes.INVALID_GOAL, str(e)))
                res.ok, res.message = False, str(e)
                return res
            self._assembly = (gid, asm)
        if self._assembly is None or self._assembly[0] != gid:
            res.ok, res.message = False, f"piece {req.index} of goal {gid}, whose first piece did not come"
            return res
        asm = self._assembly[1]
        try:
            complete = asm.add(int(req.index), req.data)
        except ValueError as e:
            self._refuse_assembly(str(e))
            res.ok, res.message = False, str(e)
            return res
        if complete:
            self._assembly = None
            if self._goals.get(gid, [None, None, False])[2]:
                self._handle([Finished(gid, asm.header.kind, codes.CANCELED, "canceled before it started",
                                       self.supervisor.last_t_ns or 0, 0.0)])
            else:
                self._submit(gid, asm)
        return res

    def _refuse_assembly(self, reason: str) -> None:
        gid, asm = self._assembly
        self._assembly = None
        self._handle(self.supervisor.refuse(gid, asm.header.kind, codes.INVALID_GOAL, reason))

    def on_cancel(self, msg: UUID) -> None:
        gid = bytes(msg.uuid).hex()
        entry = self._goals.get(gid)
        if entry is None:
            return
        entry[2] = True
        self._handle(self.supervisor.cancel(gid))

    def _handle(self, events) -> None:
        for ev in events:
            entry = self._goals.get(ev.goal_id)
            if isinstance(ev, Feedback):
                if entry is not None and entry[0]:
                    self.event_pub.publish(self._feedback(ev))
                continue
            self._finished(ev, entry)

    def _feedback(self, ev: Feedback):
        fb = GoalEvent(finished=False)
        fb.goal_id = list(bytes.fromhex(ev.goal_id))
        set_ns(fb.header.stamp, ev.t_ns)
        fb.joint_names = self.joint_names
        fb.trajectory_time = float(ev.trajectory_time)
        d = ev.desired
        e, ed = ev.error
        fb.desired = JointTrajectoryPoint(positions=_f64(d.q), velocities=_f64(d.qd),
                                          accelerations=_f64(d.qdd))
        fb.actual = JointTrajectoryPoint(positions=_f64(ev.q), velocities=_f64(ev.qd))
        fb.error = JointTrajectoryPoint(positions=_f64(e), velocities=_f64(ed))
        return fb

    def _finished(self, f: Finished, entry) -> None:
        self._goals.pop(f.goal_id, None)
        if f.outcome == "rejected" or f.code == codes.ABORTED_LOST_ARM and f.samples == 0:
            self.last_refusal = f.reason
        n = self.n
        m = MotionSummary()
        set_ns(m.header.stamp, f.t_ns)
        m.header.frame_id = self.commander_id
        m.goal_id = f.goal_id if entry is not None and entry[0] else ""
        m.kind = f.kind
        m.joint_names = self.joint_names
        m.outcome = f.outcome
        m.error_code = int(f.code)
        m.error_string = f.reason
        m.duration = float(f.duration)
        m.samples = int(f.samples)
        stats = [np.zeros(n) if len(x) == 0 else np.asarray(x) for x in
                 (f.max_abs_error, f.rms_error, f.peak_effort, f.saturation_count)]
        m.max_abs_error = _f64(stats[0])
        m.rms_error = _f64(stats[1])
        m.peak_effort = _f64(stats[2])
        m.saturation_count = [int(x) for x in stats[3]]
        self.sum_pub.publish(m)
        if entry is not None and entry[0]:
            ev = GoalEvent(finished=True, summary=m)
            ev.goal_id = list(bytes.fromhex(f.goal_id))
            self.event_pub.publish(ev)

    # ----------------------------------------------------------------- ticks
    def _read_state(self, msg: JointState):
        names = msg.name
        if self._state_names != names:
            self._state_idx = order(names, self.joint_names)
            self._state_names = list(names)
        k = len(names)
        return (pick(msg.position, self._state_idx, k, "/joint_states position"),
                pick(msg.velocity, self._state_idx, k, "/joint_states velocity"))

    def on_joint_state(self, msg: JointState) -> None:
        t_ns = to_ns(msg.header.stamp)
        self._last_state_wall = time.monotonic()
        self._drain()
        try:
            q, qd = self._read_state(msg)
        except JointMismatch as e:
            self._state_names = None
            tick = self.supervisor.bad_state(t_ns, str(e))
        else:
            try:
                tick = self.supervisor.tick(t_ns, q, qd)
            except Exception as e:  # noqa: BLE001 - a bug must not leave the arm without a command
                self.get_logger().error(f"control tick failed: {e!r}")
                tick = self.supervisor.bad_state(t_ns, f"internal error: {e!r}")
        if self.supervisor.pending_jump:
            if self._jump_wall is None:
                self._jump_wall = self._last_state_wall
        else:
            self._jump_wall = None
        if tick.command is not None:
            self._command(msg.header.stamp, tick.command)
            if tick.e is not None and not tick.repeat:
                self._tracking(msg.header.stamp, tick)
        self._handle(tick.events)

    def _command(self, stamp, tau) -> None:
        cmd = JointState()
        cmd.header.stamp = stamp
        cmd.header.frame_id = self.commander_id
        cmd.name = self.joint_names
        cmd.effort = _f64(tau)
        self.cmd_pub.publish(cmd)

    def _tracking(self, stamp, tk) -> None:
        d = tk.desired
        m = TrackingError()
        m.header.stamp = stamp
        m.joint_names = self.joint_names
        m.trajectory_time = float(tk.trajectory_time)
        m.desired_position = _f64(d.q)
        m.actual_position = _f64(tk.q)
        m.desired_velocity = _f64(d.qd)
        m.actual_velocity = _f64(tk.qd)
        m.position_error = _f64(tk.e)
        m.velocity_error = _f64(tk.ed)
        m.commanded_effort = _f64(tk.command)
        m.saturated = np.asarray(tk.saturated).tolist()
        self.err_pub.publish(m)

    def on_desired_state(self, req, res):
        """The desired (q, q', q'') at ``req.stamp`` (0 = the latest tick), in ``joint_names`` order."""
        self._drain()  # goals checked meanwhile count
        try:
            a = self.supervisor.desired_state(to_ns(req.stamp))
        except ValueError as e:
            res.success, res.message = False, str(e)
            return res
        res.success = True
        set_ns(res.stamp, a.t_ns)
        res.joint_names = self.joint_names
        res.position, res.velocity, res.acceleration = (_f64(x) for x in a.desired)
        res.moving = bool(a.moving)
        entry = self._goals.get(a.goal_id)
        res.goal_id = a.goal_id if entry is not None and entry[0] else ""
        res.message = ("moving" if a.moving else "holding") + (f" (goal {res.goal_id})" if res.goal_id else "")
        return res

    def on_commander(self, msg: String) -> None:
        self.holder = msg.data
        self._handle(self.supervisor.commander(msg.data, self.commander_id))
        self.publish_diagnostics()

    def on_reset_announced(self, msg: JointState) -> None:
        self.supervisor.reset_announced(to_ns(msg.header.stamp))

    def on_watchdog(self) -> None:
        self._drain()
        if self._jump_wall is not None and time.monotonic() - self._jump_wall > RESET_GRACE:
            self._jump_wall = None
            self._handle(self.supervisor.jump_unexplained())
            self.publish_diagnostics()
        if self._last_state_wall is None:
            return
        age = time.monotonic() - self._last_state_wall
        if age > self.params.state_timeout and not self.supervisor.stale:
            self._handle(self.supervisor.state_timeout(
                f"/joint_states is {age:.3f} s old (state_timeout {self.params.state_timeout} s)"))
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        s = self.supervisor
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: control loop"
        st.hardware_id = self.robot.name
        mode = s.mode
        st.level, st.message = {
            "waiting for states": (WARN, "waiting for /joint_states"),
            "stale": (ERROR, f"/joint_states older than {self.params.state_timeout} s: stopped commanding"),
            "lost": (ERROR, f"the arm is commanded by {s.lost_to!r}: stopped commanding"),
            "state jump": (ERROR, f"{s.jump_fault}: not commanding until the simulator announces a reset"),
        }.get(mode, (OK, mode))
        if s.fault:
            st.level, st.message = ERROR, f"bad joint state, holding the last command: {s.fault}"
        values = {**{k: str(v) for k, v in s.counts.items()}, "commander_id": self.commander_id,
                  "arm_holder": "(not published)" if self.holder is None else self.holder,
                  "last_refusal": self.last_refusal,
                  "last_stamp": "" if s.last_t_ns is None else f"{s.last_t_ns * 1e-9:.6f}"}
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)

    def close(self) -> None:
        self._worker.shutdown(wait=False, cancel_futures=True)
        if self.front_door is not None:
            self.front_door.stop()


class _Header:
    """What piece 0 of a goal says besides its rows (GoalChunk's bounded fields, as Python values)."""

    def __init__(self, req):
        self.kind = str(req.kind)
        self.joint_names = [str(x) for x in req.joint_names]
        self.stamp_ns = to_ns(req.stamp)
        self.goal_time = float(req.goal_time_tolerance)
        self.path = _tolerance_rows(req.path_tolerance_names, req.path_tolerance)
        self.goal = _tolerance_rows(req.goal_tolerance_names, req.goal_tolerance)


def _tolerance_rows(names, values):
    """(name, position, velocity) rows of a flat (position, velocity) per name array."""
    v = list(values)
    if len(v) != 2 * len(names):
        raise ValueError(f"{len(names)} tolerance names with {len(v)} values (two per name)")
    return [(str(n), v[2 * i], v[2 * i + 1]) for i, n in enumerate(names)]


def main(args=None) -> None:
    sys.exit(run(CtPidControllerNode, NODE_NAME, args))


if __name__ == "__main__":
    main()
