"""The ``puma_sim`` node: the PyBullet plant of one robot (``plant.py``) on the ROS graph.

The robot is the read-only parameter ``robot`` (default ``puma560``): a name of
config/robots or a robot file path (``puma_description.robot.load_robot``). It is the one
source of the joint names and order, the limits, the actuators, the default initial
positions and the URDF (``Robot.urdf_text``, which ``robot_description`` publishes).

    ros2 run puma_sim puma_sim --ros-args --params-file config/puma_sim.yaml
    (here: install/puma_sim/lib/puma_sim/puma_sim --ros-args --params-file config/puma_sim.yaml)

A thin shell: parameters, topics and the service are wired here; every decision
(command validation, lockstep matching, the realtime hold/timeout/brake state
machine, counters) is ``stepping.SimStepper``, which tests without rclpy.

Interface
---------
Subscribes
    ``effort_command`` (sensor_msgs/JointState): ``name`` + ``effort`` (N m),
    ``header.stamp`` = the stamp of the ``joint_states`` message it answers.
    JointState rather than std_msgs/Float64MultiArray because (1) the joints are
    *named*, so a command in another joint order, or for another robot, is
    reordered or refused instead of being applied to the wrong joints, and (2)
    it has a ``header.stamp``, which the lockstep protocol needs to match a
    command to the state it answers (and realtime mode to detect late ones).
    An empty ``name`` list means the sim's joint order. Commands with NaN/inf,
    the wrong number of values, or unknown/duplicate/missing joint names are
    rejected, counted and logged (throttled); the state is not stepped
    (lockstep) / the last valid torque stays (realtime).
Publishes
    ``joint_states`` (sensor_msgs/JointState): position, velocity, effort = the
    torque actually applied (after saturation and lag; the brake's torque while
    braking), ``header.stamp`` = sim time; ``/clock`` (rosgraph_msgs/Clock, sim
    time, every step); ``robot_description`` (std_msgs/String, transient local,
    the robot's URDF text ``Robot.urdf_text``, once); ``/diagnostics`` (diagnostic_msgs/DiagnosticArray,
    every ``diagnostics_period`` s and at once when the brake engages or
    releases: mode, steps, sim time, real-time factor, braking and why,
    rejected/ignored/late/missing commands, overruns, limit hits, faults).
    ``/puma_sim/commander`` (std_msgs/String, reliable, transient local, depth 1):
    the id of the commander holding the arm ("" = free), on every change.
    ``/puma_sim/resets`` (sensor_msgs/JointState, reliable, transient local, depth 10):
    every reset (and the start-up state, the first "reset"): ``header.stamp`` = the
    stamp of the state the reset made, ``position`` = its positions. A controller
    tells a reset from a state jump by it instead of guessing.
Services
    ``~/reset`` (minjerk_interfaces/srv/Reset): the arm at the given positions
    (one per joint, sim joint order, finite, within the robot's limits), at rest.
    The reset state gets the next stamp (t + dt). Refused with a message
    otherwise. A reset frees the arm. Served by the front door ``puma_sim_intake``
    (``intake.py``), a process this node starts (``front_door_process``), which refuses
    more than 64 positions and relays the rest over ``~/_reset`` (BoundedReset,
    ``float64[<=64]``): this process never takes an unbounded request.
    ``~/release`` (std_srvs/Trigger): frees the arm; the next valid command
    claims it.

One commander (docs/CONVENTIONS.md; ``stepping`` decides): each command carries
its commander id in ``header.frame_id``; the first valid one claims the arm, any
other id (or none) is refused, counted and reported at WARN on /diagnostics
naming it. The claim is bound to the writer that sent it (its endpoint GID in the
graph), and a command with the holder's id must continue that writer's publication
sequence: a copy of the id from another process is refused and reported at ERROR
with its node and GID (``SimStepper.graph``). The graph is queried when the number
of matched writers changes (a matched-event callback) or a command shows a count
the last query did not, never per command; per command the node reads the
sequence number from the message info and the matched count (2-4 us per command).

Parameters: the ``SCHEMA`` below (``minjerk_common.params``), loaded from
``config/puma_sim.yaml``. What shapes the plant (robot, dt, profile, sim_config, mode,
gui, initial_positions) is read-only; timeouts, periods
and the log throttle change at run time (``ros2 param set``) and take effect at
once, or are refused with the reason.

Modes (parameter ``mode``)
    ``lockstep`` (default): the protocol of docs/CONVENTIONS.md. The state with
    stamp t_k is published; the first valid command stamped t_k is applied for
    one step and the state t_{k+1} published from within the command's
    callback. Until then the state is re-published every
    ``lockstep_republish_period`` s of wall time. Commands stamped for another
    state are ignored (counted). With no command for ``lockstep_watchdog_timeout``
    s the diagnostics turn WARN and name the last commander (it is gone). Stamps are integer nanoseconds (k * dt), so the
    echo matches exactly, and the same command sequence gives bit-identical
    ``joint_states``.
    ``realtime``: a steady-clock timer at 1/dt steps the plant with the latest
    valid torque held (zero-order hold), counting missing and late commands and
    skipped timer periods; a command stamped more than ``command_max_age`` s
    before the current state (or after it) is refused. Before the first command, after a reset, and when no
    valid command arrived for ``command_timeout`` s, the plant brakes
    (``Plant.brake()``: position held exactly).

Nothing raises out of a callback: exceptions are caught, logged and answered
with a brake step. Timers run on the steady clock, so the node never waits for
its own ``/clock`` (do not set ``use_sim_time`` on it).

Main: ``minjerk_common.spin.run`` (one FATAL line for a bad start-up value or robot file,
Ctrl-C without a traceback, rclpy's EventsExecutor). Publishers and messages are created
once; per step the node fills the preallocated JointState/Clock messages
(``array('d')`` from the state's bytes, which the generated setters take
without per-element checks) and publishes. See bench/bench_sim_lockstep.py
for the lockstep round-trip rate across processes.
"""
from __future__ import annotations

import math
import sys
import time
import traceback
from array import array

import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import Trigger

from minjerk_common import names
from minjerk_common.companion import Companion
from minjerk_common.params import Param, ParameterError, ParameterSet
from minjerk_common.spin import run
from minjerk_common.stamps import to_ns
from minjerk_interfaces.srv import BoundedReset, Reset
from puma_description.robot import DEFAULT_ROBOT, RobotFileError, load_robot

from .plant import PROFILES, Plant, default_positions, load_sim_config
from .stepping import ERROR, MODES, NS, OK, WARN, SimStepper, dt_to_ns

NODE_NAME = names.SIM_NODE
INF = math.inf
HOUR = 3600.0   # bound of the timer periods (a wall-clock timer of 1e300 s is no timer)


def _whole_ns(name):
    def check(value):
        try:
            dt_to_ns(value)
        except ValueError as e:
            return f"{name}: {e}"
        return None
    return check


def _robot_start(values) -> list:
    """The default of initial_positions: where the robot of ``values["robot"]`` starts when
    nobody says (:func:`.plant.default_positions`), declared as the value in force."""
    try:
        return [float(x) for x in default_positions(load_robot(values["robot"]))]
    except RobotFileError as e:  # spin.run: one FATAL line naming the fault
        raise ParameterError(f"parameter robot: {e}") from None


def _robot(value):
    return ("robot is empty: give a robot name of config/robots (e.g. puma560) or a robot file path"
            if value == "" else None)


#: every parameter of the node, once (``ros2 param describe puma_sim <name>`` shows the rules)
SCHEMA = (
    Param("robot", DEFAULT_ROBOT, "The robot: a name of config/robots (puma560, ur5, panda, ...) or a "
          "robot file path (puma_description.robot.load_robot). The one source of the joint names, "
          "limits, actuators, default initial positions and of the URDF the plant loads and "
          "/robot_description publishes.", read_only=True, check=_robot),
    Param("profile", "realistic", "Plant profile of the sim config file.", choices=PROFILES, read_only=True),
    Param("sim_config", "", "Plant-profile file (plain YAML, puma_sim.plant.load_sim_config); "
          "'' (the default) = the suite's config/sim.yaml.", read_only=True),
    Param("mode", "lockstep", "'lockstep': step once per /effort_command answering the current state "
          "(docs/CONVENTIONS.md); 'realtime': a wall-clock timer at 1/dt, latest torque held.",
          choices=MODES, read_only=True),
    Param("dt", 0.001, "Integration step; sim time advances by dt per step (a whole number of ns).",
          unit="s", range=(0.0, 0.1), exclusive_min=True, read_only=True, check=_whole_ns("dt")),
    Param("initial_positions", _robot_start, "Joint positions at start, one per joint of the robot (sim "
          "joint order, within the robot's limits), at rest; default: the robot file's demo.start_joints, "
          "else 0 where 0 is inside a joint's limits and the middle of its range where not (puma560: all 0), "
          "and that is the value shown.", type="double_array", unit="rad", read_only=True),
    Param("command_timeout", 0.1, "realtime: wall time without a valid command before the arm brakes "
          "(position held).", unit="s", range=(0.0, INF), exclusive_min=True),
    Param("command_max_age", 0.05, "realtime: a command stamped more than this (sim time) before the "
          "current state, or after it, is refused (it answers no recent state).",
          unit="s", range=(0.0, INF), exclusive_min=True),
    Param("lockstep_republish_period", 0.1, "lockstep: wall time after which an unanswered state is "
          "published again (so a late subscriber gets started).", unit="s", range=(0.0, HOUR),
          exclusive_min=True),
    Param("lockstep_watchdog_timeout", 1.0, "lockstep: wall time without an applied command after which "
          "the sim reports WARN naming the last commander (it is gone).", unit="s", range=(0.0, INF),
          exclusive_min=True),
    Param("diagnostics_period", 1.0, "Wall time between /diagnostics reports.", unit="s",
          range=(0.0, HOUR), exclusive_min=True),
    Param("clock_period", 0.01, "Sim time between two /clock messages; every /joint_states carries its "
          "exact stamp, so nodes on sim time need no more (a /clock per 1 ms step costs each of them a "
          "dispatch per step).", unit="s", range=(0.0, INF), exclusive_min=True,
          check=_whole_ns("clock_period")),
    Param("log_throttle_period", 2.0, "Minimum wall time between two log lines of one kind "
          "(rejected or refused commands, limits, faults).", unit="s", range=(0.0, INF), exclusive_min=True),
    Param("gui", False, "Open the PyBullet GUI (needs a display).", read_only=True),
    Param("front_door_process", True, "Start the front door puma_sim_intake (python -m puma_sim.intake) as a "
          "process of its own that lives and dies with this node: it serves ~/reset and relays bounded "
          "requests, so that no unbounded request reaches this process. false: this node serves ~/reset "
          "itself (bringup --single-process, where every node shares one process anyway).", read_only=True),
)

_LEVEL_BYTES = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}
#: the republish/watchdog timer never waits longer than this (s), whatever the republish period
_POLL = 0.05


class PumaSimNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.params = p = ParameterSet(self, SCHEMA, apply=self._apply)
        try:
            self.robot = robot = load_robot(p.robot)
        except RobotFileError as e:  # spin.run: one FATAL line naming the fault
            raise ParameterError(f"parameter robot: {e}") from None
        config = load_sim_config(p.sim_config or None, p.profile)
        q0 = list(p.initial_positions)
        if len(q0) != robot.n:
            raise ValueError(f"parameter initial_positions needs {robot.n} values, one per joint of "
                             f"{robot.name} ({', '.join(robot.joint_names)}), got {len(q0)} ({q0}); "
                             "leave it out for the robot's default")
        self.plant = Plant(robot, config, dt=p.dt, gui=p.gui)
        try:
            self.plant.reset(q0)
        except ValueError as e:
            self.plant.close()
            raise ValueError(f"parameter initial_positions: {e}") from None
        self.stepper = SimStepper(self.plant, p.mode, command_timeout=p.command_timeout,
                                  command_max_age=p.command_max_age,
                                  watchdog_timeout=p.lockstep_watchdog_timeout,
                                  log=self._log, throttle_period=p.log_throttle_period)
        self.mode = p.mode
        self.joint_names = list(self.plant.joint_names)

        # Publishers and messages, created once.
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._js_pub = self.create_publisher(JointState, names.JOINT_STATES, reliable)
        self._clock_pub = self.create_publisher(ClockMsg, names.CLOCK, QoSProfile(depth=1))
        self._desc_pub = self.create_publisher(String, names.ROBOT_DESCRIPTION, latched)
        self._diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, reliable)
        self._commander_pub = self.create_publisher(String, names.SIM_COMMANDER, latched)
        self._resets_pub = self.create_publisher(JointState, names.SIM_RESETS, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self._js = JointState()
        self._js.name = list(self.joint_names)
        self._stamp = self._js.header.stamp
        self._clock_msg = ClockMsg()
        self._clock_period_ns = dt_to_ns(p.clock_period)
        self._next_clock_ns = 0
        self._clock_stamp = self._clock_msg.clock
        self._last_publish = 0.0
        self._last_braking = self.stepper.braking
        self._last_silent = False
        self._published_holder: str | None = None
        self._republish_period = p.lockstep_republish_period

        self._graph_count = -1
        self._graph_wall = -INF
        self._cmd_sub = self.create_subscription(
            JointState, names.EFFORT_COMMAND, self._on_command, reliable,
            event_callbacks=SubscriptionEventCallbacks(matched=lambda _info: self._refresh_writers()))
        # the writer's sequence number comes with the message info. rclpy 7.1's EventsExecutor hands
        # a (msg, info) tuple as one argument; the callback takes either form (see _on_command)
        self._cmd_sub._callback_type = self._cmd_sub.CallbackType.WithMessageInfo
        self.create_service(BoundedReset, names.SIM_BOUNDED_RESET, self._on_reset)
        if not p.front_door_process:  # one process anyway (bringup --single-process): serve it here
            self.create_service(Reset, names.SIM_RESET, self._on_reset)
        self.create_service(Trigger, names.SIM_RELEASE, self._on_release)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "lockstep":
            self._poll_timer = self.create_timer(min(self._republish_period, _POLL), self._on_poll_timer,
                                                 clock=steady)
        else:
            self.create_timer(p.dt, self._on_tick, clock=steady)
        self._diag_timer = self.create_timer(p.diagnostics_period, self._on_diag_timer, clock=steady)

        self.front_door = Companion("puma_sim.intake") if p.front_door_process else None
        self._desc_pub.publish(String(data=robot.urdf_text))
        self._publish_commander()
        self._announce_reset()
        self._publish_state(time.monotonic())
        self._publish_diagnostics()
        self.get_logger().info(
            f"robot {robot.describe()}; {self.mode}, profile {config['profile']}, dt {p.dt:g} s, "
            f"joints {self.joint_names}, URDF {robot.urdf_path}; listening on {names.EFFORT_COMMAND} "
            "(one commander: header.frame_id)")

    # ------------------------------------------------------------------ parameters

    def _apply(self, changes, new) -> str | None:
        """Run-time changes (validated by the schema): all take effect here, at once."""
        st = self.stepper
        if "command_timeout" in changes:
            st.command_timeout = new["command_timeout"]
        if "command_max_age" in changes:
            st.command_max_age = new["command_max_age"]
        if "lockstep_watchdog_timeout" in changes:
            st.watchdog_timeout = new["lockstep_watchdog_timeout"]
        if "log_throttle_period" in changes:
            st.throttle.period = new["log_throttle_period"]
        if "lockstep_republish_period" in changes:
            self._republish_period = new["lockstep_republish_period"]
            if self.mode == "lockstep":
                self._poll_timer.timer_period_ns = round(min(self._republish_period, _POLL) * 1e9)
        if "diagnostics_period" in changes:
            self._diag_timer.timer_period_ns = round(new["diagnostics_period"] * 1e9)
        if "clock_period" in changes:
            self._clock_period_ns = dt_to_ns(new["clock_period"])
            self._next_clock_ns = min(self._next_clock_ns, st.stamp_ns + self._clock_period_ns)
        self.get_logger().info(f"parameters changed: {dict(changes)}")
        return None

    # ------------------------------------------------------------------ output

    def _log(self, level: int, text: str) -> None:
        # one call site per severity: rclpy refuses a call site whose severity changes
        if level >= ERROR:
            self.get_logger().error(text)
        elif level >= WARN:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish_state(self, now: float) -> None:
        st = self.stepper.state
        sec, nsec = divmod(self.stepper.stamp_ns, NS)
        self._stamp.sec = sec
        self._stamp.nanosec = nsec
        js = self._js
        js.position = array("d", st.q.tobytes())
        js.velocity = array("d", st.qd.tobytes())
        js.effort = array("d", st.tau.tobytes())
        self._js_pub.publish(js)
        if self.stepper.stamp_ns >= self._next_clock_ns:
            self._clock_stamp.sec = sec
            self._clock_stamp.nanosec = nsec
            self._clock_pub.publish(self._clock_msg)
            self._next_clock_ns = self.stepper.stamp_ns + self._clock_period_ns
        self._last_publish = now

    def _publish_commander(self) -> None:
        holder = self.stepper.holder
        if holder != self._published_holder:
            self._commander_pub.publish(String(data=holder))
            self._published_holder = holder

    def _announce_reset(self) -> None:
        """The state a reset (or the start-up) made, on the latched /puma_sim/resets."""
        st = self.stepper.state
        m = JointState(name=list(self.joint_names))
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(self.stepper.stamp_ns, NS)
        m.position, m.velocity = array("d", st.q.tobytes()), array("d", st.qd.tobytes())
        self._resets_pub.publish(m)

    def _refresh_writers(self) -> None:
        """The command topic's writers as the graph shows them -> the stepper (not per command)."""
        try:
            infos = self.get_publishers_info_by_topic(names.EFFORT_COMMAND)
            writers = [((i.node_namespace.rstrip("/") + "/" + i.node_name), bytes(i.endpoint_gid).hex())
                       for i in infos]
            self._graph_count = len(writers)
            self._graph_wall = time.monotonic()
            self.stepper.graph(writers)
        except Exception as e:  # noqa: BLE001 - a graph query must not take the node down
            self.get_logger().error(f"graph query of {names.EFFORT_COMMAND}: {e!r}", throttle_duration_sec=5.0)

    def _publish_diagnostics(self) -> None:
        level, message, values = self.stepper.diagnostics(time.monotonic())
        sec, nsec = divmod(self.stepper.stamp_ns, NS)
        status = DiagnosticStatus(level=_LEVEL_BYTES[level], name=f"{self.get_name()}: simulator",
                                  message=message, hardware_id=f"{self.robot.name} (pybullet)",
                                  values=[KeyValue(key=k, value=v) for k, v in values])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = Time(sec=sec, nanosec=nsec)
        self._diag_pub.publish(arr)
        self._last_braking = self.stepper.braking

    def _after(self, stepped: bool, now: float) -> None:
        if stepped:
            self._publish_state(now)
        if self.stepper.holder != self._published_holder:
            self._publish_commander()
        if self.stepper.braking != self._last_braking:
            self._publish_diagnostics()

    def _fault(self, where: str, exc: BaseException) -> None:
        """An exception escaped into a callback: log it, brake (one step), keep serving."""
        if not self.context.ok():
            return  # shutting down: publishers are gone, nothing to brake for
        now = time.monotonic()
        try:
            if self.stepper.throttle(("exception", where), now) is not None:
                self.get_logger().error(f"exception in {where}: {exc!r}\n{traceback.format_exc()}")
            self._after(self.stepper.fault(f"exception in {where}: {type(exc).__name__}: {exc}", now), now)
        except Exception as e2:  # noqa: BLE001 - last line of defence
            self.get_logger().error(f"while braking after an exception in {where}: {e2!r}",
                                    throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ callbacks

    def _on_command(self, msg, info=None) -> None:
        try:
            if info is None and isinstance(msg, tuple):
                msg, info = msg     # the EventsExecutor's form
            now = time.monotonic()
            seq = writers = None
            if info is not None:
                seq = info["publication_sequence_number"]
                writers = self._cmd_sub.get_publisher_count()
                # the graph lags the match (a node's name comes later): ask again, at most every 20 ms
                if (writers != self._graph_count or not self.stepper.holder) and now - self._graph_wall > 0.02:
                    self._refresh_writers()
            s = msg.header.stamp
            self._after(self.stepper.command(msg.name, msg.effort, to_ns(s), now,
                                             commander=msg.header.frame_id, seq=seq, writers=writers), now)
        except Exception as e:  # noqa: BLE001
            self._fault("effort_command callback", e)

    def _on_tick(self) -> None:
        try:
            now = time.monotonic()
            self._after(self.stepper.tick(now), now)
        except Exception as e:  # noqa: BLE001
            self._fault("realtime tick", e)

    def _on_poll_timer(self) -> None:
        """lockstep: re-publish an unanswered state; the watchdog speaks at once when it starts."""
        try:
            now = time.monotonic()
            if now - self._last_publish >= self._republish_period:
                self._publish_state(now)
            silent = self.stepper.watchdog(now)
            if silent != self._last_silent:
                self._last_silent = silent
                self._publish_diagnostics()
        except Exception as e:  # noqa: BLE001
            self._fault("republish timer", e)

    def _on_diag_timer(self) -> None:
        try:
            if any(n.endswith("_NODE_NAME_UNKNOWN_") for n, _ in self.stepper.writers):
                self._refresh_writers()     # the graph did not know a writer's node yet
            self._publish_diagnostics()
        except Exception as e:  # noqa: BLE001
            self.get_logger().error(f"diagnostics: {e!r}", throttle_duration_sec=5.0)

    def _on_reset(self, request, response):
        try:
            now = time.monotonic()
            ok, message = self.stepper.reset(list(request.positions), now)
            response.success, response.message = bool(ok), message
            if ok:
                self._publish_commander()
                self._announce_reset()  # before the state, so that it is known when the state comes
                self._publish_state(now)
                self._publish_diagnostics()
        except Exception as e:  # noqa: BLE001
            response.success, response.message = False, f"reset failed: {type(e).__name__}: {e}"
            self._fault("reset service", e)
        return response

    def _on_release(self, request, response):
        try:
            response.success, response.message = self.stepper.release(time.monotonic())
            self._publish_commander()
            self._publish_diagnostics()
        except Exception as e:  # noqa: BLE001
            response.success, response.message = False, f"release failed: {type(e).__name__}: {e}"
        return response

    def close(self) -> None:
        if self.front_door is not None:
            self.front_door.stop()
        self.plant.close()


def main(args=None) -> int:
    made = []

    def make():
        made.append(PumaSimNode())
        return made[-1]

    def on_error(exc):  # raised by the executor itself, not by a callback (they guard themselves)
        if made:
            made[0]._fault("executor", exc)

    return run(make, NODE_NAME, args, on_error=on_error)


if __name__ == "__main__":
    sys.exit(main())
