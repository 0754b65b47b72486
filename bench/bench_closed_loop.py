#!/usr/bin/env python3
"""Closed-loop real-time factor at 1 kHz, lockstep: puma_sim + ct_pid_controller + minjerk_planner.

    source scripts/env.sh && python bench/bench_closed_loop.py        (about 60 s on 2 shared cores)

One Section 6 motion per case, driven exactly as tests/test_closed_loop.py does it
(``minjerk_bringup.reproduce.Session(recorder=None)``, ``start_joints``,
``run_kind(kind="min_energy", duration=1.8, dt=0.001, hold=0.2)``): reset to the
start pose, plan through ``/minjerk_planner/plan_motion`` with execute, track,
hold. Real-time factor (RTF) = sim time advanced / wall time, over the motion and
its hold (first tick with ``trajectory_time >= 0`` to the first tick at
``t_end + hold``).

(a) **across processes**: ``minjerk_bringup.bringup.Bringup(plant, mode="lockstep")``
    (three processes, as ``./minjerk bringup``); ideal and realistic plant.
    Timed by the observer (this process): the arrival wall time of each
    ``~/tracking_error`` message against its stamp. Goal >= 1x.
(b) **single process**: ``minjerk_bringup.single.make_nodes()`` on one
    ``SingleThreadedExecutor`` in one child process
    (``bench_closed_loop.py --single-child``, as ``./minjerk bringup --single-process``),
    driven the same way. Goal >= 10x. The child also times itself: it records the wall
    time of every state its sim node publishes, so its RTF needs no observer. Then a
    second motion runs with **no observer at all**: this process only calls
    ``/puma_sim/reset`` and ``plan_motion`` (a bare node, no subscriptions) and waits
    without spinning while the child times the motion.
    The child also wraps every callback of its three nodes with a timer, which gives
    the live per-tick budget (callbacks vs executor + DDS take + the rest).
    ``--events-plants`` (default: ideal) runs (b) once more with rclpy's experimental
    ``EventsExecutor`` in the child instead: not the suite's executor, a preview of
    one optimisation.

CPU: ``/proc/<pid>/stat`` (user + system) of each suite process, ``process_time``
of the observer, and ``/proc/stat`` for the whole machine, over the motion (first
moving tick to the motion summary), in % of one core.

Then in-process per-tick costs (``--no-profile`` skips them; the nodes are built
in this process and their callbacks called directly): the sim's
``effort_command`` callback (validate + plant step + publish ``/joint_states`` and
``/clock``), the controller's ``/joint_states`` callback (bench_controller.py's
``node_tick_costs``), the planner's ``/joint_states`` callback, the controller's
``/clock`` callback (``use_sim_time``), and one executor cycle (publish one
JointState + ``spin_once`` dispatching a do-nothing callback) with a bare node,
with the controller's and planner's nodes in the wait set, and the same on the
``EventsExecutor``.

Domain: 120 first (``--domain`` / ``$MINJERK_BENCH_DOMAIN``); a domain on which
another node shows up within 1 s is skipped. Prints markdown tables; asserts nothing.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import signal
import subprocess
import sys
import tempfile
import time
from array import array
from types import SimpleNamespace

import numpy as np

from benchlib import pick_domain, require_loopback, timed  # bench/ is on sys.path

ROOT = pathlib.Path(__file__).resolve().parents[1]
BENCH = pathlib.Path(__file__).resolve().parent
KIND, DURATION, HOLD, DT = "min_energy", 1.8, 0.2, 0.001
NS = 1_000_000_000


# ============================================================== the single-process child

def single_child(a) -> int:
    """Three nodes on one executor; times itself; writes a report on SIGINT."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from minjerk_bringup.single import make_nodes, ros_arguments
    from minjerk_common.spin import spun_by_caller

    rclpy.init(args=ros_arguments(a.plant, "lockstep"))
    nodes = make_nodes()
    sim, ctrl, _planner = nodes
    pc = time.perf_counter
    walls, stamps = array("d"), array("q")
    snaps = []
    stats = {}
    hold_until = [0]

    def snapshot(event, **kw):
        snaps.append(dict(event=event, wall=pc(), cpu=time.process_time(), sched=sched(os.getpid()),
                          stamp_ns=sim.stepper.stamp_ns,
                          steps=sim.stepper.counters.steps, stats={k: list(v) for k, v in stats.items()}, **kw))

    publish_state = sim._publish_state

    def timed_publish(now):
        publish_state(now)
        walls.append(pc())
        stamps.append(sim.stepper.stamp_ns)
        if hold_until[0] and stamps[-1] >= hold_until[0]:
            hold_until[0] = 0
            snapshot("held")
            print(f"BENCH_HELD {stamps[-1]}", flush=True)
    sim._publish_state = timed_publish

    # The controller's Supervisor decides; its offer (accepted = a Feedback event), the
    # tick a goal starts on (its t0) and the node's _finished (the summary) are hooked.
    sup_ = ctrl.supervisor
    offer, tick, finished = sup_.offer, sup_.tick, ctrl._finished
    started = {}

    def hooked_offer(goal):
        events = offer(goal)
        if any(type(e).__name__ == "Feedback" for e in events):
            snapshot("accepted")
        return events

    def hooked_tick(t_ns, q, qd):
        r = tick(t_ns, q, qd)
        g = sup_.active
        if g is not None and g.t0_ns is not None:
            started.setdefault(g.goal_id, g.t0_ns)
        return r

    def timed_finished(f, entry):
        finished(f, entry)
        t0 = started.pop(f.goal_id, None)
        if t0 is None:  # refused, or ended before it started
            return
        start, t = t0 / NS, f.t_ns / NS
        snapshot("finished", outcome=f.outcome, kind=f.kind, start=start, end=t)
        hold_until[0] = int(round((t + HOLD) * NS))
        print(f"BENCH_MOTION {f.outcome} {start:.6f} {t:.6f}", flush=True)
    sup_.offer, sup_.tick, ctrl._finished = hooked_offer, hooked_tick, timed_finished

    # the planner spins itself on its own thread (its coroutine services are not timed here)
    spun = spun_by_caller(nodes)
    for node in spun:
        nm = node.get_name()
        for sub in node.subscriptions:
            key = f"{nm}: {sub.topic_name}"
            stats[key] = [0, 0.0]
            sub.callback = timed(sub.callback, stats[key])
        for tmr in node.timers:
            key = f"{nm}: timer {tmr.timer_period_ns / 1e9:g} s"
            stats.setdefault(key, [0, 0.0])
            tmr.callback = timed(tmr.callback, stats[key])
        for srv in node.services:
            key = f"{nm}: {srv.srv_name}"
            stats[key] = [0, 0.0]
            srv.callback = timed(srv.callback, stats[key])
    if a.executor == "events":
        from rclpy.experimental import EventsExecutor

        executor = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    for n in spun:
        executor.add_node(n)
    print(f"BENCH_READY pid {os.getpid()} executor {type(executor).__name__}", flush=True)
    try:
        if a.executor == "events":
            # EventsExecutor.spin() (rclpy 7.1.5) neither returns on SIGINT nor on SIGTERM: spin_once
            # in a loop, which sees the context shut down by rclpy's signal handler.
            while rclpy.ok():
                executor.spin_once(timeout_sec=0.1)
        else:
            executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        snapshot("stopped")
        np.savez(a.report, wall=np.array(walls, dtype=float), stamp=np.array(stamps, dtype=np.int64),
                 meta=np.array(json.dumps({"snaps": snaps, "executor": type(executor).__name__})))
        executor.shutdown()
        for n in nodes:
            if hasattr(n, "close"):
                n.close()
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


# ============================================================== measurement helpers

_TCK = os.sysconf("SC_CLK_TCK")


def proc_cpu(pid) -> float:
    """user + system CPU seconds of a process (all its threads)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / _TCK
    except (OSError, IndexError, ValueError):
        return float("nan")


def sched(pid) -> tuple[float, float]:
    """(seconds on a CPU, seconds runnable but waiting for a CPU) of the process's main
    thread (the executor's thread), from /proc/<pid>/schedstat."""
    try:
        with open(f"/proc/{pid}/schedstat") as f:
            run_ns, wait_ns, _ = f.read().split()
        return int(run_ns) / NS, int(wait_ns) / NS
    except (OSError, ValueError):
        return float("nan"), float("nan")


def machine_cpu() -> tuple[float, float]:
    """(busy, total) jiffies of the whole machine."""
    with open("/proc/stat") as f:
        v = [int(x) for x in f.readline().split()[1:]]
    idle = v[3] + v[4]
    return sum(v) - idle, sum(v)


def snapshot(pids) -> dict:
    return {"wall": time.perf_counter(), "self": time.process_time(), "machine": machine_cpu(),
            "sched": {name: sched(pid) for name, pid in {**pids, "observer": os.getpid()}.items()},
            **{name: proc_cpu(pid) for name, pid in pids.items()}}


def cpu_usage(s0, s1, names) -> dict:
    """% of one core per process over [s0, s1], plus the machine's busy share (in % of one core)."""
    wall = s1["wall"] - s0["wall"]
    out = {n: 100 * (s1[n] - s0[n]) / wall for n in names}
    out["observer"] = 100 * (s1["self"] - s0["self"]) / wall
    busy = s1["machine"][0] - s0["machine"][0]
    total = s1["machine"][1] - s0["machine"][1]
    out["machine"] = 100 * (os.cpu_count() or 1) * busy / max(total, 1)
    out["wall"] = wall
    # main threads: % of the wall time on a CPU / waiting in the run queue (the rest: blocked, e.g. in the wait set)
    out["sched"] = {n: tuple(100 * (b - a) / wall for a, b in zip(s0["sched"][n], s1["sched"][n]))
                    for n in s0["sched"]}
    return out


class Observed(list):
    """Session.errors that also keeps each message's arrival wall time and fires once
    at the first moving tick."""

    def __init__(self, on_first_moving):
        super().__init__()
        self.wall = []
        self._cb = on_first_moving

    def append(self, item):
        self.wall.append(time.perf_counter())
        super().append(item)
        if self._cb is not None and item[1] >= 0:
            cb, self._cb = self._cb, None
            cb()


class Notifying(list):
    def __init__(self, on_append):
        super().__init__()
        self._cb = on_append

    def append(self, item):
        super().append(item)
        self._cb()


class OneChild:
    """Bringup's supervision interface (``dead()``, ``children``) for the single child."""

    def __init__(self, child):
        self.children = [child]

    def dead(self):
        c = self.children[0]
        return c if c.popen.poll() is not None else None


def rtf_from(stamps_s, wall, t_start, t_stop):
    """RTF and per-step wall times (ms) between the first tick >= t_start and the first >= t_stop."""
    stamps_s = np.asarray(stamps_s, float)
    wall = np.asarray(wall, float)
    i0 = int(np.searchsorted(stamps_s, t_start - 1e-9))
    i1 = min(int(np.searchsorted(stamps_s, t_stop - 1e-9)), len(stamps_s) - 1)
    sim = stamps_s[i1] - stamps_s[i0]
    w = wall[i1] - wall[i0]
    dsim = np.diff(stamps_s[i0:i1 + 1])
    dw = np.diff(wall[i0:i1 + 1])
    per_step = 1e3 * dw[dsim > 0] / np.maximum(np.round(dsim[dsim > 0] / DT), 1)
    return dict(sim=sim, wall=w, rtf=sim / w if w > 0 else float("nan"), ticks=i1 - i0,
                expected_ticks=int(round(sim / DT)), step_ms=per_step)


def observed_motion(s, sup, pids):
    """One Section 6 motion through run_kind, timed by the observer (this process)."""
    from minjerk_bringup.reproduce import run_kind, start_joints
    from puma_description import load_table

    q0 = start_joints(load_table())
    args = SimpleNamespace(duration=DURATION, dt=DT, hold=HOLD)
    cpu = {}
    s.errors = Observed(lambda: cpu.__setitem__("start", snapshot(pids)))
    s.summaries = Notifying(lambda: cpu.setdefault("end", snapshot(pids)))
    t0 = time.perf_counter()
    resp, summary, window, t_end = run_kind(s, KIND, q0, args, sup, log=lambda m: None)
    t_call = time.perf_counter() - t0
    first = len(s.errors) - len(window)
    wall = s.errors.wall[first:]
    stamps = np.array([w[0] for w in window])
    ttraj = np.array([w[1] for w in window])
    t_start = stamps[np.argmax(ttraj >= 0)]
    r = rtf_from(stamps, wall, t_start, t_end + HOLD)
    r.update(outcome=summary.outcome, max_err=max(summary.max_abs_error), duration=resp.duration,
             run_kind_wall=t_call, cpu=cpu_usage(cpu["start"], cpu["end"], list(pids)),
             t_start=t_start, t_end=t_end)
    return r


def start_suite_session(sup, timeout=90):
    from minjerk_bringup.reproduce import Session

    t0 = time.perf_counter()
    s = Session(recorder=None)
    s.spin_until(lambda: s.reset_cli.service_is_ready() and s.plan_cli.service_is_ready()
                 and s.last_stamp >= 0, timeout, "the suite", sup)
    return s, time.perf_counter() - t0


# ============================================================== (a) across processes

def case_processes(plant, log_dir):
    from minjerk_bringup.bringup import Bringup

    b = Bringup(plant=plant, mode="lockstep", echo=None, log_dir=os.path.join(log_dir, f"procs-{plant}"))
    s = None
    t0 = time.perf_counter()
    try:
        b.start()
        s, _ = start_suite_session(b)
        up = time.perf_counter() - t0
        r = observed_motion(s, b, {c.name: c.popen.pid for c in b.children})
        r["up"] = up
        return r
    finally:
        if s is not None:
            s.close()
        b.stop()


# ============================================================== (b) one process

def _wait_for_line(path, token, count, timeout, sup):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with open(path, errors="replace") as f:
            if f.read().count(token) >= count:
                return True
        if sup.dead() is not None:
            return False
        time.sleep(0.02)
    return False


def unobserved_motion(sup, log_path):
    """Reset + plan_motion(execute) from a bare node; no subscription, no spinning during the motion."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from minjerk_bringup.common import PAPER_GOAL
    from minjerk_bringup.reproduce import CONFIGURATION, start_joints
    from minjerk_interfaces.srv import PlanMotion, Reset
    from puma_description import load_table

    q0 = start_joints(load_table())
    rclpy.init()
    node = rclpy.create_node("bench_closed_loop_driver")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    try:
        reset = node.create_client(Reset, "/puma_sim/reset")
        planc = node.create_client(PlanMotion, "/minjerk_planner/plan_motion")

        def call(cli, req, timeout=20):
            deadline = time.monotonic() + timeout
            while not cli.service_is_ready():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{cli.srv_name} not ready")
                ex.spin_once(timeout_sec=0.02)
            fut = cli.call_async(req)
            while not fut.done():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"no answer from {cli.srv_name}")
                ex.spin_once(timeout_sec=0.02)
            return fut.result()

        r = call(reset, Reset.Request(positions=q0.tolist()))
        if not r.success:
            raise RuntimeError(f"reset refused: {r.message}")
        time.sleep(0.3)  # wall: the loop runs free meanwhile; the controller sees the reset and holds
        req = PlanMotion.Request(goal_p=list(PAPER_GOAL["p"]), goal_n=list(PAPER_GOAL["n"]),
                                 goal_o=list(PAPER_GOAL["o"]), goal_a=list(PAPER_GOAL["a"]),
                                 kind=KIND, duration=DURATION, sample_period=DT,
                                 configuration=CONFIGURATION, start_joints=q0.tolist(), execute=True)
        resp = call(planc, req)
        if not resp.success:
            raise RuntimeError(f"plan_motion refused: {resp.message}")
        if not _wait_for_line(log_path, "BENCH_HELD", 2, 60, sup):
            raise TimeoutError("the unobserved motion did not finish (no BENCH_HELD line)")
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def child_windows(report):
    """Per motion of the child's report: self-timed RTF, CPU and the per-callback budget."""
    z = np.load(report)
    wall, stamp = z["wall"], z["stamp"] / NS
    meta = json.loads(str(z["meta"]))
    snaps = meta["snaps"]
    out = []
    acc = None
    for i, sn in enumerate(snaps):
        if sn["event"] == "accepted":
            acc = sn
        elif sn["event"] == "finished" and acc is not None:
            held = next((x for x in snaps[i + 1:] if x["event"] == "held"), None)
            if held is None:
                continue
            r = rtf_from(stamp, wall, sn["start"], sn["end"] + HOLD)
            steps = held["steps"] - acc["steps"]
            w = held["wall"] - acc["wall"]
            cb = {k: (v[0] - acc["stats"].get(k, [0, 0.0])[0], v[1] - acc["stats"].get(k, [0, 0.0])[1])
                  for k, v in held["stats"].items()}
            r.update(outcome=sn["outcome"], cpu_pct=100 * (held["cpu"] - acc["cpu"]) / w, budget_wall=w,
                     run_pct=100 * (held["sched"][0] - acc["sched"][0]) / w,
                     wait_pct=100 * (held["sched"][1] - acc["sched"][1]) / w,
                     budget_steps=steps, callbacks={k: v for k, v in cb.items() if v[0] > 0})
            out.append(r)
            acc = None
    return out, meta["executor"]


def case_single(plant, log_dir, executor="single"):
    from minjerk_bringup.bringup import Child

    os.makedirs(log_dir, exist_ok=True)
    log_path = os.path.join(log_dir, f"single-{plant}-{executor}.log")
    report = os.path.join(log_dir, f"single-{plant}-{executor}.npz")
    argv = [sys.executable, str(pathlib.Path(__file__).resolve()), "--single-child", "--plant", plant,
            "--report", report, "--executor", executor]
    log = open(log_path, "w")
    popen = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    sup = OneChild(Child("single process", argv, popen, log_path, log))
    s = None
    t0 = time.perf_counter()
    try:
        s, _ = start_suite_session(sup)
        up = time.perf_counter() - t0
        obs = observed_motion(s, sup, {"single": popen.pid})
        obs["up"] = up
        s.close()
        s = None
        unobserved_motion(sup, log_path)
    finally:
        if s is not None:
            s.close()
        if popen.poll() is None:
            popen.send_signal(signal.SIGINT)
        try:
            popen.wait(10)
        except subprocess.TimeoutExpired:
            popen.kill()
            popen.wait()
        log.close()
    if not os.path.exists(report):
        from minjerk_bringup.bringup import why

        raise RuntimeError(f"the single-process child wrote no report: {why(sup.children[0])}")
    windows, ex_name = child_windows(report)
    return obs, windows, ex_name


# ============================================================== in-process per-tick costs

def _per_call(fn, args_list):
    pc = time.perf_counter
    out = np.empty(len(args_list))
    for i, a in enumerate(args_list):
        t0 = pc()
        fn(*a)
        out[i] = pc() - t0
    return 1e6 * out


def profile_plant(plant, n=2000):
    """Per-tick costs (us) of the suite's callbacks for one plant, nodes built in this process."""
    import pinocchio as pin
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock as ClockMsg
    from sensor_msgs.msg import JointState

    import bench_controller
    from minjerk_bringup.reproduce import start_joints
    from minjerk_bringup.single import make_nodes, ros_arguments
    from puma_description import load_table

    table = load_table()
    q0 = start_joints(table)
    rclpy.init(args=ros_arguments(plant, "lockstep"))
    nodes = []
    rows = {}
    try:
        nodes = make_nodes()
        by_name = {nd.get_name(): nd for nd in nodes}  # single.make_nodes: the front door too
        sim, ctrl, planner = by_name["puma_sim"], by_name["ct_pid_controller"], by_name["minjerk_planner"]
        for nd in nodes:
            rclpy.logging.set_logger_level(nd.get_name(), rclpy.logging.LoggingSeverity.WARN)
        # --- puma_sim: effort_command callback = validate + plant step + publish state and clock
        sim.stepper.reset(q0.tolist(), time.monotonic())
        data = sim.plant.model.createData()
        g = pin.computeGeneralizedGravity(sim.plant.model, data, q0).tolist()
        parts = {k: [0, 0.0] for k in ("validate", "plant.step", "_publish_state (/joint_states + /clock)")}
        sim.stepper.validator = timed(sim.stepper.validator, parts["validate"])
        sim.plant.step = timed(sim.plant.step, parts["plant.step"])
        sim._publish_state = timed(sim._publish_state, parts["_publish_state (/joint_states + /clock)"])
        cmd = JointState()
        cmd.name = list(sim.joint_names)
        cmd.effort = g
        cmd.header.frame_id = "/bench_closed_loop#0000beef"  # the sim refuses anonymous commands
        pc = time.perf_counter
        us = np.empty(n)
        for i in range(n):
            cmd.header.stamp.sec, cmd.header.stamp.nanosec = divmod(sim.stepper.stamp_ns, NS)
            t0 = pc()
            sim._on_command(cmd)
            us[i] = pc() - t0
        us *= 1e6
        if sim.stepper.counters.accepted_commands < n:
            raise RuntimeError(f"the sim did not step on every command: {sim.stepper.counters}")
        rows["puma_sim effort_command callback"] = us
        for k, (c, s) in parts.items():
            rows[f"  of which {k}"] = (1e6 * s / max(c, 1), c)
        del sim.plant.step, sim._publish_state
        # --- ct_pid_controller: /joint_states callback (bench_controller.node_tick_costs)
        res = bench_controller.node_tick_costs(ctrl, table)
        for k, v in res.items():
            if k == "accept_ms":
                continue
            if k.startswith("trajectory (") or k.startswith("hold") or k.startswith("  of which"):
                rows[f"ct_pid_controller /joint_states callback, {k.strip()}" if not k.startswith("  ")
                     else k] = v
        # --- ct_pid_controller: /clock callback (use_sim_time: true)
        cm = ClockMsg()
        rows["ct_pid_controller /clock callback (TimeSource)"] = _per_call(
            ctrl._time_source.clock_callback, [(cm,)] * n)
        # minjerk_planner has no /joint_states callback: it takes the newest state on demand
        # (minjerk_planner.node.JointStateReader), so the stream costs it no Python work.
        # --- executor cycle: publish one JointState + spin_once dispatching a do-nothing callback
        bare = rclpy.create_node("bench_closed_loop_cycle")
        got = [0]
        pub = bare.create_publisher(JointState, "/bench_closed_loop_cycle", 10)
        bare.create_subscription(JointState, "/bench_closed_loop_cycle", lambda m: got.__setitem__(0, got[0] + 1), 10)
        js6 = JointState(name=list(table.joint_names), position=q0.tolist(), velocity=[0.0] * 6, effort=[0.0] * 6)
        nodes.append(bare)
        from rclpy.experimental import EventsExecutor

        for label, extra, make in (
                ("bare node only", [], SingleThreadedExecutor),
                ("+ controller and planner nodes in the wait set", [ctrl, planner], SingleThreadedExecutor),
                ("EventsExecutor, + controller and planner nodes", [ctrl, planner], EventsExecutor)):
            ex = make()
            ex.add_node(bare)
            for nd in extra:
                ex.add_node(nd)
            for _ in range(50):  # warm up, discovery of the local reader
                pub.publish(js6)
                ex.spin_once(timeout_sec=0.2)
            m = n // 2
            t_pub = np.empty(m)
            t_cyc = np.empty(m)
            for i in range(m):
                t0 = pc()
                pub.publish(js6)
                t1 = pc()
                ex.spin_once(timeout_sec=0.2)
                t2 = pc()
                t_pub[i], t_cyc[i] = t1 - t0, t2 - t0
            rows[f"executor cycle, {label}: publish JointState"] = 1e6 * t_pub
            rows[f"executor cycle, {label}: publish + spin_once (take + dispatch)"] = 1e6 * t_cyc
            for nd in [bare] + extra:
                ex.remove_node(nd)
            ex.shutdown()
        n_entities = sum(len(list(nd.subscriptions)) + len(list(nd.timers)) + len(list(nd.services))
                         + len(list(nd.clients)) for nd in (sim, ctrl, planner))
        rows["_entities"] = n_entities
    finally:
        for nd in nodes:
            if hasattr(nd, "close"):
                nd.close()
            nd.destroy_node()
        rclpy.try_shutdown()
    return rows


# ============================================================== report

def _fmt_ms(a):
    a = np.asarray(a)
    if not len(a):
        return "n/a"
    return f"{np.percentile(a, 50):.3f} / {np.percentile(a, 99):.3f} / {a.max():.2f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="+", default=["ideal", "realistic"], help="plants of (a)")
    ap.add_argument("--single-plants", nargs="*", default=["ideal", "realistic"], help="plants of (b)")
    ap.add_argument("--events-plants", nargs="*", default=["ideal"],
                    help="plants of (b) run once more on rclpy's experimental EventsExecutor instead of the "
                         "SingleThreadedExecutor (an optimisation preview; none: skip)")
    ap.add_argument("--no-processes", action="store_true", help="skip (a)")
    ap.add_argument("--no-profile", action="store_true", help="skip the in-process per-tick costs")
    ap.add_argument("--profile-plants", nargs="*", default=["ideal", "realistic"])
    ap.add_argument("--domain", type=int, default=int(os.environ.get("MINJERK_BENCH_DOMAIN", 120)))
    ap.add_argument("--log-dir", default=None, help="children's logs and reports (default: a temp dir)")
    # the child
    ap.add_argument("--single-child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--plant", default="ideal", help=argparse.SUPPRESS)
    ap.add_argument("--report", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--executor", choices=("single", "events"), default="single", help=argparse.SUPPRESS)
    a = ap.parse_args()
    require_loopback("bench_closed_loop.py")
    if a.single_child:
        return single_child(a)

    t_all = time.perf_counter()
    import rclpy

    domain = pick_domain(rclpy, a.domain, "bench_closed_loop_probe", "bench_closed_loop.py", tries=6, keep=False)
    os.environ["ROS_DOMAIN_ID"] = str(domain)  # children inherit it
    log_dir = a.log_dir or tempfile.mkdtemp(prefix="bench-closed-loop-")
    print(f"Python {platform.python_version()}, {os.environ.get('RMW_IMPLEMENTATION', '?')}, "
          f"{os.cpu_count()} CPUs (shared; load average {os.getloadavg()[0]:.2f} at start), "
          f"ROS_DOMAIN_ID {domain}, loopback discovery; Section 6 move, {KIND}, T = {DURATION} s, "
          f"hold {HOLD} s, dt = {DT * 1e3:g} ms, lockstep; logs in {log_dir}\n", flush=True)

    rows, cpu_rows, budgets, verdicts = [], [], [], []
    if not a.no_processes:
        for plant in a.plants:
            r = case_processes(plant, log_dir)
            rows.append(("across processes (3 + observer)", plant, "observer", r, 1.0))
            cpu_rows.append(("across processes", plant, r["cpu"]))
            verdicts.append((f"across processes, {plant}", r["rtf"], 1.0))
    singles = [(p, "single") for p in a.single_plants] + [(p, "events") for p in a.events_plants]
    for plant, executor in singles:
        obs, windows, ex_name = case_single(plant, log_dir, executor)
        setup = "single process" + (", EventsExecutor" if executor == "events" else "")
        rows.append((f"{setup} + observer", plant, "observer", obs, 10.0))
        if windows:
            rows.append((f"{setup} + observer", plant, "child (sim publish times)", windows[0], 10.0))
            budgets.append((plant, ex_name, "with observer", windows[0]))
            verdicts.append((f"{setup}, {plant}, with observer", windows[0]["rtf"], 10.0))
        if len(windows) > 1:
            rows.append((f"{setup}, no observer", plant, "child (sim publish times)", windows[1], 10.0))
            budgets.append((plant, ex_name, "no observer", windows[1]))
            verdicts.append((f"{setup}, {plant}, no observer", windows[1]["rtf"], 10.0))
        cpu_rows.append((setup, plant, obs["cpu"]))

    print("### Closed-loop real-time factor (motion + hold)\n")
    print("| setup | plant | timed by | sim (s) | wall (s) | RTF | goal | wall per sim step p50 / p99 / max (ms) "
          "| ticks seen / sim steps | outcome, max abs e (rad) | up (s) |")
    print("|---|---|---|---:|---:|---:|---:|---|---|---|---:|")
    for setup, plant, by, r, goal in rows:
        out = f"{r['outcome']}, {r['max_err']:.2e}" if "max_err" in r else r.get("outcome", "")
        up = f"{r['up']:.1f}" if "up" in r else ""
        print(f"| {setup} | {plant} | {by} | {r['sim']:.3f} | {r['wall']:.3f} | **{r['rtf']:.2f}** | >= {goal:g} "
              f"| {_fmt_ms(r['step_ms'])} | {r['ticks']} / {r['expected_ticks']} | {out} | {up} |")
    print("\n'up': wall time from starting the processes to the first tracking_error. 'ticks seen': "
          "tracking_error messages (observer) or published states (child) in the window; fewer than the "
          "sim steps means the observer lost messages (KEEP_LAST history overrun).\n")

    print("### CPU during the motion (% of one core; first moving tick to the motion summary)\n")
    print("| setup | plant | wall (s) | puma_sim | ct_pid_controller | minjerk_planner | single process "
          "| observer (bench) | whole machine (of " + f"{100 * (os.cpu_count() or 1)}) | others |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for setup, plant, c in cpu_rows:
        ours = sum(v for k, v in c.items() if k not in ("machine", "wall", "sched"))
        cell = lambda k: f"{c[k]:.0f}" if k in c else ""  # noqa: E731
        print(f"| {setup} | {plant} | {c['wall']:.2f} | {cell('puma_sim')} | {cell('ct_pid_controller')} "
              f"| {cell('minjerk_planner')} | {cell('single')} | {c['observer']:.0f} | {c['machine']:.0f} "
              f"| {max(c['machine'] - ours, 0):.0f} |")
    print("\nMain (executor) thread of each process, % of the wall time: on a CPU / runnable but waiting "
          "for a CPU (the rest is blocked, i.e. waiting for a message or a timer):\n")
    print("| setup | plant | " + " | ".join(["puma_sim", "ct_pid_controller", "minjerk_planner", "single process",
                                           "observer (bench)"]) + " |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for setup, plant, c in cpu_rows:
        sc = c["sched"]
        cells = [f"{sc[k][0]:.0f} / {sc[k][1]:.0f}" if k in sc else ""
                 for k in ("puma_sim", "ct_pid_controller", "minjerk_planner", "single", "observer")]
        print(f"| {setup} | {plant} | " + " | ".join(cells) + " |")
    print()

    for plant, ex_name, label, w in budgets:
        steps = w["budget_steps"]
        wall = w["budget_wall"]
        print(f"### Single process ({ex_name}), {plant}, {label}: live per-sim-step budget "
              f"({steps} steps in {wall:.2f} s wall; process CPU {w['cpu_pct']:.0f} % of one core, main thread "
              f"on a CPU {w['run_pct']:.0f} %, waiting for a CPU {w['wait_pct']:.0f} %; "
              "from trajectory accepted to t_end + hold)\n")
        print("| callback | calls / step | us / call | us / step |")
        print("|---|---:|---:|---:|")
        total = 0.0
        for k, (c, sec) in sorted(w["callbacks"].items(), key=lambda kv: -kv[1][1]):
            total += sec
            print(f"| {k} | {c / steps:.3f} | {1e6 * sec / c:.1f} | {1e6 * sec / steps:.1f} |")
        print(f"| **sum of callbacks** | | | **{1e6 * total / steps:.1f}** |")
        print(f"| **executor (wait set, take, deserialize) + wrappers + the rest** | | | "
              f"**{1e6 * (wall - total) / steps:.1f}** |")
        print(f"| **wall per sim step** | | | **{1e6 * wall / steps:.1f}** |")
        print()

    if not a.no_profile:
        for plant in a.profile_plants:
            prof = profile_plant(plant)
            ent = prof.pop("_entities")
            print(f"### In-process per-tick costs, {plant} plant (nodes built in this process, callbacks called "
                  f"directly; the three suite nodes have {ent} subscriptions + timers + services + clients)\n")
            print("| part | us (median) | us (mean) | calls |")
            print("|---|---:|---:|---:|")
            for k, v in prof.items():
                if isinstance(v, tuple):
                    print(f"| {k} | | {v[0]:.1f} | {v[1]} |")
                else:
                    print(f"| {k} | {np.median(v):.1f} | {np.mean(v):.1f} | {len(v)} |")
            print()

    print("### Goals\n")
    for name, rtf, goal in verdicts:
        print(f"- {name}: RTF {rtf:.2f}x (goal >= {goal:g}x: {'met' if rtf >= goal else 'NOT met'})")
    print(f"\nbench_closed_loop: done in {time.perf_counter() - t_all:.0f} s "
          f"(load average {os.getloadavg()[0]:.2f} at the end)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
