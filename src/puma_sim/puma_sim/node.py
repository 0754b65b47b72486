"""The ``puma_sim`` node: the PyBullet PUMA 560 plant (``plant.py``) on the ROS graph.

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
    the URDF text, once); ``/diagnostics`` (diagnostic_msgs/DiagnosticArray,
    every ``diagnostics_period`` s and at once when the brake engages or
    releases: mode, steps, sim time, real-time factor, braking and why,
    rejected/ignored/late/missing commands, overruns, limit hits, faults).
Service
    ``~/reset`` (minjerk_interfaces/srv/Reset): the arm at the given positions
    (one per joint, sim joint order, finite, within the URDF limits), at rest.
    The reset state gets the next stamp (t + dt). Refused with a message
    otherwise.

Modes (parameter ``mode``)
    ``lockstep`` (default): the protocol of docs/CONVENTIONS.md. The state with
    stamp t_k is published; the first valid command stamped t_k is applied for
    one step and the state t_{k+1} published from within the command's
    callback. Until then the state is re-published every
    ``lockstep_republish_period`` s of wall time. Commands stamped for another
    state are ignored (counted). Stamps are integer nanoseconds (k * dt), so the
    echo matches exactly, and the same command sequence gives bit-identical
    ``joint_states``.
    ``realtime``: a steady-clock timer at 1/dt steps the plant with the latest
    valid torque held (zero-order hold), counting missing and late commands and
    skipped timer periods. Before the first command, after a reset, and when no
    valid command arrived for ``command_timeout`` s, the plant brakes
    (``Plant.brake()``: position held exactly).

Nothing raises out of a callback: exceptions are caught, logged and answered
with a brake step. Timers run on the steady clock, so the node never waits for
its own ``/clock`` (do not set ``use_sim_time`` on it).

Executor: rclpy's ``EventsExecutor`` (a 24-30 us dispatch against 110-270 us
for the SingleThreadedExecutor, bench/bench_closed_loop.py), spun with
``spin_once`` in a loop because its ``spin()`` ignores SIGINT in rclpy 7.1.
Publishers and messages are created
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
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from minjerk_interfaces.srv import Reset
from puma_description import load_table

from .plant import PROFILES, Plant, default_urdf_path, load_sim_config
from .stepping import ERROR, MODES, NS, OK, WARN, SimStepper, dt_to_ns

NODE_NAME = "puma_sim"

PARAMETERS = (
    ("profile", "realistic", f"Plant profile of the sim config file: one of {list(PROFILES)}."),
    ("sim_config", "", "Plant-profile file (plain YAML, puma_sim.plant.load_sim_config); "
     "'' = the suite's config/sim.yaml."),
    ("mode", "lockstep", "'lockstep': step once per /effort_command answering the current state "
     "(docs/CONVENTIONS.md); 'realtime': a wall-clock timer at 1/dt, latest torque held."),
    ("dt", 0.001, "Integration step (s); sim time advances by dt per step (a whole number of ns)."),
    ("initial_positions", [0.0] * 6, "Joint positions (rad, sim joint order) at start, at rest."),
    ("command_timeout", 0.1, "realtime: wall time (s) without a valid command before the arm brakes "
     "(position held)."),
    ("lockstep_republish_period", 0.1, "lockstep: wall time (s) after which an unanswered state is "
     "published again (so a late subscriber gets started)."),
    ("diagnostics_period", 1.0, "Wall time (s) between /diagnostics reports."),
    ("clock_period", 0.01, "Sim time (s) between two /clock messages; every /joint_states carries its "
     "exact stamp, so nodes on sim time need no more (a /clock per 1 ms step costs each of them a "
     "dispatch per step)."),
    ("log_throttle_period", 2.0, "Minimum wall time (s) between two log lines of one kind "
     "(rejected commands, limits, faults)."),
    ("gui", False, "Open the PyBullet GUI (needs a display)."),
    ("urdf_path", "", "URDF the plant loads and /robot_description publishes; '' = the installed "
     "puma_description share urdf/puma560.urdf (ament index)."),
    ("table_path", "", "PUMA table (puma_description.load_table); '' = the suite's config/puma560.yaml."),
)

_LEVEL_BYTES = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"parameter {name} must be a positive number of seconds, got {value!r}")
    return float(value)


class PumaSimNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        for name, default, text in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}
        if p["mode"] not in MODES:
            raise ValueError(f"parameter mode must be one of {list(MODES)}, got {p['mode']!r}")
        if p["profile"] not in PROFILES:
            raise ValueError(f"parameter profile must be one of {list(PROFILES)}, got {p['profile']!r}")
        dt = _positive("dt", p["dt"])
        dt_to_ns(dt)
        timeout = _positive("command_timeout", p["command_timeout"])
        republish = _positive("lockstep_republish_period", p["lockstep_republish_period"])
        diag_period = _positive("diagnostics_period", p["diagnostics_period"])
        throttle = _positive("log_throttle_period", p["log_throttle_period"])

        table = load_table(p["table_path"] or None)
        config = load_sim_config(p["sim_config"] or None, p["profile"])
        urdf = p["urdf_path"] or str(default_urdf_path())
        with open(urdf) as f:
            self._urdf_text = f.read()
        self.plant = Plant(table, urdf, config, dt=dt, gui=bool(p["gui"]))
        try:
            self.plant.reset(list(p["initial_positions"]))
        except ValueError as e:
            self.plant.close()
            raise ValueError(f"parameter initial_positions: {e}") from None
        self.stepper = SimStepper(self.plant, p["mode"], command_timeout=timeout,
                                  log=self._log, throttle_period=throttle)
        self.mode = p["mode"]
        self.joint_names = list(self.plant.joint_names)

        # Publishers and messages, created once.
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._js_pub = self.create_publisher(JointState, "joint_states", reliable)
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", QoSProfile(depth=1))
        self._desc_pub = self.create_publisher(String, "robot_description", latched)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", reliable)
        self._js = JointState()
        self._js.name = list(self.joint_names)
        self._stamp = self._js.header.stamp
        self._clock_msg = ClockMsg()
        self._clock_period_ns = dt_to_ns(_positive("clock_period", p["clock_period"]))
        self._next_clock_ns = 0
        self._clock_stamp = self._clock_msg.clock
        self._last_publish = 0.0
        self._last_braking = self.stepper.braking

        self.create_subscription(JointState, "effort_command", self._on_command, reliable)
        self.create_service(Reset, "~/reset", self._on_reset)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "lockstep":
            self._republish_period = republish
            self.create_timer(min(republish, 0.05), self._on_republish_timer, clock=steady)
        else:
            self.create_timer(dt, self._on_tick, clock=steady)
        self.create_timer(diag_period, self._on_diag_timer, clock=steady)

        self._desc_pub.publish(String(data=self._urdf_text))
        self._publish_state(time.monotonic())
        self._publish_diagnostics()
        self.get_logger().info(
            f"{self.mode}, profile {config['profile']}, dt {dt:g} s, joints {self.joint_names}, "
            f"URDF {urdf}; listening on {self.resolve_topic_name('effort_command')}")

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

    def _publish_diagnostics(self) -> None:
        level, message, values = self.stepper.diagnostics(time.monotonic())
        sec, nsec = divmod(self.stepper.stamp_ns, NS)
        status = DiagnosticStatus(level=_LEVEL_BYTES[level], name=f"{self.get_name()}: simulator",
                                  message=message, hardware_id="puma560 (pybullet)",
                                  values=[KeyValue(key=k, value=v) for k, v in values])
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = Time(sec=sec, nanosec=nsec)
        self._diag_pub.publish(arr)
        self._last_braking = self.stepper.braking

    def _after(self, stepped: bool, now: float) -> None:
        if stepped:
            self._publish_state(now)
        if self.stepper.braking != self._last_braking:
            self._publish_diagnostics()

    def _fault(self, where: str, exc: BaseException) -> None:
        """An exception escaped into a callback: log it, brake (one step), keep serving."""
        if not self.context.ok():
            return  # shutting down (SIGINT): publishers are gone, nothing to brake for
        now = time.monotonic()
        try:
            if self.stepper.throttle(("exception", where), now) is not None:
                self.get_logger().error(f"exception in {where}: {exc!r}\n{traceback.format_exc()}")
            self._after(self.stepper.fault(f"exception in {where}: {type(exc).__name__}: {exc}", now), now)
        except Exception as e2:  # noqa: BLE001 - last line of defence
            self.get_logger().error(f"while braking after an exception in {where}: {e2!r}",
                                    throttle_duration_sec=1.0)

    # ------------------------------------------------------------------ callbacks

    def _on_command(self, msg: JointState) -> None:
        try:
            now = time.monotonic()
            s = msg.header.stamp
            self._after(self.stepper.command(msg.name, msg.effort, s.sec * NS + s.nanosec, now), now)
        except Exception as e:  # noqa: BLE001
            self._fault("effort_command callback", e)

    def _on_tick(self) -> None:
        try:
            now = time.monotonic()
            self._after(self.stepper.tick(now), now)
        except Exception as e:  # noqa: BLE001
            self._fault("realtime tick", e)

    def _on_republish_timer(self) -> None:
        try:
            now = time.monotonic()
            if now - self._last_publish >= self._republish_period:
                self._publish_state(now)
        except Exception as e:  # noqa: BLE001
            self._fault("republish timer", e)

    def _on_diag_timer(self) -> None:
        try:
            self._publish_diagnostics()
        except Exception as e:  # noqa: BLE001
            self.get_logger().error(f"diagnostics: {e!r}", throttle_duration_sec=5.0)

    def _on_reset(self, request, response):
        try:
            now = time.monotonic()
            ok, message = self.stepper.reset(list(request.positions), now)
            response.success, response.message = bool(ok), message
            if ok:
                self._publish_state(now)
                self._publish_diagnostics()
        except Exception as e:  # noqa: BLE001
            response.success, response.message = False, f"reset failed: {type(e).__name__}: {e}"
            self._fault("reset service", e)
        return response

    def close(self) -> None:
        self.plant.close()


def main(args=None) -> int:
    rclpy.init(args=args)
    try:
        node = PumaSimNode()
    except (ValueError, OSError, ParameterException) as e:
        rclpy.logging.get_logger(NODE_NAME).fatal(f"cannot start: {e}")
        rclpy.try_shutdown()
        return 2
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            try:
                # spin_once in a loop: EventsExecutor.spin() (rclpy 7.1) does not return on SIGINT.
                executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                break
            except Exception as e:  # noqa: BLE001 - from the executor itself, not our callbacks
                if not rclpy.ok():
                    break  # e.g. a message taken while SIGINT shuts the context down
                node._fault("executor", e)
    finally:
        executor.shutdown()
        node.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
