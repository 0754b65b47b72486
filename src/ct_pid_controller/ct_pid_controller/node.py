"""ct_pid_controller node: the computed-torque PID law in the sim's lockstep loop.

Topics (names from parameters unless private):

* subscribes ``/joint_states`` (sensor_msgs/JointState), ``/minjerk_planner/joint_trajectory``
  (trajectory_msgs/JointTrajectory with positions, velocities and accelerations) and
  ``/minjerk_planner/trajectory_kind`` (std_msgs/String, published by the planner just
  before each trajectory; reported in that trajectory's summary). Each kind message
  names one trajectory: the next one accepted, or, when the kind arrives after its
  trajectory (the two topics are not ordered), the last accepted one still without
  a kind;
* publishes ``/effort_command`` (sensor_msgs/JointState, ``name`` + ``effort``),
  ``~/tracking_error`` (minjerk_interfaces/TrackingError, every tick),
  ``~/motion_summary`` (minjerk_interfaces/MotionSummary, when a trajectory ends) and
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray).

Lockstep: every ``/joint_states`` message is answered by exactly one ``/effort_command``
stamped with that state's stamp; a re-published state (same stamp) gets the same
command again. Trajectory time is the states' stamp time (sim time).

Before any trajectory the arm holds the first position received (the law with the
desired state (q0, 0, 0): gravity/Coriolis compensation plus the PID terms). After a
trajectory ends it holds the last point (outcome ``completed``).

Trajectories are checked (:func:`ct_pid_controller.sampling.validate_trajectory`:
joint names, reordered by name; strictly increasing times; finite values; joint
limits; first point within ``start_tolerance`` of the current state: the measured
position when holding, the desired position when a trajectory runs). A bad trajectory
is rejected with a logged reason (and ``/diagnostics``) and the controller keeps doing
what it did.
``header.stamp`` is ignored: a trajectory starts (t = 0) at the first state tick
after it is accepted.

New trajectory while one runs, ``new_trajectory_policy``:

* ``replace`` (default): the new trajectory must start within ``start_tolerance`` of
  the running one's current *desired* position (not the measured one). If accepted,
  the running one ends at the next tick with outcome ``replaced`` and the new one
  starts at that tick (its t = 0 re-timed to the tick's stamp), so the desired position
  jumps by at most ``start_tolerance``; desired velocity and acceleration become those
  of the new first point (a rest-to-rest trajectory started mid-motion therefore stops
  abruptly and may saturate: plan replacements from the current desired state for a
  smooth hand-over). The integrator is kept.
* ``reject``: the new trajectory is refused while one runs.

Safety:

* ``/joint_states`` older than ``state_timeout`` (wall clock, checked by a steady-clock
  timer): the node stops commanding (no command is sent without a state anyway), aborts
  the running trajectory (outcome ``aborted``) and reports (log + ``/diagnostics`` ERROR).
  When states come back it resets and holds the position it then receives.
* A state with non-finite values, missing joints or no velocities: the last good command
  is sent again for that stamp (hold), the running trajectory is aborted and held at its
  last desired position, and the fault is reported (log + ``/diagnostics``). Before any
  good state (or right after a timeout) there is no command to hold: such a state is not
  answered, so the lockstep sim does not step.
* A state stamp that goes backwards, or a position that jumps by more than
  ``state_jump_threshold`` between consecutive states (a sim reset): abort the running
  trajectory, reset the integrator, hold the new position.
"""
from __future__ import annotations

from array import array

import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from minjerk_interfaces.msg import MotionSummary, TrackingError
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from puma_description import load_table

from .law import Controller, Friction, NonFiniteStateError, TrackingStats, make_gains
from .model import build_model
from .sampling import validate_trajectory

NODE_NAME = "ct_pid_controller"
POLICIES = ("replace", "reject")

# name, default, description. Declared once, values in config/controller.yaml.
PARAMETERS = (
    ("joint_names", [""], "Joint order of commands and reports; [''] = the PUMA table's joint names."),
    ("urdf_path", "", "URDF of the controller's model; '' = puma_description's urdf/puma560.urdf."),
    ("rate", 1000.0, "Nominal lockstep control rate (Hz); integrator steps are capped at 2/rate."),
    ("natural_frequency", 40.0,
     "w (rad/s): all three closed-loop poles of s^3 + Kv s^2 + Kp s + Ki at -w, "
     "i.e. Kv = 3w, Kp = 3w^2, Ki = w^3."),
    ("kp", [-1.0], "Kp override (1/s^2): one value or one per joint; negative = 3 w^2."),
    ("kv", [-1.0], "Kv override (1/s): one value or one per joint; negative = 3 w."),
    ("ki", [-1.0], "Ki override (1/s^3): one value or one per joint; negative = w^3, 0 = no I term."),
    ("integral_limit", 0.005, "Clamp of |integral of e| per joint (rad s); conditional integration "
     "also stops integrating into saturation."),
    ("payload_mass", 0.0, "Payload estimate at the flange (kg), a point mass in the controller's model."),
    ("payload_com", [0.0, 0.0, 0.0], "Payload centre of mass in the flange frame, DH frame 6 (m)."),
    ("mass_scale", 1.0, "Scale of link masses and inertias in the controller's model (payload excluded)."),
    ("armature_compensation", True, "Model the reflected rotor inertia Jm G^2 (table armature)."),
    ("friction_compensation", True, "Feedforward of joint-side viscous + Coulomb friction (table) "
     "at the desired velocity."),
    ("friction_velocity_epsilon", 0.01, "Coulomb sign smoothing tanh(qd_d / epsilon) (rad/s)."),
    ("start_tolerance", 0.01, "Max |first point - current state| per joint (rad) to accept a trajectory."),
    ("state_timeout", 1.0, "Wall time (s) without /joint_states before the node stops and reports."),
    ("state_jump_threshold", 0.05, "A position change (rad, any joint) between consecutive states above "
     "this is a reset of the arm (e.g. /puma_sim/reset): abort, hold the new position."),
    ("new_trajectory_policy", "replace", "A trajectory arriving while one runs: 'replace' (from the "
     "current desired state) or 'reject'."),
    ("diagnostics_period", 1.0, "Wall time (s) between /diagnostics reports."),
    ("joint_states_topic", "/joint_states", "Measured joint state (sensor_msgs/JointState)."),
    ("effort_command_topic", "/effort_command", "Commanded joint torques (sensor_msgs/JointState effort)."),
    ("trajectory_topic", "/minjerk_planner/joint_trajectory", "Trajectories to track (JointTrajectory)."),
    ("trajectory_kind_topic", "/minjerk_planner/trajectory_kind", "Kind of the next trajectory (std_msgs/String)."),
)

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def _f64(x) -> array:
    # The generated float64[] setters take an array('d') as it is: no per-element work.
    return array("d", np.ascontiguousarray(x, dtype=float).tobytes())


def _stamp_seconds(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def trajectory_arrays(msg: JointTrajectory):
    """``times (K,)``, positions/velocities/accelerations ``(K, len(msg.joint_names))``
    from a JointTrajectory; raises ValueError on ragged or missing fields."""
    n = len(msg.joint_names)
    K = len(msg.points)
    times = np.empty(K)
    out = {f: np.empty((K, n)) for f in ("positions", "velocities", "accelerations")}
    for k, pt in enumerate(msg.points):
        times[k] = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9
        for f, arr in out.items():
            vals = getattr(pt, f)
            if len(vals) != n:
                raise ValueError(f"point {k} has {len(vals)} {f}, expected {n} (one per joint "
                                 "name); positions, velocities and accelerations are all required")
            arr[k] = vals
    return times, out["positions"], out["velocities"], out["accelerations"]


class _Motion:
    """An accepted trajectory, its start stamp and its statistics."""

    def __init__(self, traj, kind: str, n: int):
        self.traj = traj
        self.kind = kind
        self.start = None  # stamp (s) of its first tick
        self.stats = TrackingStats(n)


class CtPidControllerNode(Node):
    def __init__(self):
        super().__init__(NODE_NAME)
        for name, default, text in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}

        self.table = load_table()
        names = [x for x in p["joint_names"] if x]
        self.joint_names = list(names) if names else list(self.table.joint_names)
        if sorted(self.joint_names) != sorted(self.table.joint_names):
            raise ValueError(f"joint_names {self.joint_names} must be a permutation of the table's "
                             f"{list(self.table.joint_names)}")
        # Internally everything is in table order; commands/reports use joint_names order.
        self._out_order = np.array([self.table.joint_names.index(x) for x in self.joint_names])
        self.n = self.table.n
        if p["new_trajectory_policy"] not in POLICIES:
            raise ValueError(f"new_trajectory_policy must be one of {POLICIES}, "
                             f"got {p['new_trajectory_policy']!r}")
        self.policy = p["new_trajectory_policy"]
        self.start_tolerance = float(p["start_tolerance"])
        self.state_timeout = float(p["state_timeout"])
        self.jump_threshold = float(p["state_jump_threshold"])

        model, data = build_model(p["urdf_path"] or None, self.table,
                                  payload_mass=float(p["payload_mass"]),
                                  payload_com=list(p["payload_com"]),
                                  mass_scale=float(p["mass_scale"]),
                                  armature=bool(p["armature_compensation"]))
        gains = make_gains(float(p["natural_frequency"]), self.n, p["kp"], p["kv"], p["ki"])
        friction = (Friction.from_table(self.table, float(p["friction_velocity_epsilon"]))
                    if p["friction_compensation"] else None)
        self.controller = Controller(model, data, gains, self.table.tau_max,
                                     integral_limit=float(p["integral_limit"]),
                                     friction=friction, max_dt=2.0 / float(p["rate"]))

        self.kind = ""           # latest kind message not yet attached to a trajectory
        self.awaiting_kind = None  # the last accepted _Motion when it got no kind
        self.motion = None       # the running _Motion
        self.pending = None      # accepted, starts at the next tick
        self.last_stamp = None   # stamp (s) of the last state answered
        self.last_header = None
        self.last_q = None
        self.last_state_wall = None
        self.last_command_msg = None
        self.stale = False
        self.fault = ""          # last state fault, "" when fine
        self.last_rejection = ""
        self.counts = {"accepted": 0, "rejected": 0, "completed": 0, "replaced": 0, "aborted": 0,
                       "bad_states": 0, "ticks": 0}
        self._state_index = None
        self._state_names = None

        self.cmd_pub = self.create_publisher(JointState, p["effort_command_topic"], 10)
        # Deep history: a recorder that falls a few hundred ticks behind must not lose any.
        self.err_pub = self.create_publisher(TrackingError, "~/tracking_error", 1000)
        self.sum_pub = self.create_publisher(MotionSummary, "~/motion_summary", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, p["joint_states_topic"], self.on_joint_state, 10)
        self.create_subscription(String, p["trajectory_kind_topic"], self.on_kind, 10)
        self.create_subscription(JointTrajectory, p["trajectory_topic"], self.on_trajectory, 10)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(max(min(self.state_timeout / 4.0, 0.1), 0.005), self.on_watchdog, clock=steady)
        self.create_timer(float(p["diagnostics_period"]), self.publish_diagnostics, clock=steady)
        g = gains
        self.get_logger().info(
            f"ready: w={p['natural_frequency']} rad/s, kp={np.round(g.kp, 3).tolist()}, "
            f"kv={np.round(g.kv, 3).tolist()}, ki={np.round(g.ki, 3).tolist()}, policy={self.policy}, "
            f"payload={p['payload_mass']} kg, mass_scale={p['mass_scale']}, "
            f"armature={p['armature_compensation']}, friction={p['friction_compensation']}; "
            "waiting for /joint_states")

    # ------------------------------------------------------------------ inputs
    def on_kind(self, msg: String) -> None:
        if self.awaiting_kind is not None:  # its trajectory came first
            self.awaiting_kind.kind = msg.data
            self.awaiting_kind = None
            self.kind = ""
        else:
            self.kind = msg.data

    def _read_state(self, msg: JointState):
        """q, qd in table order; raises ValueError when the state is unusable."""
        if self._state_names != list(msg.name):
            names = list(msg.name)
            missing = [x for x in self.table.joint_names if x not in names]
            if missing:
                raise ValueError(f"/joint_states lacks joints {missing}")
            self._state_index = np.array([names.index(x) for x in self.table.joint_names])
            self._state_names = names
        if len(msg.position) != len(msg.name) or len(msg.velocity) != len(msg.name):
            raise ValueError(f"/joint_states needs a position and a velocity per name "
                             f"({len(msg.name)} names, {len(msg.position)} positions, "
                             f"{len(msg.velocity)} velocities)")
        q = np.asarray(msg.position, dtype=float)[self._state_index]
        qd = np.asarray(msg.velocity, dtype=float)[self._state_index]
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
            raise NonFiniteStateError(f"non-finite /joint_states: position {q.tolist()}, "
                                      f"velocity {qd.tolist()}")
        return q, qd

    def on_joint_state(self, msg: JointState) -> None:
        try:
            self._on_joint_state(msg)
        except Exception as exc:  # a bug must not leave the arm without a command
            self.get_logger().error(f"control tick failed: {exc!r}")
            self._bad_state(msg, _stamp_seconds(msg.header.stamp), exc)

    def _on_joint_state(self, msg: JointState) -> None:
        t = _stamp_seconds(msg.header.stamp)
        self.last_state_wall = time.monotonic()
        if (not self.stale and self.last_stamp is not None and t == self.last_stamp
                and self.last_command_msg is not None):
            self.cmd_pub.publish(self.last_command_msg)  # re-published state: same answer
            return
        try:
            q, qd = self._read_state(msg)
        except ValueError as exc:
            self._bad_state(msg, t, exc)
            return
        jump = 0.0 if self.last_q is None else float(np.max(np.abs(q - self.last_q)))
        if (self.stale or self.last_stamp is None or t < self.last_stamp
                or jump > self.jump_threshold):
            why = ("first state" if self.last_stamp is None else
                   "states resumed after a timeout" if self.stale else
                   f"state stamp went back from {self.last_stamp:.6f} to {t:.6f} s"
                   if t < self.last_stamp else
                   f"the position jumped by {jump:.4g} rad between states (sim reset?)")
            if self.motion is not None:
                self._finish("aborted", t)
            self.pending = None
            self.controller.reset(q)
            self.stale = False
            self.get_logger().info(f"{why}: holding q = {np.round(q, 5).tolist()}")
        if self.fault:
            self.get_logger().info(f"joint states fine again after: {self.fault}")
            self.fault = ""
        self.last_q = q

        if self.pending is not None:
            if self.motion is not None:
                self._finish("replaced", t)
            self.motion, self.pending = self.pending, None
            self.motion.start = t
        desired = None
        traj_time = -1.0
        if self.motion is not None:
            traj_time = t - self.motion.start
            desired = self.motion.traj.sample(traj_time)
        try:
            tau, sat, e, ed = self.controller.step(t, q, qd, desired)
        except NonFiniteStateError as exc:  # non-finite desired or torque
            self._bad_state(msg, t, exc)
            return
        self.last_stamp = t
        self.last_header = msg.header
        self.counts["ticks"] += 1
        self._publish_command(msg.header, tau)
        self._publish_tracking(msg.header, traj_time, q, qd, tau, sat, e)
        if self.motion is not None:
            self.motion.stats.add(e, tau, sat)
            if traj_time >= self.motion.traj.duration:
                self._finish("completed", t)
                self.controller.hold(self.controller.last_desired.q)

    def _bad_state(self, msg: JointState, t: float, exc: Exception) -> None:
        """Hold: send the last good command for this stamp, abort the motion, report.

        Before any good state there is no command to hold: the state is not answered
        (the lockstep sim then does not step) and the fault is reported."""
        self.counts["bad_states"] += 1
        text = str(exc)
        first = self.last_command_msg is None or self.stale
        if text != self.fault:
            self.get_logger().error(
                f"bad joint state at t={t:.6f} s: {text}; " +
                ("no good state yet: not answering" if first else "holding the last command"))
        self.fault = text
        if first:
            self.publish_diagnostics()
            return
        if self.motion is not None:
            self._finish("aborted", t)
            if self.controller.last_desired is not None:
                self.controller.hold(self.controller.last_desired.q)
        self.pending = None
        self._publish_command(msg.header, self.controller.last_command)
        self.last_stamp = t
        self.publish_diagnostics()

    def on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            if self.last_q is None or self.stale:
                raise ValueError("no current /joint_states to start from")
            if self.fault:
                raise ValueError(f"joint states are faulty ({self.fault})")
            running = self.motion is not None or self.pending is not None
            if running and self.policy == "reject":
                raise ValueError("a trajectory is running and new_trajectory_policy is 'reject'")
            last = self.controller.last_desired
            reference = last.q if running and last is not None else self.last_q
            times, pos, vel, acc = trajectory_arrays(msg)
            traj = validate_trajectory(msg.joint_names, self.table.joint_names, times, pos, vel, acc,
                                       reference, self.start_tolerance,
                                       self.table.q_min, self.table.q_max)
        except ValueError as exc:
            self.counts["rejected"] += 1
            self.kind = ""  # the kind announced for this trajectory
            self.last_rejection = str(exc)
            self.get_logger().error(f"rejected trajectory ({len(msg.points)} points): {exc}")
            self.publish_diagnostics()
            return
        self.counts["accepted"] += 1
        self.pending = _Motion(traj, self.kind, self.n)
        self.awaiting_kind = None if self.kind else self.pending
        self.kind = ""
        self.get_logger().info(
            f"accepted {self.pending.kind or 'unnamed'} trajectory: {len(traj.times)} points, "
            f"{traj.duration:.4f} s" + (" (replaces the running one)" if running else ""))

    # ----------------------------------------------------------------- outputs
    def _publish_command(self, header, tau) -> None:
        cmd = JointState()
        cmd.header = header
        cmd.name = self.joint_names
        cmd.effort = _f64(np.asarray(tau)[self._out_order])
        self.cmd_pub.publish(cmd)
        self.last_command_msg = cmd

    def _publish_tracking(self, header, traj_time, q, qd, tau, sat, e) -> None:
        o = self._out_order
        d = self.controller.last_desired
        m = TrackingError()
        m.header = header
        m.joint_names = self.joint_names
        m.trajectory_time = float(traj_time)
        m.desired_position = _f64(d.q[o])
        m.actual_position = _f64(q[o])
        m.desired_velocity = _f64(d.qd[o])
        m.actual_velocity = _f64(qd[o])
        m.position_error = _f64(e[o])
        m.velocity_error = _f64((d.qd - qd)[o])
        m.commanded_effort = _f64(np.asarray(tau)[o])
        m.saturated = np.asarray(sat)[o].tolist()
        self.err_pub.publish(m)

    def _finish(self, outcome: str, t: float) -> None:
        motion, self.motion = self.motion, None
        self.counts[outcome] += 1
        s = motion.stats
        o = self._out_order
        m = MotionSummary()
        if self.last_header is not None:
            m.header.frame_id = self.last_header.frame_id
        m.header.stamp.sec = int(np.floor(t))
        m.header.stamp.nanosec = min(int(round((t - np.floor(t)) * 1e9)), 999_999_999)
        m.kind = motion.kind
        m.joint_names = self.joint_names
        m.outcome = outcome
        m.duration = float(motion.traj.duration)
        m.samples = int(s.samples)
        m.max_abs_error = s.max_abs_error[o].tolist()
        m.rms_error = s.rms_error[o].tolist()
        m.peak_effort = s.peak_effort[o].tolist()
        m.saturation_count = [int(x) for x in s.saturation_count[o]]
        self.sum_pub.publish(m)
        text = (f"{motion.kind or 'unnamed'} trajectory {outcome} after {s.samples} ticks: max|e| = "
                f"{np.format_float_scientific(s.max_abs_error.max(), 3) if s.samples else 'n/a'} rad, "
                f"saturated ticks = {int(s.saturation_count.sum())}")
        if outcome == "completed":
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def on_watchdog(self) -> None:
        if self.last_state_wall is None or self.stale:
            return
        age = time.monotonic() - self.last_state_wall
        if age > self.state_timeout:
            self.stale = True
            self.get_logger().error(f"/joint_states is {age:.3f} s old (state_timeout "
                                    f"{self.state_timeout} s): stopped commanding")
            if self.motion is not None:
                self._finish("aborted", self.last_stamp if self.last_stamp is not None else 0.0)
            self.pending = None
            self.publish_diagnostics()

    def publish_diagnostics(self) -> None:
        st = DiagnosticStatus()
        st.name = f"{self.get_name()}: control loop"
        st.hardware_id = "puma560"
        if self.last_state_wall is None:
            st.level, st.message = WARN, "waiting for /joint_states"
        elif self.stale:
            st.level, st.message = ERROR, f"/joint_states older than {self.state_timeout} s: stopped"
        elif self.fault:
            st.level, st.message = ERROR, f"bad joint state, holding the last command: {self.fault}"
        elif self.motion is not None:
            st.level, st.message = OK, "tracking"
        else:
            st.level, st.message = OK, "holding"
        values = {**{k: str(v) for k, v in self.counts.items()},
                  "last_rejection": self.last_rejection,
                  "last_stamp": "" if self.last_stamp is None else f"{self.last_stamp:.6f}"}
        st.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [st]
        self.diag_pub.publish(arr)


def main(args=None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = CtPidControllerNode()
        executor = EventsExecutor()
        executor.add_node(node)
        # spin_once in a loop: EventsExecutor.spin() (rclpy 7.1) does not return on SIGINT.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
