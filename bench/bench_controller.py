#!/usr/bin/env python3
"""Cost of one computed-torque PID tick, in-process: the law alone, then the node's callback.

    source scripts/env.sh && PYTHONPATH=src/ct_pid_controller:$PYTHONPATH python bench/bench_controller.py

The controller tracks a planned ``min_energy`` move (1 kHz knots) on a state that
moves along it; the parts of a node tick are timed separately and together:
``Trajectory.sample`` at one time, ``Controller.step`` (friction compensation off
and on), ``TrackingStats.add`` and the whole tick, with Pinocchio's bare ``rnea``
for reference. Median of ``--repeats`` runs of ``--ticks`` ticks each; prints a
markdown table. Finishes in a few seconds.

Second table (``--no-node`` skips it; needs ``source scripts/env.sh``, because it
starts rclpy): the same tick through the ROS shell. A ``CtPidControllerNode`` is
built in this process (rclpy, ``config/controller.yaml``, a private
``ROS_DOMAIN_ID``: ``$ROS_DOMAIN_ID`` or 124, nothing spins). JointState messages
are fed to its ``/joint_states`` callback by direct calls, so no executor and no
DDS take are involved: first holding, then along an accepted ``min_energy``
Section 6 trajectory (1.8 s, 1 kHz knots) and back, then as re-published states.
The callback publishes for real: ``/effort_command`` and ``~/tracking_error``
(nobody subscribes). On the way back, the parts of the callback are timed by
wrapping them: ``Trajectory.sample``, ``Controller.step``, ``TrackingStats.add``,
``_command`` and ``_tracking`` (message build + publish), and
the two ``Publisher.publish`` calls inside them on their own.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time
import uuid

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
for p in (ROOT / "src" / "ct_pid_controller", ROOT / "src" / "puma_description",
          ROOT / "src" / "minjerk_planner"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import pinocchio as pin  # noqa: E402

from ct_pid_controller.law import Controller, Friction, TrackingStats, gains_from_natural_frequency  # noqa: E402
from ct_pid_controller.model import build_model  # noqa: E402
from ct_pid_controller.sampling import Trajectory  # noqa: E402
from minjerk_planner import profiles, timing  # noqa: E402
from puma_description.robot import load_robot  # noqa: E402

from benchlib import timed  # noqa: E402  (bench/ is on sys.path)

DT = 1e-3
# The PUMA's benchmark motion (rad); another robot starts at its demo start and moves as far
# as its limits allow along the same pattern.
PUMA_Q0 = np.array([0.2, 0.6, -0.5, 0.3, 0.4, -0.2])
PUMA_S = np.array([1.0, -0.6, 0.8, 1.2, -0.9, 1.5])


def motion(robot):
    if robot.name == "puma560":
        return PUMA_Q0, PUMA_S
    from minjerk_planner.ik import demo_move

    q0 = demo_move(robot).start_joints
    return q0, np.clip(q0 + 0.5 * np.resize(PUMA_S, robot.n), robot.q_min, robot.q_max) - q0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--omega", type=float, default=40.0)
    ap.add_argument("--no-node", action="store_true", help="skip the node-callback table (no rclpy)")
    ap.add_argument("--robot", default="puma560", help="a robot name of config/robots or a robot file")
    args = ap.parse_args(argv)

    table = load_robot(args.robot)
    Q0, S = motion(table)
    T = float(timing.t_min(profiles.MIN_ENERGY, S, table.v_max, table.a_max))
    tk = np.arange(int(np.floor(T / DT)) + 1) * DT
    r = profiles.min_energy(S, T, tk)
    traj = Trajectory(tk, Q0 + r.q, r.qd, r.qdd)
    n = args.ticks
    t = (np.arange(n) * DT) % T
    des = traj.sample(t)
    rng = np.random.default_rng(0)
    q = des.q + 1e-5 * rng.normal(size=des.q.shape)
    qd = des.qd + 1e-4 * rng.normal(size=des.q.shape)
    gains = gains_from_natural_frequency(args.omega, table.n)
    model, data = build_model(table)
    plain = Controller(model, data, gains, table.tau_max, max_dt=1.0)
    fric = Controller(model, data, gains, table.tau_max, friction=Friction.from_robot(table), max_dt=1.0)
    stats = TrackingStats(table.n)
    qs, qds = list(q), list(qd)
    ds = [(des.q[k], des.qd[k], des.qdd[k]) for k in range(n)]
    times = [float(x) for x in np.arange(n) * DT]
    zero = np.zeros(table.n)

    def bench_rnea():
        for k in range(n):
            pin.rnea(model, data, qs[k], qds[k], zero)

    def bench_sample():
        for k in range(n):
            traj.sample(times[k] % T)

    def bench_step(c):
        def run():
            c.reset(qs[0])
            for k in range(n):
                c.step(times[k], qs[k], qds[k], ds[k])
        return run

    def bench_stats():
        e = q[0] - des.q[0]
        tau = zero
        sat = np.zeros(6, bool)
        for _ in range(n):
            stats.add(e, tau, sat)

    def bench_tick():
        fric.reset(qs[0])
        for k in range(n):
            d = traj.sample(times[k] % T)
            tau, sat, e, _ = fric.step(times[k], qs[k], qds[k], d)
            stats.add(e, tau, sat)

    cases = [
        ("pinocchio rnea (reference)", bench_rnea),
        ("Trajectory.sample (one time)", bench_sample),
        ("Controller.step, no friction compensation", bench_step(plain)),
        ("Controller.step, friction compensation", bench_step(fric)),
        ("TrackingStats.add (one tick)", bench_stats),
        ("whole tick: sample + step (friction) + stats", bench_tick),
    ]
    print(f"ct_pid_controller law, in-process, {n} ticks, median of {args.repeats} runs, "
          f"omega = {args.omega:g} rad/s, pinocchio {pin.__version__}, numpy {np.__version__}")
    print()
    print("| part | us/tick | ticks/s |")
    print("|---|---:|---:|")
    for name, fn in cases:
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fn()
            walls.append(time.perf_counter() - t0)
        us = 1e6 * float(np.median(walls)) / n
        print(f"| {name} | {us:.1f} | {1e6 / us:,.0f} |")
        if name.startswith("whole tick"):
            law_tick_us = us
    if not args.no_node:
        node_table(law_tick_us)
    return 0


# --------------------------------------------------------------- the node's callback

def section6_plans(table, dt=DT, duration=1.8, kind="min_energy"):
    """The Section 6 move (pose goal, "right up flip") and its way back, joint space."""
    from minjerk_bringup.common import PAPER_GOAL
    from minjerk_bringup.reproduce import CONFIGURATION, start_joints
    from minjerk_planner.planning import MotionRequest, plan, plan_joints

    q0 = start_joints(table)
    fwd = plan(MotionRequest(start_joints=q0, kind=kind, sample_period=dt, duration=duration,
                             goal_pose=tuple(np.asarray(PAPER_GOAL[k]) for k in "pnoa"),
                             configuration=CONFIGURATION), table)
    back = plan_joints(kind, fwd.q[-1], q0, dt, table, duration=duration)
    return q0, fwd, back


def node_tick_costs(node, table, hold_ticks=300, repeat_ticks=300, seed=0) -> dict:
    """Per-tick cost (us) of ``node.on_joint_state`` (a constructed CtPidControllerNode),
    fed JointState messages directly; see the module docstring. Returns a dict of
    ``{case: (median us, mean us, calls)}`` plus ``"accept_ms"``, the cost of
    ``on_trajectory`` plus the worker's check of the 1801-point trajectory."""
    from sensor_msgs.msg import JointState

    from ct_pid_controller.supervisor import Goal
    from minjerk_planner.node import to_joint_trajectory

    q0, fwd, back = section6_plans(table)
    rng = np.random.default_rng(seed)
    names = list(table.joint_names)
    k_stamp = [0]

    def state(q, qd):
        m = JointState()
        k = k_stamp[0]
        k_stamp[0] += 1
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        m.name = names
        m.position = (q + 1e-6 * rng.normal(size=6)).tolist()
        m.velocity = (qd + 1e-5 * rng.normal(size=6)).tolist()
        m.effort = [0.0] * 6
        return m

    def feed(msgs):
        pc = time.perf_counter
        cb = node.on_joint_state
        out = np.empty(len(msgs))
        for i, m in enumerate(msgs):
            t0 = pc()
            cb(m)
            out[i] = pc() - t0
        return 1e6 * out

    res = {}
    zero = np.zeros(table.n)
    hold = feed([state(q0, zero) for _ in range(hold_ticks)])
    res["hold (no trajectory)"] = hold[1:]  # the first one is "first state: holding"
    accept = []
    for plan_, label in ((fwd, "trajectory"), (back, "trajectory back, parts wrapped")):
        msg = to_joint_trajectory(plan_, names)
        t0 = time.perf_counter()
        # as the front door hands a goal over: its pieces, the last one submits it to the worker
        from ct_pid_controller.intake import goal_pieces
        from minjerk_interfaces.srv import GoalChunk

        for req in goal_pieces(uuid.uuid4().bytes, False, msg, ""):
            node.on_goal_chunk(req, GoalChunk.Response())
        item = node._checked.get(timeout=60.0)  # the worker's verdict (what the next tick drains)
        accept.append(1e3 * (time.perf_counter() - t0))
        if not isinstance(item, Goal):
            raise RuntimeError(f"the controller refused the bench trajectory: {item[3]}")
        node._checked.put(item)
        node._drain()  # as the next /joint_states callback does: offer it to the supervisor
        goal = node.supervisor.pending
        if goal is None:
            raise RuntimeError(f"the supervisor refused the bench trajectory: {node.supervisor.counts}")
        parts, wrapped = {}, []
        if label.endswith("wrapped"):
            for name, obj, attr in (("Trajectory.sample", goal.trajectory, "sample"),
                                    ("Controller.step", node.controller, "step"),
                                    ("TrackingStats.add", goal.stats, "add"),
                                    ("_command (build + publish)", node, "_command"),
                                    ("_tracking (build + publish)", node, "_tracking"),
                                    ("cmd_pub.publish (/effort_command, DDS write)", node.cmd_pub, "publish"),
                                    ("err_pub.publish (~/tracking_error, DDS write)", node.err_pub, "publish")):
                parts[name] = [0, 0.0]
                setattr(obj, attr, timed(getattr(obj, attr), parts[name]))
                wrapped.append((obj, attr))
        # the pending trajectory starts at the next state; its last tick completes it
        msgs = [state(q, qd) for q, qd in zip(plan_.q, plan_.qd)] + [state(plan_.q[-1], zero)]
        us = feed(msgs)
        sup = node.supervisor
        if sup.active is not None or sup.counts["succeeded"] < (1 if plan_ is fwd else 2):
            raise RuntimeError(f"the bench trajectory did not complete: {sup.counts}")
        res[f"{label} ({len(plan_.q)} ticks)"] = us
        for obj, attr in wrapped:
            delattr(obj, attr)  # back to the class's method
        for name, (calls, secs) in parts.items():
            res[f"  of which {name}"] = (1e6 * secs / max(calls, 1), calls)
    same = state(back.q[-1], zero)
    node.on_joint_state(same)
    res["re-published state (same stamp: resend)"] = feed([same] * repeat_ticks)
    res["accept_ms"] = accept
    return res


def print_node_costs(res, law_tick_us=None, title=None):
    if title:
        print(title)
        print()
    print("| case | us/tick (median) | us/tick (mean) | calls |")
    print("|---|---:|---:|---:|")
    for name, v in res.items():
        if name == "accept_ms":
            continue
        if isinstance(v, tuple):  # a wrapped part: mean only
            print(f"| {name} | | {v[0]:.1f} | {v[1]} |")
        else:
            print(f"| {name} | {np.median(v):.1f} | {np.mean(v):.1f} | {len(v)} |")
    if law_tick_us is not None:
        print(f"| law only (table above: sample + step + stats) | {law_tick_us:.1f} | | |")
    acc = res["accept_ms"]
    print(f"\non_trajectory + the worker's check (1801 points): {', '.join(f'{a:.1f}' for a in acc)} ms")
    print("(wrapped parts are means with the wrapper's own ~0.2 us each; the publish rows are "
          "inside the _command / _tracking rows)")


def node_table(law_tick_us=None) -> None:
    import os

    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST" or not os.environ.get(
            "FASTRTPS_DEFAULT_PROFILES_FILE"):
        print("\n(node-callback table skipped: run `source scripts/env.sh` first; it keeps DDS "
              "discovery on loopback)")
        return
    os.environ.setdefault("ROS_DOMAIN_ID", "124")
    import rclpy

    from ct_pid_controller.node import CtPidControllerNode

    rclpy.init(args=["--ros-args", "--params-file", str(ROOT / "config" / "controller.yaml")])
    node = None
    try:
        node = CtPidControllerNode()
        rclpy.logging.set_logger_level(node.get_name(), rclpy.logging.LoggingSeverity.WARN)
        res = node_tick_costs(node, load_robot("puma560"))
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    print()
    print_node_costs(res, law_tick_us, title=(
        f"CtPidControllerNode.on_joint_state, in-process, called directly (no executor, no take), "
        f"config/controller.yaml (armature + friction compensation on), ROS_DOMAIN_ID "
        f"{os.environ['ROS_DOMAIN_ID']}, publishers live without subscribers"))


if __name__ == "__main__":
    sys.exit(main())
