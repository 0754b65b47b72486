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

Run:  source scripts/env.sh && python bench/bench_service.py   (about 30 s)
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
    return q0, cases


def _pct(x, q):
    import numpy as np

    return float(np.percentile(np.asarray(x) * 1e3, q))


def _candidate_to_joint_trajectory(p, joint_names):
    """What to_joint_trajectory would cost without the generated per-point ``__init__``
    (each ``JointTrajectoryPoint()`` imports Duration and builds a default Duration even when
    one is given). Fills the generated classes' slots directly: a measurement of the idea, not
    code the node uses. Checked equal to the node's message below."""
    import numpy as np
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory()
    msg.joint_names = list(joint_names)
    sec = np.floor(p.time).astype(np.int64)
    nsec = np.round((p.time - sec) * 1e9).astype(np.int64)
    carry = nsec >= 1_000_000_000
    sec, nsec = (sec + carry).tolist(), np.where(carry, nsec - 1_000_000_000, nsec).tolist()
    new_p, new_d, arr = JointTrajectoryPoint.__new__, Duration.__new__, array.array
    pts = []
    for q, qd, qdd, s, ns in zip(p.q.tolist(), p.qd.tolist(), p.qdd.tolist(), sec, nsec):
        d = new_d(Duration)
        d._check_fields, d._sec, d._nanosec = False, s, ns
        pt = new_p(JointTrajectoryPoint)
        pt._check_fields = False
        pt._positions, pt._velocities, pt._accelerations = arr("d", q), arr("d", qd), arr("d", qdd)
        pt._effort, pt._time_from_start = arr("d"), d
        pts.append(pt)
    msg.points = pts
    return msg


def profile_in_process(q0, cases, table, repeats):
    """Per planner case: ms (median) of plan(), to_joint_trajectory(), serialize, deserialize."""
    from rclpy.serialization import deserialize_message, serialize_message

    from minjerk_interfaces.srv import PlanMotion
    from minjerk_planner.node import to_joint_trajectory
    from minjerk_planner.planning import MotionRequest, plan

    rows = []
    for label, kind, dt, _req, _m in cases:
        mr = MotionRequest(start_joints=q0, kind=kind, sample_period=dt, goal_pose=(GOAL_P, N, O, A),
                           duration=DURATION, configuration=CONFIGURATION)
        p = plan(mr, table)
        resp = PlanMotion.Response(success=True, message=p.message, kind=p.kind,
                                   trajectory=to_joint_trajectory(p, table.joint_names))
        if _candidate_to_joint_trajectory(p, table.joint_names) != resp.trajectory:
            raise AssertionError("candidate builder differs from node.to_joint_trajectory")
        wire = serialize_message(resp)
        rep = max(5, repeats if dt >= 0.005 else repeats // 4)
        rows.append((label, len(p.time), len(wire),
                     1e3 * median_time(lambda: plan(mr, table), rep, warmup=5),
                     1e3 * median_time(lambda: to_joint_trajectory(p, table.joint_names), rep, warmup=5),
                     1e3 * median_time(lambda: serialize_message(resp), rep, warmup=5),
                     1e3 * median_time(lambda: deserialize_message(wire, PlanMotion.Response), rep, warmup=5),
                     1e3 * median_time(lambda: _candidate_to_joint_trajectory(p, table.joint_names), rep, warmup=5)))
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
    ap.add_argument("--trigger-server", action="store_true", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.trigger_server:
        return _trigger_server()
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
        print(f"| {label} | {m} | {len(times[label])} | {p50:.3f} | {p99:.3f} | {d50:+.3f} | {d99:+.3f} "
              f"| {ok} |")
    print()

    print("### Where the planner's time goes (in-process, medians)\n")
    print("`plan()` = validation + IK + timing + profile sampling; `to_joint_trajectory()` = the node's "
          "message build; serialize = rclpy's Python→C conversion + CDR (the node's send); "
          "deserialize = CDR → Python message (the client's receive). The sum is to be read against "
          "the p50 − Trigger column above; the rest is transport of the larger payload and rclpy's "
          "executor. Last column: the same message built without the generated per-point "
          "`__init__` (slots filled directly; checked equal).\n")
    print("| case | points | response bytes | plan() | to_joint_trajectory() | serialize | deserialize "
          "| sum [ms] | build without per-point `__init__` |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for label, m, nbytes, tp, tb, ts, td, tc in prof:
        print(f"| {label} | {m} | {nbytes} | {tp:.3f} | {tb:.3f} | {ts:.3f} | {td:.3f} | "
              f"{tp + tb + ts + td:.3f} | {tc:.3f} |")
    print()
    print(f"_total bench time {time.perf_counter() - t_start:.1f} s (round trips {t_rt:.1f} s)_")


if __name__ == "__main__":
    sys.exit(main())
