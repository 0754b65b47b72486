"""``./minjerk reproduce`` (what ``make demo`` runs): the paper's Section 6 experiment.

Brings the suite up (simulator, controller, planner as processes), then for
each kind: resets the arm to the start pose, plans T = 1.8 s through the real
planner service, executes it under the computed-torque/PID controller, and
records every topic. Writes the paper's Figures 1-5, ``results.json``,
``results.csv`` and an MCAP recording, prints the table, and says whether the
paper's claim held on this plant.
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

from .common import PAPER_GOAL, PAPER_START

KINDS = ("minmax_jerk", "min_energy", "cartesian_triangular", "cartesian_constant_velocity")
LABELS = {
    "minmax_jerk": "by minimizing max |u| (minmax_jerk)",
    "min_energy": "by minimizing ∫u² dt (min_energy)",
    "cartesian_triangular": "cartesian triangular acceleration profile",
    "cartesian_constant_velocity": "simple cartesian straight line (constant velocity)",
}
STYLES = {"minmax_jerk": "-", "min_energy": "--", "cartesian_triangular": "-.", "cartesian_constant_velocity": ":"}
# The one right-arm configuration whose whole Section 6 line is within the joint limits.
CONFIGURATION = "right up flip"
JOINT = 1  # joint 2, the paper's representative joint
# Fraction of T at each end that counts as "the start" and "the end" of a motion.
END_WINDOW = 0.2


def start_joints(table):
    from minjerk_planner import kinematics

    T = kinematics.pose_from_pnoa(*(PAPER_START[k] for k in "pnoa"))
    q, _ = kinematics.ikine(T, table, configuration=CONFIGURATION)
    return q


class Session:
    """The in-process side: service clients, the recorder, the error stream."""

    TOPICS = (
        ("/joint_states", "sensor_msgs.msg", "JointState"),
        ("/effort_command", "sensor_msgs.msg", "JointState"),
        ("/clock", "rosgraph_msgs.msg", "Clock"),
        ("/robot_description", "std_msgs.msg", "String"),
        ("/minjerk_planner/joint_trajectory", "trajectory_msgs.msg", "JointTrajectory"),
        ("/minjerk_planner/trajectory_kind", "std_msgs.msg", "String"),
        ("/ct_pid_controller/tracking_error", "minjerk_interfaces.msg", "TrackingError"),
        ("/ct_pid_controller/motion_summary", "minjerk_interfaces.msg", "MotionSummary"),
        ("/diagnostics", "diagnostic_msgs.msg", "DiagnosticArray"),
        ("/rosout", "rcl_interfaces.msg", "Log"),
        ("/parameter_events", "rcl_interfaces.msg", "ParameterEvent"),
    )

    def __init__(self, recorder):
        import importlib

        import rclpy
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rclpy.serialization import deserialize_message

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
        self.errors: list = []  # (stamp, trajectory_time, e (6,), tau (6,), saturated (6,))
        self.summaries: list = []
        self.last_stamp = -1.0
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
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
                    self.last_stamp = stamp
                    self.errors.append((stamp, m.trajectory_time, np.array(m.position_error),
                                        np.array(m.commanded_effort), np.array(m.saturated, bool)))
                elif topic == "/ct_pid_controller/motion_summary":
                    self.summaries.append(deserialize_message(data, MotionSummary))

            self._subs.append(self.node.create_subscription(cls, topic, cb, qos, raw=True))
        self.reset_cli = self.node.create_client(Reset, "/puma_sim/reset")
        self.plan_cli = self.node.create_client(PlanMotion, "/minjerk_planner/plan_motion")
        self.PlanMotion, self.Reset = PlanMotion, Reset
        self._graph_ready = False

    def spin_until(self, predicate, timeout, what, bringup=None):
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            if bringup is not None and bringup.dead() is not None:
                from .bringup import why

                raise RuntimeError(why(bringup.dead()))
            self.executor.spin_once(timeout_sec=0.01)

    def call(self, client, request, timeout, bringup, attempts=3):
        """A service call that survives DDS's discovery race: a response can be lost
        when the server has not yet matched this client's reader, so an unanswered
        (idempotent) request is sent again."""
        for attempt in range(attempts):
            fut = client.call_async(request)
            try:
                self.spin_until(fut.done, timeout / attempts, f"{client.srv_name}", bringup)
                return fut.result()
            except TimeoutError:
                client.remove_pending_request(fut)
                if attempt == attempts - 1:
                    raise

    def wait_for_controller(self, bringup, margin=1.0):
        """Until the controller subscribes to the planner's trajectory topic (as this
        node sees the graph), plus ``margin`` s for the planner to see it too: a
        trajectory published before the two have matched is lost (volatile QoS)."""
        if self._graph_ready:
            return
        topic = "/minjerk_planner/joint_trajectory"

        def matched():
            subs = self.node.get_subscriptions_info_by_topic(topic)
            pubs = self.node.get_publishers_info_by_topic(topic)
            return (any(i.node_name == "ct_pid_controller" for i in subs)
                    and any(i.node_name == "minjerk_planner" for i in pubs))

        self.spin_until(matched, 30, f"the controller to subscribe to {topic}", bringup)
        t_ready = time.monotonic() + margin
        self.spin_until(lambda: time.monotonic() > t_ready, margin + 5, "discovery", bringup)
        self._graph_ready = True

    def execute(self, request, bringup, timeout=30):
        """Plan with execute once the controller listens. The planner refuses to
        publish while nothing subscribes; a lost response is fetched again without
        executing (planning is deterministic), never by resending the execute."""
        self.wait_for_controller(bringup)
        deadline = time.monotonic() + timeout
        while True:
            request.execute = True
            try:
                resp = self.call(self.plan_cli, request, timeout, bringup, attempts=1)
            except TimeoutError:
                request.execute = False
                resp = self.call(self.plan_cli, request, timeout, bringup)
                request.execute = True
                return resp
            if resp.success or "nothing subscribes" not in resp.message or time.monotonic() > deadline:
                return resp
            t_retry = time.monotonic() + 0.2
            self.spin_until(lambda: time.monotonic() > t_retry, 5, "discovery", bringup)

    def close(self):
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_kind(s: Session, kind, q0, args, bringup, log):
    """Reset to the start, plan and execute ``kind``, hold; return the response and its error window."""
    req = s.Reset.Request(positions=q0.tolist())
    r = s.call(s.reset_cli, req, 20, bringup)
    if not r.success:
        raise RuntimeError(f"/puma_sim/reset refused the start pose: {r.message}")
    # Let the controller see the reset and settle on the new hold (sim time).
    t_reset = s.last_stamp
    s.spin_until(lambda: s.last_stamp >= t_reset + 0.05, 30, "the controller to hold the start pose", bringup)
    n_summaries = len(s.summaries)
    first_error = len(s.errors)
    plan = s.PlanMotion.Request(goal_p=list(PAPER_GOAL["p"]), goal_n=list(PAPER_GOAL["n"]),
                                goal_o=list(PAPER_GOAL["o"]), goal_a=list(PAPER_GOAL["a"]),
                                kind=kind, duration=args.duration, sample_period=args.dt,
                                configuration=CONFIGURATION, start_joints=q0.tolist(), execute=True)
    resp = s.execute(plan, bringup)
    if not resp.success:
        raise RuntimeError(f"the planner refused {kind}: {resp.message}")
    s.spin_until(lambda: len(s.summaries) > n_summaries, 60 + 30 * resp.duration,
                 f"the motion summary of {kind}", bringup)
    summary = s.summaries[-1]
    t_end = summary.header.stamp.sec + 1e-9 * summary.header.stamp.nanosec
    s.spin_until(lambda: s.last_stamp >= t_end + args.hold, 60, f"the {args.hold} s hold after {kind}", bringup)
    window = s.errors[first_error:]
    log(f"  {kind:<28} T = {resp.duration:.3f} s (T_min {resp.t_min:.3f} s), outcome {summary.outcome}, "
        f"max|e2| while moving {1e3 * summary.max_abs_error[JOINT]:.3f} mrad")
    return resp, summary, window, t_end


def metrics(kind, resp, summary, window, t_end, planned, args):
    stamps = np.array([w[0] for w in window])
    ttraj = np.array([w[1] for w in window])
    e = np.array([w[2] for w in window])
    tau = np.array([w[3] for w in window])
    sat = np.array([w[4] for w in window])
    moving = ttraj >= 0
    t0 = stamps[moving][0] if moving.any() else stamps[0]
    rel = stamps - t0  # time since the motion started (s)
    T = resp.duration
    # The error a trajectory causes includes the settling after it ends (the
    # constant-speed line's stop is at T): count the motion and the hold.
    during = (rel >= 0) & (rel <= T + args.hold)
    hold = rel > T
    e2 = e[:, JOINT]
    j2 = planned.qddd[:, JOINT]
    tt = planned.time
    start_w = during & (rel <= END_WINDOW * T)
    end_w = (rel >= (1 - END_WINDOW) * T) & (rel <= T + args.hold)
    return {
        "kind": kind,
        "t_min": resp.t_min,
        "t_min_per_joint": list(resp.t_min_per_joint),
        "duration": T,
        "configuration": resp.configuration,
        "peak_jerk_joint2": float(np.abs(j2).max()),
        "jerk_energy_joint2": float(np.sum((j2[1:] ** 2 + j2[:-1] ** 2) / 2 * np.diff(tt))),
        "max_abs_error_joint2": float(np.abs(e2[during]).max()),
        "rms_error_joint2": float(np.sqrt(np.mean(e2[during] ** 2))),
        "max_abs_error_joint2_start": float(np.abs(e2[start_w]).max()),
        "max_abs_error_joint2_end": float(np.abs(e2[end_w]).max()),
        "max_abs_error_joint2_hold": float(np.abs(e2[hold]).max()) if hold.any() else None,
        "max_abs_error": [float(x) for x in np.abs(e[during]).max(0)],
        "peak_torque": [float(x) for x in np.abs(tau[during]).max(0)],
        "saturations": int(sat[during].sum()),
        "summary": {
            "outcome": summary.outcome, "samples": int(summary.samples),
            "max_abs_error": list(summary.max_abs_error), "rms_error": list(summary.rms_error),
            "peak_effort": list(summary.peak_effort),
            "saturation_count": [int(x) for x in summary.saturation_count],
        },
        "error_window": f"motion and the {args.hold} s hold after it",
        "recorded_ticks": int(during.sum()),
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
            ("HELD" if held_all and held_ends else "DID NOT HOLD")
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
    log(f"{'':<28} {'(s)':>6} {'(s)':>5} {'(rad/s³)':>10} {'(rad²/s⁵)':>10} {'(mrad)':>9} {'(mrad)':>8} "
        f"{'(mrad)':>10} {'(N m)':>8} {'':>5}")
    for k, r in results.items():
        log(f"{k:<28} {r['t_min']:>6.3f} {r['duration']:>5.2f} {r['peak_jerk_joint2']:>10.4g} "
            f"{r['jerk_energy_joint2']:>10.4g} {1e3 * r['max_abs_error_joint2']:>9.4f} "
            f"{1e3 * r['rms_error_joint2']:>8.4f} {1e3 * max(r['max_abs_error']):>10.4f} "
            f"{max(r['peak_torque']):>8.2f} {r['saturations']:>5d}")


def settings(args) -> dict:
    import yaml

    from puma_sim.plant import load_sim_config

    from .common import config_dir

    ctrl = yaml.safe_load((config_dir() / "controller.yaml").read_text())["ct_pid_controller"]["ros__parameters"]
    return {"plant": load_sim_config(profile=args.plant), "controller": ctrl, "mode": "lockstep",
            "sample_period": args.dt, "hold": args.hold, "configuration": CONFIGURATION,
            "start": PAPER_START, "goal": PAPER_GOAL}


def run(args) -> int:
    from minjerk_planner.planning import MotionRequest, plan
    from puma_description import load_table

    from .bringup import Bringup
    from .recording import McapRecorder

    kinds = [k.strip() for k in args.kinds.split(",") if k.strip()]
    bad = [k for k in kinds if k not in KINDS]
    if bad or not kinds:
        print(f"minjerk reproduce: unknown kind(s) {bad}; known: {', '.join(KINDS)}", file=sys.stderr)
        return 2
    if args.plant not in ("ideal", "realistic"):
        print(f"minjerk reproduce: --plant must be ideal or realistic, got {args.plant!r}", file=sys.stderr)
        return 2
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if "ROS_DOMAIN_ID" not in os.environ:
        # A private graph: never disturb (or get disturbed by) a bringup already running.
        os.environ["ROS_DOMAIN_ID"] = str(random.randint(1, 100))
    t_wall = time.monotonic()

    def log(msg=""):
        print(msg, flush=True)

    table = load_table()
    q0 = start_joints(table)
    log(f"minjerk reproduce: Section 6 move, T = {args.duration} s, plant {args.plant}, lockstep, "
        f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, out {out}/")
    log(f"start joints ({CONFIGURATION}): " + ", ".join(f"{np.rad2deg(x):.2f}" for x in q0) + " deg")
    recorder = McapRecorder(out / "recording.mcap")
    bringup = Bringup(plant=args.plant, mode="lockstep", log_dir=str(out / "logs"), echo=sys.stdout)
    session = None
    results, plans = {}, {}
    try:
        log("bringing the suite up:")
        bringup.start()
        session = Session(recorder)
        session.spin_until(lambda: session.reset_cli.service_is_ready() and session.plan_cli.service_is_ready()
                           and session.last_stamp >= 0, 60, "the simulator, controller and planner", bringup)
        log(f"up after {time.monotonic() - t_wall:.1f} s; running {len(kinds)} motions:")
        for kind in kinds:
            resp, summary, window, t_end = run_kind(session, kind, q0, args, bringup, log)
            planned = plan(MotionRequest(start_joints=q0, kind=kind, sample_period=args.dt,
                                         goal_pose=tuple(PAPER_GOAL[k] for k in "pnoa"), duration=args.duration,
                                         configuration=CONFIGURATION), table)
            sent = np.array([p.positions for p in resp.trajectory.points])
            if sent.shape != planned.q.shape or not np.allclose(sent, planned.q, atol=1e-12):
                raise RuntimeError(f"{kind}: the service's trajectory differs from the core's plan")
            plans[kind] = planned
            results[kind] = metrics(kind, resp, summary, window, t_end, planned, args)
    except (TimeoutError, RuntimeError) as e:
        log(f"minjerk reproduce: FAILED: {e}")
        return 1
    finally:
        if session is not None:
            session.close()
        bringup.stop()
        recorder.close()
    made = figures(out, plans, results)
    claim = verdict(results)
    for r in results.values():
        r.pop("_series")
    doc = {"kinds": results, "claim": claim, "figures": made, "settings": settings(args),
           "recording": {"file": "recording.mcap", "messages": recorder.count},
           "wall_time_s": time.monotonic() - t_wall}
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
    log(f"wrote {', '.join(sorted(made))}, results.json, results.csv, recording.mcap "
        f"({recorder.count} messages) to {out}/ in {time.monotonic() - t_wall:.1f} s")
    return 0
