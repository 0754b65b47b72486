"""``./minjerk reproduce`` (what ``make demo`` runs): the paper's Section 6 experiment.

Brings the suite up (simulator, controller, planner as processes), then for
each kind: resets the arm to the start pose, plans T = 1.8 s with the planner
core, executes it as an ExecuteTrajectory goal of the computed-torque/PID
controller, stamped to start a fixed sim-time delay after the reset state's stamp
(protocol 2 of CONTRACTS.md, so every motion starts on a known tick), and records every
topic. The per-joint statistics are the ones the controller reports in the goal's
result; the recorded error stream adds only what the controller does not
measure (joint 2 in the first and last 20 % of the motion and in the hold, and
Figure 5). ``results.json`` records the parameters each node runs with, asked
from the nodes (rcl_interfaces GetParameters). SIGINT/SIGTERM stop the run
between two ticks: the running goal is canceled and the results of the motions
already done are written. Writes the paper's Figures 1-5, ``results.json``,
``results.csv`` and an MCAP recording, prints the table, and says whether the
paper's claim held on this plant.

``--in-process`` runs the same motions through the same cores in lockstep in this
process (:mod:`.inprocess`, no DDS, no recording) and writes the same files with the
same numbers; ``--study section5`` runs the closed-loop study of :mod:`.study`.
"""
from __future__ import annotations

import csv
import json
import os
import pathlib
import random
import sys
import time

import numpy as np


KINDS = ("minmax_jerk", "min_energy", "cartesian_triangular", "cartesian_constant_velocity")
LABELS = {
    "minmax_jerk": "by minimizing max |u| (minmax_jerk)",
    "min_energy": "by minimizing ∫u² dt (min_energy)",
    "cartesian_triangular": "cartesian triangular acceleration profile",
    "cartesian_constant_velocity": "simple cartesian straight line (constant velocity)",
}
STYLES = {"minmax_jerk": "-", "min_energy": "--", "cartesian_triangular": "-.", "cartesian_constant_velocity": ":"}
JOINT = 1  # joint 2, the paper's representative joint
# Fraction of T at each end that counts as "the start" and "the end" of a motion.
END_WINDOW = 0.2
# Each motion starts this long (sim time) after its reset state's stamp, so that the
# in-process run (which stamps the same) starts it on the same tick: the held arm drifts
# within an encoder count, so another start tick gives other numbers. The observer takes
# every tick of four 1 kHz topics and can lag the lockstep loop by up to its queue depth
# (1000 messages: 1 s of sim time), and the goal must reach the controller before its
# start tick; one that comes too late is refused (OLD_HEADER_TIMESTAMP) and the motion is
# tried again from a new reset, up to START_ATTEMPTS times.
START_DELAY_NS = 3_000_000_000
START_ATTEMPTS = 3
SIM_TICK_NS = 1_000_000
NODES = ("puma_sim", "ct_pid_controller", "minjerk_planner")
# The paper's constant-velocity baseline is infeasible by design (its velocity steps are
# acceleration impulses); the controller refuses such goals unless told not to check
# those limits. Set for that motion only, restored after it, recorded in its results.
BASELINE_OVERRIDES = {"cartesian_constant_velocity": {"ct_pid_controller": {"limit_checks": ["position"]}}}


class Interrupted(Exception):
    """SIGINT/SIGTERM arrived; the run stops between two ticks."""


def __getattr__(name):
    # The PUMA's Section 6 configuration ("right up flip": the one right-arm configuration whose
    # whole line is within the joint limits) lives in its robot file's demo.
    if name == "CONFIGURATION":
        return demo(None).configuration
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _robot(table):
    from puma_description.robot import load_robot

    # a robot file's demo, or (a bare PUMA table, as the benches pass it) the PUMA's
    return table if getattr(table, "demo", None) else load_robot("puma560")


def demo(table):
    """The robot's demo move (minjerk_planner.ik.demo_move): the PUMA's is the paper's Section 6."""
    from minjerk_planner.ik import demo_move

    return demo_move(_robot(table))


def start_joints(table):
    return demo(table).start_joints


class Session:
    """The in-process side: service clients, the recorder, the error stream."""

    TOPICS = (
        ("/joint_states", "sensor_msgs.msg", "JointState"),
        ("/effort_command", "sensor_msgs.msg", "JointState"),
        ("/clock", "rosgraph_msgs.msg", "Clock"),
        ("/robot_description", "std_msgs.msg", "String"),
        ("/ct_pid_controller/joint_trajectory", "trajectory_msgs.msg", "JointTrajectory"),
        ("/ct_pid_controller/execute_trajectory/_action/status", "action_msgs.msg", "GoalStatusArray"),
        ("/ct_pid_controller/tracking_error", "minjerk_interfaces.msg", "TrackingError"),
        ("/ct_pid_controller/motion_summary", "minjerk_interfaces.msg", "MotionSummary"),
        ("/diagnostics", "diagnostic_msgs.msg", "DiagnosticArray"),
        ("/rosout", "rcl_interfaces.msg", "Log"),
        ("/parameter_events", "rcl_interfaces.msg", "ParameterEvent"),
    )

    #: the goals this session sends, written into the recording as they are sent
    GOAL_TOPIC = "/minjerk_reproduce/goal_trajectory"

    def __init__(self, recorder, stop=None):
        import importlib

        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message

        from minjerk_common import names
        from minjerk_common.stamps import to_ns
        from minjerk_interfaces.msg import MotionSummary, TrackingError
        from minjerk_interfaces.srv import PlanMotion, Reset

        from .recording import type_name_of

        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node("minjerk_reproduce")
        from rclpy.experimental import EventsExecutor

        # A tenth of the SingleThreadedExecutor's dispatch cost: this observer takes every tick.
        self.executor = EventsExecutor()
        self.executor.add_node(self.node)
        self.recorder = recorder
        self.stop = stop
        self.errors: list = []  # (stamp, trajectory_time, e (6,), tau (6,), saturated (6,))
        self.summaries: list = []
        self.last_stamp = -1.0
        self.last_stamp_ns = -1
        self.last_actual = None  # actual positions of the newest tracking error
        # As deep as the controller's tracking_error writer (10 s at 1 kHz): a reader that falls
        # behind under load keeps only its depth's newest samples.
        deep = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._subs = []
        needed = ("/ct_pid_controller/tracking_error", "/ct_pid_controller/motion_summary")
        for topic, module, name in self.TOPICS:
            if recorder is None and topic not in needed:
                continue  # not recording: take only what the metrics need
            cls = getattr(importlib.import_module(module), name)
            if recorder is not None:
                recorder.add_topic(topic, type_name_of(cls))
            qos = latched if topic == "/robot_description" else deep

            def cb(data, topic=topic):
                now = time.time_ns()
                if self.recorder is not None:
                    self.recorder.write(topic, data, now)
                if topic == "/ct_pid_controller/tracking_error":
                    m = deserialize_message(data, TrackingError)
                    stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
                    self.last_stamp, self.last_stamp_ns = stamp, to_ns(m.header.stamp)
                    self.last_actual = m.actual_position
                    self.errors.append((stamp, m.trajectory_time, np.array(m.position_error),
                                        np.array(m.commanded_effort), np.array(m.saturated, bool)))
                elif topic == "/ct_pid_controller/motion_summary":
                    self.summaries.append(deserialize_message(data, MotionSummary))

            self._subs.append(self.node.create_subscription(cls, topic, cb, qos, raw=True))
        if recorder is not None:
            from trajectory_msgs.msg import JointTrajectory

            recorder.add_topic(self.GOAL_TOPIC, type_name_of(JointTrajectory))
        from rclpy.action import ActionClient

        from minjerk_interfaces.action import ExecuteTrajectory

        from .actions import service_client

        self.reset_cli = service_client(self.node, Reset, names.SIM_RESET)
        self.plan_cli = service_client(self.node, PlanMotion, names.PLAN_MOTION)
        self.action = ActionClient(self.node, ExecuteTrajectory, names.EXECUTE_TRAJECTORY)
        self.PlanMotion, self.Reset, self.ExecuteTrajectory = PlanMotion, Reset, ExecuteTrajectory
        self.running = None  # the GoalRun in progress

    def spin_until(self, predicate, timeout, what, bringup=None):
        from . import actions

        try:
            actions.spin_until(self._spin, predicate, timeout, what, lambda: self._alive(bringup))
        except actions.NoAnswer:
            raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}") from None

    def _spin(self, timeout):
        self.executor.spin_once(timeout_sec=timeout)

    def _alive(self, bringup):
        if self.stop is not None and self.stop.is_set():
            raise Interrupted()
        if bringup is not None and bringup.dead() is not None:
            from .bringup import why

            raise RuntimeError(why(bringup.dead()))

    def call(self, client, request, timeout, bringup):
        """One request, one wait (idempotent requests only: the response path is proven
        by the first reset after start-up, see ``wait_ready``)."""
        from . import actions

        try:
            return actions.call_once(self._spin, client, request, timeout, lambda: self._alive(bringup))
        except actions.NoAnswer as e:
            raise TimeoutError(str(e)) from None

    def call_idempotent(self, client, request, timeout, bringup):
        """A request that may be sent twice (parameter get/list/set of the same values)."""
        from . import actions

        try:
            return actions.call_idempotent(self._spin, client, request, timeout, lambda: self._alive(bringup))
        except actions.NoAnswer as e:
            raise TimeoutError(str(e)) from None

    def wait_ready(self, bringup, timeout=60):
        """Until the sim, the controller's action server and the planner are up and the
        controller ticks."""
        self.spin_until(lambda: self.reset_cli.service_is_ready() and self.action.server_is_ready()
                        and self.last_stamp >= 0, timeout, "the simulator, controller and planner", bringup)

    def execute(self, request, bringup, timeout=30):
        """PlanMotion with execute through the planner (it sends the goal and answers once the
        controller accepted or refused it): one request, after the idempotent probe."""
        from . import actions

        alive = lambda: self._alive(bringup)  # noqa: E731
        try:
            actions.await_service(self._spin, self.plan_cli, timeout, probe=actions.plan_probe(), alive=alive)
            request.execute = True
            return actions.call_once(self._spin, self.plan_cli, request, timeout, alive)
        except actions.NoAnswer as e:
            raise TimeoutError(str(e)) from None

    def execute_goal(self, trajectory, kind, bringup, timeout):
        """Send ``trajectory`` as one ExecuteTrajectory goal and wait for its result: the
        GoalRun (error code, error string, the motion's statistics). Never sent twice."""
        from . import actions

        if self.recorder is not None:
            from rclpy.serialization import serialize_message

            self.recorder.write(self.GOAL_TOPIC, serialize_message(trajectory), time.time_ns())
        alive = lambda: self._alive(bringup)  # noqa: E731
        try:
            run = actions.send_goal(self.action, self.ExecuteTrajectory.Goal(trajectory=trajectory, kind=kind),
                                    self._spin, 30, alive)
            self.running = run
            if run.accepted_by_server:
                actions.wait_result(run, self._spin, timeout, alive)
        except actions.NoAnswer as e:
            raise TimeoutError(str(e)) from None
        self.running = None
        return run

    def cancel_running(self):
        from . import actions

        if self.running is not None:
            actions.cancel(self.running, self._spin, 3.0)
            self.running = None

    def set_parameters(self, node_name, values: dict, bringup=None, timeout=10.0) -> None:
        """Set parameters of a running node through its SetParameters service; RuntimeError
        with the node's reason if it refuses one."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        from minjerk_common.names import parameter_service

        cli = self.node.create_client(SetParameters, parameter_service(node_name, "set"))
        try:
            self.spin_until(cli.service_is_ready, timeout, f"{node_name}'s set_parameters", bringup)
            req = SetParameters.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                                    for k, v in values.items()])
            results = self.call_idempotent(cli, req, timeout, bringup).results
        finally:
            self.node.destroy_client(cli)
        refused = [f"{k}: {r.reason}" for k, r in zip(values, results) if not r.successful]
        if refused:
            raise RuntimeError(f"{node_name} refused " + "; ".join(refused))

    def node_parameters(self, node_name, bringup=None, timeout=10.0) -> dict:
        """Every parameter ``node_name`` runs with, asked from the node itself."""
        from rcl_interfaces.srv import GetParameters, ListParameters
        from rclpy.parameter import parameter_value_to_python

        from minjerk_common.names import parameter_service

        lc = self.node.create_client(ListParameters, parameter_service(node_name, "list"))
        gc = self.node.create_client(GetParameters, parameter_service(node_name, "get"))
        try:
            self.spin_until(lambda: lc.service_is_ready() and gc.service_is_ready(), timeout,
                            f"the parameter services of {node_name}", bringup)
            listed = self.call_idempotent(lc, ListParameters.Request(), timeout, bringup).result.names
            wanted = sorted(n for n in listed if n not in ("start_type_description_service",))
            values = self.call_idempotent(gc, GetParameters.Request(names=wanted), timeout, bringup).values
            if len(values) != len(wanted):
                # rclpy answers nothing at all if one of the names is declared but not set:
                # ask one by one, and record those as None
                values = []
                for name in wanted:
                    one = self.call_idempotent(gc, GetParameters.Request(names=[name]), timeout, bringup).values
                    values.append(one[0] if one else None)
        finally:
            self.node.destroy_client(lc)
            self.node.destroy_client(gc)
        out = {}
        for name, v in zip(wanted, values):
            py = None if v is None else parameter_value_to_python(v)
            out[name] = list(py) if isinstance(py, (list, tuple)) or hasattr(py, "tolist") else py
        return out

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_kind(s: Session, kind, q0, args, bringup, log, planned=None):
    """Reset to the start, plan ``kind`` with the core (unless ``planned`` is given), execute
    it as one goal stamped to start START_DELAY_NS after the reset state, hold; returns the
    response-like plan, the result's MotionSummary, its error window and the end time."""
    from minjerk_common.stamps import set_ns
    from minjerk_planner.node import to_joint_trajectory

    from . import actions
    from .common import load_robot_arg

    overrides = BASELINE_OVERRIDES.get(kind, {})
    # Set before the reset: parameter calls take wall time while the loop runs, and the
    # goal's start stamp is fixed relative to the reset.
    before = {n: {k: s.node_parameters(n, bringup)[k] for k in v} for n, v in overrides.items()}
    for n, v in overrides.items():
        s.set_parameters(n, v, bringup)
    if planned is None:
        planned = plan_kind(kind, q0, args, load_robot_arg(args))
    traj = to_joint_trajectory(planned, planned.joint_names)
    try:
        for attempt in range(1, START_ATTEMPTS + 1):
            req = s.Reset.Request(positions=q0.tolist())
            r = s.call(s.reset_cli, req, 20, bringup)
            if not r.success:
                raise RuntimeError(f"/puma_sim/reset refused the start pose: {r.message}")
            reset_ns = reset_stamp_ns(r.message)
            # The controller has taken the reset state once its answer to it is in the stream
            # (a goal offered before that would start from the old hold).
            s.spin_until(lambda: s.last_stamp_ns >= reset_ns, 30, "the controller to see the reset", bringup)
            first_error = len(s.errors)
            set_ns(traj.header.stamp, reset_ns + START_DELAY_NS)
            run = s.execute_goal(traj, kind, bringup, 60 + 30 * planned.duration)
            if run.error_code != s.ExecuteTrajectory.Result.OLD_HEADER_TIMESTAMP or attempt == START_ATTEMPTS:
                break
            log(f"  {kind}: the goal reached the controller after its start ({run.describe()}); "
                f"again from a new reset ({attempt + 1} of {START_ATTEMPTS})")
    finally:
        for n, v in before.items():
            s.set_parameters(n, v, bringup)
    if run.error_code != s.ExecuteTrajectory.Result.SUCCESSFUL:
        raise RuntimeError(f"{kind}: {run.describe()}")
    summary = run.result.summary
    t_end = summary.header.stamp.sec + 1e-9 * summary.header.stamp.nanosec
    s.spin_until(lambda: s.last_stamp >= t_end + args.hold, 60, f"the {args.hold} s hold after {kind}", bringup)
    window = s.errors[first_error:]
    log(f"  {kind:<28} T = {planned.duration:.3f} s (T_min {planned.t_min:.3f} s), goal {run.goal_id} "
        f"{actions.error_code_name(run.error_code)}, max|e2| while moving {1e3 * summary.max_abs_error[JOINT]:.3f} mrad")
    return planned, summary, window, t_end


def reset_stamp_ns(message: str) -> int:
    """The reset state's stamp (ns) from /puma_sim/reset's answer ("..., t = 12.345000 s");
    stamps are whole ticks of SIM_TICK_NS, so the microseconds it prints are exact."""
    import re

    m = re.search(r"t = (\d+)\.(\d{6}) s", message)
    if m is None:
        raise RuntimeError(f"cannot read the reset's sim time from /puma_sim/reset's answer {message!r}")
    ns = int(m.group(1)) * 1_000_000_000 + int(m.group(2)) * 1000
    return round(ns / SIM_TICK_NS) * SIM_TICK_NS


def plan_kind(kind, q0, args, table):
    from minjerk_planner.planning import MotionRequest, plan

    d = demo(table)
    return plan(MotionRequest(start_joints=q0, kind=kind, sample_period=args.dt, goal_pose=d.goal_pose,
                              goal_joints=d.goal_joints, duration=args.duration or d.duration,
                              configuration=d.configuration), _robot(table))


def metrics(kind, planned, summary, window, args):
    """One kind's numbers: the plan's (T_min, jerk), the controller's statistics from the
    goal's result, and from the error stream only what the controller does not measure."""
    stamps = np.array([w[0] for w in window])
    ttraj = np.array([w[1] for w in window])
    e = np.array([w[2] for w in window])
    moving = ttraj >= 0
    t0 = stamps[moving][0] if moving.any() else stamps[0]
    # The windows in whole ns since the start: float differences of absolute stamps put
    # the tick at exactly T (or T + hold) on either side depending on the absolute time.
    rel_ns = np.round((stamps - t0) * 1e9).astype(np.int64)
    rel = rel_ns * 1e-9  # time since the motion started (s)
    T = planned.duration
    e2 = e[:, JOINT]
    j2 = planned.qddd[:, JOINT]
    tt = planned.time
    T_ns, end_ns = round(T * 1e9), round((T + args.hold) * 1e9)
    hold = (rel_ns > T_ns) & (rel_ns <= end_ns)
    start_w = (rel_ns >= 0) & (rel_ns <= round(END_WINDOW * T * 1e9))
    end_w = (rel_ns >= round((1 - END_WINDOW) * T * 1e9)) & (rel_ns <= end_ns)
    return {
        "kind": kind,
        "t_min": float(planned.t_min),
        "t_min_per_joint": planned.t_min_per_joint.tolist(),
        "duration": float(T),
        "configuration": planned.configuration,
        "peak_jerk_joint2": float(planned.peak_jerk[JOINT]),
        "jerk_energy_joint2": float(np.sum((j2[1:] ** 2 + j2[:-1] ** 2) / 2 * np.diff(tt))),
        # the controller's statistics over the motion (the goal's result)
        "max_abs_error_joint2": float(summary.max_abs_error[JOINT]),
        "rms_error_joint2": float(summary.rms_error[JOINT]),
        "max_abs_error": [float(x) for x in summary.max_abs_error],
        "peak_torque": [float(x) for x in summary.peak_effort],
        "saturations": int(sum(summary.saturation_count)),
        # from the error stream: what the controller does not report
        "max_abs_error_joint2_start": float(np.abs(e2[start_w]).max()),
        "max_abs_error_joint2_end": float(np.abs(e2[end_w]).max()),
        "max_abs_error_joint2_hold": float(np.abs(e2[hold]).max()) if hold.any() else None,
        "summary": {
            "goal_id": summary.goal_id, "outcome": summary.outcome, "error_code": int(summary.error_code),
            "samples": int(summary.samples), "max_abs_error": list(summary.max_abs_error),
            "rms_error": list(summary.rms_error), "peak_effort": list(summary.peak_effort),
            "saturation_count": [int(x) for x in summary.saturation_count],
        },
        "parameter_overrides": BASELINE_OVERRIDES.get(kind, {}),
        "statistics_window": "the motion (the controller's ExecuteTrajectory result)",
        "end_window": f"the last {END_WINDOW:.0%} of the motion and the {args.hold} s hold after it",
        "recorded_ticks": int(moving.sum()),
        "_series": (rel, e2),
    }


def figures(out: pathlib.Path, plans: dict, results: dict) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = {}
    specs = [
        ("fig1_position.png", "Figure 1: joint 2 position (relative to its start)", "position (rad)",
         lambda p: p.q[:, JOINT] - p.q[0, JOINT]),
        ("fig2_velocity.png", "Figure 2: joint 2 velocity", "velocity (rad/s)", lambda p: p.qd[:, JOINT]),
        ("fig3_acceleration.png", "Figure 3: joint 2 acceleration", "acceleration (rad/s²)",
         lambda p: p.qdd[:, JOINT]),
        ("fig4_jerk.png", "Figure 4: joint 2 jerk", "jerk (rad/s³)", lambda p: p.qddd[:, JOINT]),
    ]
    for fname, title, ylabel, f in specs:
        fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
        finite_peaks = []
        for kind, p in plans.items():
            y = f(p)
            ax.plot(p.time, y, STYLES[kind], label=LABELS[kind], lw=1.4)
            if kind != "cartesian_constant_velocity":
                finite_peaks.append(np.abs(y).max())
        if fname.startswith(("fig3", "fig4")) and "cartesian_constant_velocity" in plans and finite_peaks:
            # The constant-speed line's impulses would flatten every other curve.
            lim = 1.6 * max(finite_peaks)
            ax.set_ylim(-lim, lim)
            peak = np.abs(f(plans["cartesian_constant_velocity"])).max()
            ax.annotate(f"constant velocity: impulses of ±{peak:.3g} at the ends (off scale)",
                        xy=(0.02, 0.03), xycoords="axes fraction", fontsize=7)
        made[fname] = _finish(fig, ax, title, "time (s)", ylabel, out / fname)
    smooth = [k for k in results if k != "cartesian_constant_velocity"]
    zoom = bool(smooth) and len(smooth) < len(results)
    fig, axes = plt.subplots(2 if zoom else 1, 1, figsize=(7, 6.4 if zoom else 4.2), dpi=110, squeeze=False)
    ax = axes[0, 0]
    t_last = max(r["_series"][0].max() for r in results.values())
    for kind, r in results.items():
        rel, e2 = r["_series"]
        ax.plot(rel, 1e3 * e2, STYLES[kind], label=LABELS[kind], lw=1.2)
        if zoom and kind in smooth:
            axes[1, 0].plot(rel, 1e3 * e2, STYLES[kind], lw=1.2)
    for a in axes[:, 0]:
        a.axvline(0.0, color="0.7", lw=0.8)
        a.set_xlim(-0.1, t_last)
    if zoom:
        z = axes[1, 0]
        z.set_title("the smooth trajectories, zoomed", fontsize=9)
        z.set_xlabel("time since the motion started (s)")
        z.set_ylabel("position error (mrad)")
        z.grid(True, lw=0.4, alpha=0.6)
    made["fig5_error.png"] = _finish(fig, ax, "Figure 5: joint 2 on-line position error (computed torque/PID)",
                                     "time since the motion started (s)", "position error (mrad)",
                                     out / "fig5_error.png")
    return made


def _finish(fig, ax, title, xlabel, ylabel, path):
    import matplotlib.pyplot as plt

    ax.set_title(title, fontsize=10)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    curves = [line.get_label() for line in ax.get_lines() if not line.get_label().startswith("_")]
    plt.close(fig)
    return {"curves": curves}


def claim_held(results: dict) -> bool | None:
    """The paper's claim on this run: both optimal trajectories' joint-2 errors below the
    constant-velocity line's, over the motion and in its first and last 20 %; None when
    the run lacks the kinds to compare."""
    cv = results.get("cartesian_constant_velocity")
    opt = [k for k in ("minmax_jerk", "min_energy") if k in results]
    if not (cv and opt):
        return None
    return all(results[k][key] < cv[key] for k in opt
               for key in ("max_abs_error_joint2", "max_abs_error_joint2_start", "max_abs_error_joint2_end"))


def verdict(results: dict) -> list[str]:
    """Did the paper's claim hold on this plant? Plain sentences with the numbers."""
    lines = []
    cv = results.get("cartesian_constant_velocity")
    opt = [k for k in ("minmax_jerk", "min_energy") if k in results]
    mm = lambda k, key: 1e3 * results[k][key]  # noqa: E731  (mrad)
    if cv and opt:
        held_all = all(results[k]["max_abs_error_joint2"] < cv["max_abs_error_joint2"] for k in opt)
        held_ends = all(results[k]["max_abs_error_joint2_start"] < cv["max_abs_error_joint2_start"]
                        and results[k]["max_abs_error_joint2_end"] < cv["max_abs_error_joint2_end"] for k in opt)
        lines.append(
            ("HELD" if claim_held(results) else "DID NOT HOLD")
            + ": the optimal trajectories' joint-2 errors are "
            + ("below" if held_all else "not all below")
            + " the constant-velocity line's ("
            + ", ".join(f"{k} {mm(k, 'max_abs_error_joint2'):.3f}" for k in opt)
            + f" vs {mm('cartesian_constant_velocity', 'max_abs_error_joint2'):.3f} mrad max |e|)"
            + (", also in the first and last 20% of the motion ("
               if held_ends else "; at the ends ")
            + "start "
            + ", ".join(f"{mm(k, 'max_abs_error_joint2_start'):.3f}" for k in opt)
            + f" vs {mm('cartesian_constant_velocity', 'max_abs_error_joint2_start'):.3f}; end "
            + ", ".join(f"{mm(k, 'max_abs_error_joint2_end'):.3f}" for k in opt)
            + f" vs {mm('cartesian_constant_velocity', 'max_abs_error_joint2_end'):.3f} mrad"
            + (")." if held_ends else ".")
        )
    tri = results.get("cartesian_triangular")
    if tri and opt:
        best = min(results[k]["max_abs_error_joint2"] for k in opt)
        ratio = tri["max_abs_error_joint2"] / best
        cvr = (f"; the constant-velocity line's is {cv['max_abs_error_joint2'] / best:.1f}x" if cv else "")
        lines.append(
            f"Triangular profile: max |e2| {1e3 * tri['max_abs_error_joint2']:.3f} mrad, {ratio:.2f}x the best "
            f"optimal trajectory's{cvr}. "
            + ("'Very satisfactory' holds: it stays close to the optimal ones."
               if ratio < 2.0 else "It is clearly worse than the optimal ones on this plant.")
        )
    return lines


def print_table(results: dict, log):
    log("")
    log(f"{'kind':<28} {'T_min':>6} {'T':>5} {'peak|j2|':>10} {'∫j2²dt':>10} {'max|e2|':>9} {'RMS e2':>8} "
        f"{'max|e| all':>10} {'peak|τ|':>8} {'sat':>5}")
    # sat: saturated joint-ticks (one tick counts once per saturated joint)
    log(f"{'':<28} {'(s)':>6} {'(s)':>5} {'(rad/s³)':>10} {'(rad²/s⁵)':>10} {'(mrad)':>9} {'(mrad)':>8} "
        f"{'(mrad)':>10} {'(N m)':>8} {'(j-t)':>5}")
    for k, r in results.items():
        log(f"{k:<28} {r['t_min']:>6.3f} {r['duration']:>5.2f} {r['peak_jerk_joint2']:>10.4g} "
            f"{r['jerk_energy_joint2']:>10.4g} {1e3 * r['max_abs_error_joint2']:>9.4f} "
            f"{1e3 * r['rms_error_joint2']:>8.4f} {1e3 * max(r['max_abs_error']):>10.4f} "
            f"{max(r['peak_torque']):>8.2f} {r['saturations']:>5d}")


def settings(args, parameters: dict) -> dict:
    """The run's settings; ``parameters``: what each node reported it runs with."""
    from puma_sim.plant import load_sim_config

    from .common import load_robot_arg

    robot = load_robot_arg(args)
    d = demo(robot)
    pnoa = lambda v: None if v is None else dict(zip("pnoa", (np.asarray(x).tolist() for x in v)))  # noqa: E731

    profile = parameters.get("puma_sim", {}).get("profile", args.plant)
    sim_config = parameters.get("puma_sim", {}).get("sim_config") or None  # '' = the suite's
    engine = "in-process" if getattr(args, "in_process", False) else "ros graph"
    return {"plant": load_sim_config(sim_config, profile), "parameters": parameters, "mode": "lockstep",
            "engine": engine, "sample_period": args.dt, "hold": args.hold, "configuration": d.configuration,
            "start_delay_s": START_DELAY_NS * 1e-9, "start_stamp": "the reset state's stamp + start_delay_s",
            "robot": {"name": robot.name, "file": robot.source, "joints": list(robot.joint_names), "ik": robot.ik},
            "start": pnoa(d.start_pose), "start_joints": d.start_joints.tolist(), "goal": pnoa(d.goal_pose),
            "goal_joints": None if d.goal_joints is None else d.goal_joints.tolist()}


def _move_name(robot) -> str:
    return "Section 6 move" if robot.name == "puma560" else f"{robot.name}'s demo move"


def _checked_args(args):
    """(kinds, out) or None after saying what is wrong."""
    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        print(f"minjerk reproduce: unknown kind(s) {bad}; known: {', '.join(KINDS)}", file=sys.stderr)
        return None
    if args.plant not in ("ideal", "realistic"):
        print(f"minjerk reproduce: --plant must be ideal or realistic, got {args.plant!r}", file=sys.stderr)
        return None
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    return kinds, out


def run_in_process(args) -> int:
    """``--in-process``: the same motions through the same cores, called in lockstep in this
    process (:mod:`.inprocess`); the same results.json/.csv and figures, no recording."""
    from .inprocess import run_experiment

    checked = _checked_args(args)
    if checked is None:
        return 2
    kinds, out = checked
    t_wall = time.monotonic()

    def log(msg=""):
        print(msg, flush=True)

    from .common import load_robot_arg

    robot = load_robot_arg(args)
    args.duration = args.duration or demo(robot).duration
    log(f"minjerk reproduce --in-process: robot {robot.describe()}")
    log(f"minjerk reproduce --in-process: {_move_name(robot)}, T = {args.duration} s, plant {args.plant}, "
        f"lockstep, out {out}/")
    try:
        r = run_experiment(kinds, args.duration, args.plant, args.dt, args.hold, log=log, robot=robot)
    except KeyboardInterrupt:
        log("minjerk reproduce --in-process: interrupted; nothing written")
        return 130
    except (RuntimeError, ValueError) as e:
        log(f"minjerk reproduce --in-process: FAILED: {e}")
        return 1
    t = r["timing"]
    log(f"simulated {t['simulated_s']:.3f} s in {t['run_wall_s']:.2f} s wall: {t['realtime_factor']:.1f}x real time "
        f"({t['realtime_factor_cpu']:.1f}x over CPU time; start-up {t['startup_wall_s']:.2f} s apart)")
    doc = write_results(out, r["kinds"], r["plans"], r["settings"]["parameters"], args, None, t_wall, None, None,
                        log, timing=t)
    return 0 if doc else 1


def run(args) -> int:
    if getattr(args, "study", None):
        from . import study

        return study.main_args(args)
    if getattr(args, "in_process", False):
        return run_in_process(args)
    from minjerk_common.spin import install_stop

    from .bringup import Bringup
    from .common import load_robot_arg
    from .recording import McapRecorder

    checked = _checked_args(args)
    if checked is None:
        return 2
    kinds, out = checked
    if "ROS_DOMAIN_ID" not in os.environ:
        # A private graph: never disturb (or get disturbed by) a bringup already running.
        os.environ["ROS_DOMAIN_ID"] = str(random.randint(1, 100))
    t_wall = time.monotonic()
    stop = install_stop()

    def log(msg=""):
        print(msg, flush=True)

    table = load_robot_arg(args)
    d = demo(table)
    q0 = d.start_joints
    args.duration = args.duration or d.duration
    log(f"minjerk reproduce: robot {table.describe()}")
    log(f"minjerk reproduce: {_move_name(table)}, T = {args.duration} s, plant {args.plant}, lockstep, "
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, out {out}/")
    conf = f" ({d.configuration})" if d.configuration else ""
    log(f"start joints{conf}: " + ", ".join(f"{np.rad2deg(x):.2f}" for x in q0) + " deg")
    recorder = McapRecorder(out / "recording.mcap")
    recorder.add_metadata("minjerk", {"robot": table.name, "robot_file": table.source,
                                      "joints": ",".join(table.joint_names), "ik": table.ik,
                                      "plant": args.plant, "kinds": ",".join(kinds)})
    bringup = Bringup(plant=args.plant, mode="lockstep", log_dir=str(out / "logs"), echo=sys.stdout, robot=table)
    session = None
    results, plans, parameters = {}, {}, {}
    failed, interrupted = None, None
    try:
        log("bringing the suite up:")
        bringup.start()
        session = Session(recorder, stop=stop)
        session.wait_ready(bringup)
        parameters = {n: session.node_parameters(n, bringup) for n in NODES}
        log(f"up after {time.monotonic() - t_wall:.1f} s; running {len(kinds)} motions:")
        for kind in kinds:
            planned = plan_kind(kind, q0, args, table)
            _, summary, window, _t_end = run_kind(session, kind, q0, args, bringup, log, planned=planned)
            plans[kind] = planned
            results[kind] = metrics(kind, planned, summary, window, args)
    except Interrupted:
        import signal

        interrupted = signal.Signals(stop.signal).name if stop.signal else "a signal"
        log(f"minjerk reproduce: interrupted by {interrupted} after {len(results)} of {len(kinds)} motions; "
            "writing the results of those")
        if session is not None:
            session.cancel_running()
    except (TimeoutError, RuntimeError) as e:
        failed = str(e)
        log(f"minjerk reproduce: FAILED: {e}")
    except Exception as e:  # noqa: BLE001 - a bug: say it in one line, keep what was done
        failed = f"internal error: {type(e).__name__}: {e}"
        log(f"minjerk reproduce: FAILED: {failed}")
    finally:
        if session is not None:
            session.close()
        bringup.stop()
        recorder.close()
    if failed is not None and not results:
        return 1
    if not results:
        return 128 + (stop.signal or 2)
    write_results(out, results, plans, parameters, args, recorder, t_wall, interrupted, failed, log)
    if interrupted:
        return 128 + (stop.signal or 2)
    if failed:
        return 1
    return 0  # the verdict is a finding, not a failure: results.json's "held" carries it


def write_results(out, results, plans, parameters, args, recorder, t_wall, interrupted, failed, log,
                  timing=None) -> dict:
    made = figures(out, plans, results)
    claim = verdict(results)
    for r in results.values():
        r.pop("_series")
    doc = {"kinds": results, "claim": claim, "held": claim_held(results), "figures": made,
           "settings": settings(args, parameters),
           "recording": None if recorder is None else {"file": "recording.mcap", "messages": recorder.count},
           "complete": not (interrupted or failed), "interrupted_by": interrupted, "failure": failed,
           "wall_time_s": time.monotonic() - t_wall}
    if timing is not None:
        doc["timing"] = timing
    (out / "results.json").write_text(json.dumps(doc, indent=2, default=float))
    cols = ["kind", "t_min", "duration", "peak_jerk_joint2", "jerk_energy_joint2", "max_abs_error_joint2",
            "rms_error_joint2", "max_abs_error_joint2_start", "max_abs_error_joint2_end",
            "max_abs_error_max", "peak_torque_max", "saturations"]
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for k, r in results.items():
            w.writerow([k] + [f"{r[c]:.9g}" for c in cols[1:9]]
                       + [f"{max(r['max_abs_error']):.9g}", f"{max(r['peak_torque']):.9g}", r["saturations"]])
    print_table(results, log)
    log("")
    for line in claim:
        log(line)
    log("")
    rec = "" if recorder is None else f", recording.mcap ({recorder.count} messages)"
    log(f"wrote {', '.join(sorted(made))}, results.json, results.csv{rec} to {out}/ in "
        f"{time.monotonic() - t_wall:.1f} s")
    return doc
