#!/usr/bin/env python
"""Round trip of /minjerk_planner/plan_motion against a std_srvs/Trigger round trip (not a test).

Three processes on a private ROS domain (loopback discovery, from scripts/env.sh):

* the planner node, started as ``ros2 run`` would start it:
  ``install/minjerk_planner/lib/minjerk_planner/minjerk_planner --ros-args
  --params-file config/planner.yaml``;
* a trivial Trigger server (this script with ``--trigger-server``);
* this process, the client. Each timed call is ``time.perf_counter`` around
  ``call_async`` plus spinning until the future is done.

The planner requests are the paper's Section 6 move: start = IK of
p = (0, 0.4, 0.2), n = (0, 0, -1), o = (-1, 0, 0), a = (0, 1, 0) in
"right up flip"; goal pose p = (0.4, 0.4, -0.2), same orientation; kinds
``minmax_jerk`` and ``min_energy``; duration 1.8 s; sample period 0.05 s (37 points), 0.01 s (the
node's default, 181 points) and 0.001 s (1801 points). After the warm-ups the
calls alternate (one Trigger call, then one call of each planner case, per
round; the 1 kHz cases, ~30 ms each, only in every third round by default), so
slow phases of the shared machine hit every case alike.

Goal (issue): a plan_motion round trip <= the Trigger round trip + 1 ms.

A second table splits the planner's cost in-process: ``planning.plan()``,
``node.to_joint_trajectory()``, ``serialize_message`` of the response (what
rclpy does before sending) and ``deserialize_message`` (what the client's rclpy
does on receipt).

Also, with the trajectory left out of the response (``omit_trajectory``), and a
request refused inside the planning pool (unknown kind), which is the cost of the
node's design (service coroutine on its own executor thread + a planning thread).

Load (``--clients``, ``--plans``): that many client processes (this script with
``--load-client``), each proving the response path with the idempotent probe of
minjerk_bringup.actions, then sending its plans one at a time (Section 6,
``min_energy``, 181 points, with the trajectory), each waited for once up to 10 s
and never resent: p50/p99 over all, lost responses, the probes that went
unanswered (what the discovery race would have lost), planner RSS before and after.

Idle CPU (``--idle-seconds``): the planner's user + system time (/proc/<pid>/stat)
while this process publishes /joint_states at 1 kHz and nobody calls the service.

Run:  source scripts/env.sh && python bench/bench_service.py   (about 2 min)
"""
from __future__ import annotations

import argparse
import array
import os
import pathlib
import platform
import sys
import time

from benchlib import Child, median_time, pick_domain, require_loopback  # bench/ is on sys.path

ROOT = pathlib.Path(__file__).resolve().parents[1]
PLANNER_EXE = ROOT / "install" / "minjerk_planner" / "lib" / "minjerk_planner" / "minjerk_planner"
PLANNER_PARAMS = ROOT / "config" / "planner.yaml"
PLAN_SERVICE = "/minjerk_planner/plan_motion"
TRIGGER_SERVICE = "/minjerk_bench/trigger"

# The paper's Section 6 move (Paul's p, n, o, a; base frame, m).
START_P = (0.0, 0.4, 0.2)
GOAL_P = (0.4, 0.4, -0.2)
N, O, A = (0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
CONFIGURATION = "right up flip"
DURATION = 1.8
KINDS = ("minmax_jerk", "min_energy")
SAMPLE_PERIODS = (0.05, 0.01, 0.001)
GOAL_MS = 1.0


def _trigger_server():
    """A do-nothing std_srvs/Trigger server (the baseline); runs until SIGINT/SIGTERM."""
    require_loopback("bench_service.py")
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from std_srvs.srv import Trigger

    def on_trigger(_req, resp):
        resp.success, resp.message = True, ""
        return resp

    rclpy.init()  # its signal handlers turn SIGINT/SIGTERM into ExternalShutdownException
    node = rclpy.create_node("minjerk_bench_trigger")
    node.create_service(Trigger, TRIGGER_SERVICE, on_trigger)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def _load_client(plans: int, out: str, go: str, timeout: float = 10.0):
    """One of the concurrent clients: probe, wait for the go file, then ``plans`` requests,
    one at a time, each waited for once (never resent). Writes a JSON report to ``out``."""
    require_loopback("bench_service.py")
    import json

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from minjerk_bringup import actions
    from minjerk_interfaces.srv import PlanMotion
    from puma_description import load_table

    _q0, cases = section6_requests(load_table())
    req = next(c[3] for c in cases if c[1] == "min_energy" and c[2] == 0.01 and c[4] > 0)
    rclpy.init()
    node = rclpy.create_node(f"minjerk_bench_load_{os.getpid()}")
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    spin = lambda t: ex.spin_once(timeout_sec=t)  # noqa: E731
    cli = actions.service_client(node, PlanMotion, PLAN_SERVICE)
    probes = 0
    orig = actions.call_once

    def counting(*args, **kw):
        nonlocal probes
        probes += 1
        return orig(*args, **kw)

    actions.call_once = counting
    actions.await_service(spin, cli, 60, probe=actions.plan_probe())
    actions.call_once = orig
    open(out + ".ready", "w").close()
    while not os.path.exists(go):
        time.sleep(0.01)
    times, lost, failed = [], 0, 0
    for _ in range(plans):
        t0 = time.perf_counter()
        try:
            r = actions.call_once(spin, cli, req, timeout)
        except actions.NoAnswer:
            lost += 1
            continue
        times.append(time.perf_counter() - t0)
        failed += not (r.success and len(r.trajectory.points) == 181)
    with open(out, "w") as f:
        json.dump({"times": times, "lost": lost, "failed": failed, "probes": probes}, f)
    node.destroy_node()
    rclpy.shutdown()


def _rss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


def idle_cpu(node, pid: int, seconds: float):
    """Planner CPU (% of a core) while /joint_states comes at 1 kHz and nobody calls it."""
    from sensor_msgs.msg import JointState

    pub = node.create_publisher(JointState, "/joint_states", 10)
    msg = JointState(name=[f"joint_{i}" for i in range(1, 7)], position=[0.1] * 6, velocity=[0.0] * 6,
                     effort=[0.0] * 6)
    t_next = time.perf_counter()
    for _ in range(200):  # let the planner's reader match first
        pub.publish(msg)
        time.sleep(0.001)
    c0, w0, sent = _cpu_s(pid), time.perf_counter(), 0
    while time.perf_counter() - w0 < seconds:
        msg.header.stamp.nanosec = (sent * 1_000_000) % 1_000_000_000
        pub.publish(msg)
        sent += 1
        t_next += 0.001
        pause = t_next - time.perf_counter()
        if pause > 0:
            time.sleep(pause)
    wall = time.perf_counter() - w0
    node.destroy_publisher(pub)
    return 100 * (_cpu_s(pid) - c0) / wall, sent / wall, wall


def load(env, pid: int, clients: int, plans: int):
    """``clients`` concurrent client processes x ``plans`` plans each."""
    import json
    import tempfile

    import numpy as np

    tmp = tempfile.mkdtemp(prefix="minjerk-bench-load-")
    go = os.path.join(tmp, "go")
    outs = [os.path.join(tmp, f"client{i}.json") for i in range(clients)]
    kids = [Child(f"load{i}", [sys.executable, str(pathlib.Path(__file__).resolve()), "--load-client",
                               "--plans", str(plans), "--out", out, "--go", go], env) for i, out in enumerate(outs)]
    try:
        deadline = time.monotonic() + 120
        while not all(os.path.exists(o + ".ready") for o in outs):
            dead = [k for k in kids if k.popen.poll() is not None]
            if dead or time.monotonic() > deadline:
                raise RuntimeError("a load client did not get ready: " + (dead[0].output()[-2000:] if dead else ""))
            time.sleep(0.05)
        rss0 = _rss_kb(pid)
        t0 = time.perf_counter()
        open(go, "w").close()
        for k in kids:
            k.popen.wait(plans * 10 + 60)
        wall = time.perf_counter() - t0
        rss1 = _rss_kb(pid)
        reps = []
        for k, o in zip(kids, outs):
            if not os.path.exists(o):
                raise RuntimeError(f"{k.name} wrote no report:\n{k.output()[-2000:]}")
            with open(o) as f:
                reps.append(json.load(f))
    finally:
        for k in kids:
            k.stop()
    times = np.concatenate([r["times"] for r in reps]) * 1e3
    return dict(clients=clients, plans=plans, answered=int(times.size), lost=sum(r["lost"] for r in reps),
                failed=sum(r["failed"] for r in reps), unanswered_probes=sum(r["probes"] - 1 for r in reps),
                p50=float(np.percentile(times, 50)), p99=float(np.percentile(times, 99)),
                max=float(times.max()), wall=wall, rss0=rss0, rss1=rss1)


# --------------------------------------------------------------------------- helpers
def _wait_service(client, ex, children, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not client.service_is_ready():
        for c in children:
            if c.popen.poll() is not None:
                raise RuntimeError(f"{c.name} exited with {c.popen.returncode}:\n{c.output()[-3000:]}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"{client.srv_name} not available after {timeout:.0f} s")
        ex.spin_once(timeout_sec=0.05)


def _call(client, ex, req, timeout=10.0):
    """One timed round trip: call_async, then spin_once until the future is done.

    (Not ``spin_until_future_complete``: in this rclpy (7.1) it adds a done callback that is
    run as an executor task plus a wake-up per call, which costs ~2-4 ms per round trip on
    these cores against ~0.3 ms for the plain loop; it would hide the difference measured.)
    """
    deadline = time.monotonic() + timeout
    t0 = time.perf_counter()
    fut = client.call_async(req)
    while not fut.done():
        ex.spin_once(timeout_sec=0.1)
        if time.monotonic() > deadline:
            raise RuntimeError(f"{client.srv_name}: no answer within {timeout} s")
    return time.perf_counter() - t0, fut.result()


def section6_requests(table):
    """The planner cases: (label, kind, sample period, PlanMotion.Request, expected points)."""
    from minjerk_interfaces.srv import PlanMotion
    from minjerk_planner import kinematics

    q0, conf = kinematics.ikine(kinematics.pose_from_pnoa(START_P, N, O, A), table,
                                configuration=CONFIGURATION)
    cases = []
    for dt in SAMPLE_PERIODS:
        for kind in KINDS:
            req = PlanMotion.Request(goal_p=list(GOAL_P), goal_n=list(N), goal_o=list(O), goal_a=list(A),
                                     kind=kind, duration=DURATION, sample_period=dt,
                                     configuration=CONFIGURATION, start_joints=q0.tolist(), execute=False)
            m = int(round(DURATION / dt)) + 1
            cases.append((f"plan_motion `{kind}`, dt {dt:g} s", kind, dt, req, m))
            if dt == 0.01:
                lean = PlanMotion.Request(goal_p=list(GOAL_P), goal_n=list(N), goal_o=list(O), goal_a=list(A),
                                          kind=kind, duration=DURATION, sample_period=dt,
                                          configuration=CONFIGURATION, start_joints=q0.tolist(),
                                          omit_trajectory=True)
                cases.append((f"plan_motion `{kind}`, dt {dt:g} s, omit_trajectory", kind, dt, lean, 0))
    refused = PlanMotion.Request(goal_joints=q0.tolist(), start_joints=q0.tolist(), kind="bogus")
    cases.append(("plan_motion refused in the planning pool (unknown kind)", "bogus", 1.0, refused, -1))
    cases.append(("plan_motion without a goal (answered before planning)", "", 1.0, PlanMotion.Request(), -2))
    return q0, cases


def _pct(x, q):
    import numpy as np

    return float(np.percentile(np.asarray(x) * 1e3, q))


def _constructor_to_joint_trajectory(p, joint_names):
    """The same message built with the generated per-point constructors (what the node did
    before it filled the slots directly): the reference the node's build is checked
    against, and timed for comparison."""
    import numpy as np
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory()
    msg.joint_names = list(joint_names)
    sec, nsec = np.divmod(np.round(p.time * 1e9).astype(np.int64), 1_000_000_000)
    msg.points = [JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                                       time_from_start=Duration(sec=s, nanosec=n))
                  for q, qd, qdd, s, n in zip(p.q.tolist(), p.qd.tolist(), p.qdd.tolist(), sec.tolist(),
                                              nsec.tolist())]
    return msg


def profile_in_process(q0, cases, table, repeats):
    """Per planner case: ms (median) of plan(), to_joint_trajectory(), serialize, deserialize."""
    from rclpy.serialization import deserialize_message, serialize_message

    from minjerk_interfaces.srv import PlanMotion
    from minjerk_planner.node import to_joint_trajectory
    from minjerk_planner.planning import MotionRequest, plan

    rows = []
    for label, kind, dt, _req, _m in cases:
        if _m <= 0:
            continue  # omit_trajectory / refused: nothing to build
        mr = MotionRequest(start_joints=q0, kind=kind, sample_period=dt, goal_pose=(GOAL_P, N, O, A),
                           duration=DURATION, configuration=CONFIGURATION)
        p = plan(mr, table)
        resp = PlanMotion.Response(success=True, message=p.message, kind=p.kind,
                                   trajectory=to_joint_trajectory(p, table.joint_names))
        if _constructor_to_joint_trajectory(p, table.joint_names) != resp.trajectory:
            raise AssertionError("node.to_joint_trajectory differs from the constructor-built message")
        wire = serialize_message(resp)
        rep = max(5, repeats if dt >= 0.005 else repeats // 4)
        rows.append((label, len(p.time), len(wire),
                     1e3 * median_time(lambda: plan(mr, table), rep, warmup=5),
                     1e3 * median_time(lambda: to_joint_trajectory(p, table.joint_names), rep, warmup=5),
                     1e3 * median_time(lambda: serialize_message(resp), rep, warmup=5),
                     1e3 * median_time(lambda: deserialize_message(wire, PlanMotion.Response), rep, warmup=5),
                     1e3 * median_time(lambda: _constructor_to_joint_trajectory(p, table.joint_names), rep, warmup=5)))
    return rows


# --------------------------------------------------------------------------- the bench
def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=300, help="timed calls per case (default 300)")
    ap.add_argument("--n-1khz", type=int, default=100,
                    help="timed calls of each 1 kHz (1801-point) case, spread over the rounds (default 100)")
    ap.add_argument("--warmup", type=int, default=20, help="untimed calls per case first (default 20)")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("MINJERK_BENCH_DOMAIN", 91)),
                    help="first ROS_DOMAIN_ID to try (default 91, or $MINJERK_BENCH_DOMAIN); the bench "
                         "moves on to the next one while another node is seen on it")
    ap.add_argument("--profile-repeats", type=int, default=100,
                    help="repeats of the in-process breakdown (default 100; a quarter at 1 kHz)")
    ap.add_argument("--clients", type=int, default=8, help="concurrent client processes of the load (default 8)")
    ap.add_argument("--plans", type=int, default=500, help="plans per load client (default 500; 0 = no load)")
    ap.add_argument("--idle-seconds", type=float, default=10.0,
                    help="planner CPU measured this long with /joint_states at 1 kHz (default 10; 0 = skip)")
    ap.add_argument("--trigger-server", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--load-client", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    ap.add_argument("--go", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.trigger_server:
        return _trigger_server()
    if a.load_client:
        return _load_client(a.plans, a.out, a.go)
    require_loopback("bench_service.py")
    if not PLANNER_EXE.exists():
        sys.exit(f"bench_service.py: {PLANNER_EXE} missing: run `make setup`")

    import numpy as np
    import rclpy
    from std_srvs.srv import Trigger

    from minjerk_interfaces.srv import PlanMotion
    from puma_description import load_table

    t_start = time.perf_counter()
    table = load_table()
    q0, cases = section6_requests(table)

    domain, ctx, node, ex = pick_domain(rclpy, a.domain, "minjerk_bench_client", "bench_service.py")
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    children = []
    try:
        children.append(Child("planner", [str(PLANNER_EXE), "--ros-args", "--params-file",
                                          str(PLANNER_PARAMS)], env))
        children.append(Child("trigger", [sys.executable, str(pathlib.Path(__file__).resolve()),
                                          "--trigger-server"], env))
        trig = node.create_client(Trigger, TRIGGER_SERVICE)
        planc = node.create_client(PlanMotion, PLAN_SERVICE)
        _wait_service(trig, ex, children)
        _wait_service(planc, ex, children)

        # Check once that every case plans what it should.
        for label, _k, _dt, req, m in cases:
            _, r = _call(planc, ex, req)
            if m < 0:
                if r.success or ("unknown kind" if m == -1 else "no goal") not in r.message:
                    raise RuntimeError(f"{label}: expected a refusal, got {r.success}: {r.message}")
                continue
            if not r.success or len(r.trajectory.points) != m:
                raise RuntimeError(f"{label}: success={r.success}, {len(r.trajectory.points)} points "
                                   f"(expected {m}): {r.message}")
        treq = Trigger.Request()
        # (name, client, request, timed calls); the 1 kHz cases take part in every stride-th round.
        calls = [("std_srvs/Trigger (baseline)", trig, treq, a.n)] + [
            (c[0], planc, c[3], a.n if c[2] >= 0.005 else min(a.n, a.n_1khz)) for c in cases]
        for _ in range(a.warmup):
            for _name, cl, rq, _n in calls:
                _call(cl, ex, rq)
        times = {name: [] for name, _, _, _ in calls}
        for i in range(a.n):
            for name, cl, rq, n in calls:
                if i % max(1, a.n // n) == 0 and len(times[name]) < n:
                    times[name].append(_call(cl, ex, rq)[0])
        pid = children[0].popen.pid
        idle = idle_cpu(node, pid, a.idle_seconds) if a.idle_seconds > 0 else None
        loaded = load(env, pid, a.clients, a.plans) if a.plans > 0 else None
    finally:
        for c in children:
            c.stop()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    t_rt = time.perf_counter() - t_start

    prof = profile_in_process(q0, cases, table, a.profile_repeats)

    tr = times[calls[0][0]]
    t50, t99 = _pct(tr, 50), _pct(tr, 99)
    print("## plan_motion service round trip vs std_srvs/Trigger\n")
    print(f"Python {platform.python_version()}, {os.environ.get('RMW_IMPLEMENTATION', '?')}, "
          f"{os.cpu_count()} CPUs (shared), ROS_DOMAIN_ID {domain}, loopback discovery. "
          f"{a.warmup} warm-ups per case, then rounds of one call per case (the 1 kHz cases in "
          f"one round in {max(1, a.n // min(a.n, a.n_1khz))}); time.perf_counter around "
          f"call_async + spin_once until done. Section 6 move: start = IK of p = {START_P} in "
          f"\"{CONFIGURATION}\" = {np.round(q0, 4).tolist()} rad, goal p = {GOAL_P}, "
          f"n = {N}, o = {O}, a = {A}; duration {DURATION} s. "
          f"Goal: plan_motion <= Trigger + {GOAL_MS:g} ms.\n")
    print("| call | points | calls | p50 [ms] | p99 [ms] | p50 − Trigger [ms] | p99 − Trigger [ms] "
          "| goal (p50 / p99) |")
    print("|---|---:|---:|---:|---:|---:|---:|---|")
    print(f"| std_srvs/Trigger (baseline) | – | {len(tr)} | {t50:.3f} | {t99:.3f} | – | – | – |")
    for label, _k, _dt, _req, m in cases:
        p50, p99 = _pct(times[label], 50), _pct(times[label], 99)
        d50, d99 = p50 - t50, p99 - t99
        ok = "/".join("met" if d <= GOAL_MS else "missed" for d in (d50, d99))
        pts = {0: "0 (omitted)", -1: "–", -2: "–"}.get(m, m)
        print(f"| {label} | {pts} | {len(times[label])} | {p50:.3f} | {p99:.3f} | {d50:+.3f} | {d99:+.3f} "
              f"| {ok} |")
    print()
    if idle is not None:
        cpu, rate, wall = idle
        print("### Planner CPU while idle, /joint_states at 1 kHz\n")
        print(f"{rate:.0f} messages/s for {wall:.1f} s from this process; planner user + system time from "
              f"/proc/<pid>/stat: **{cpu:.2f} % of a core** (goal <= 2 %).\n")
    if loaded is not None:
        L = loaded
        print(f"### {L['clients']} concurrent clients x {L['plans']} plans\n")
        print(f"Each client its own process; Section 6 `min_energy`, 181 points, trajectory in the response; one "
              f"request at a time per client, each waited for once up to 10 s, never resent; the response path "
              f"proven first by the idempotent probe (minjerk_bringup.actions.await_service).\n")
        print("| answered | lost | wrong answers | unanswered probes | p50 [ms] | p99 [ms] | max [ms] | wall [s] "
              "| planner RSS before → after [MB] |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        print(f"| {L['answered']} | {L['lost']} | {L['failed']} | {L['unanswered_probes']} | {L['p50']:.2f} | "
              f"{L['p99']:.2f} | {L['max']:.1f} | {L['wall']:.1f} | {L['rss0'] / 1024:.1f} → "
              f"{L['rss1'] / 1024:.1f} ({(L['rss1'] - L['rss0']) / 1024:+.1f}) |")
        print()

    print("### Where the planner's time goes (in-process, medians)\n")
    print("`plan()` = validation + IK + timing + profile sampling; `to_joint_trajectory()` = the node's "
          "message build (slots filled directly); serialize = rclpy's Python→C conversion + CDR (the node's send); "
          "deserialize = CDR → Python message (the client's receive). The sum is to be read against "
          "the p50 − Trigger column above; the rest is transport of the larger payload and rclpy's "
          "executor. Last column: the same message built with the generated per-point "
          "constructors (the node's build before; checked equal).\n")
    print("| case | points | response bytes | plan() | to_joint_trajectory() | serialize | deserialize "
          "| sum [ms] | build with per-point constructors |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for label, m, nbytes, tp, tb, ts, td, tc in prof:
        print(f"| {label} | {m} | {nbytes} | {tp:.3f} | {tb:.3f} | {ts:.3f} | {td:.3f} | "
              f"{tp + tb + ts + td:.3f} | {tc:.3f} |")
    print()
    print(f"_total bench time {time.perf_counter() - t_start:.1f} s (round trips {t_rt:.1f} s)_")


if __name__ == "__main__":
    sys.exit(main())
