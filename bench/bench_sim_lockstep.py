#!/usr/bin/env python3
"""Lockstep round trip across processes: puma_sim at 1 kHz against a gravity-compensation commander.

    source scripts/env.sh && python bench/bench_sim_lockstep.py    (about 20 s)

The sim node runs as its own process, the way ``ros2 run`` starts it
(``install/puma_sim/lib/puma_sim/puma_sim --ros-args --params-file
config/puma_sim.yaml -p mode:=lockstep -p profile:=...``), with the environment of
``scripts/env.sh`` (loopback discovery) and a private ``ROS_DOMAIN_ID`` (93 first,
or ``--domain`` / ``$MINJERK_BENCH_DOMAIN``; a domain on which another node shows up
within 1 s is skipped). The commander is this process: for every new
``/joint_states`` (stamp t_k) it answers one ``/effort_command`` stamped t_k with
the gravity torque ``rnea(q, 0, 0)`` (Pinocchio on the URDF), so each sim step
is one full round trip sim -> commander -> sim.

For each profile: ``--warmup`` steps, then ``--steps`` timed steps. Real-time
factor = (steps * dt) / wall time (goal >= 1 at dt = 1 ms); the per-step wall
time (time between consecutive new states as the commander sees them) is given
as p50 / p99 / max. Prints a markdown table and one summary line. Asserts nothing.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import platform
import secrets
import sys
import time
from array import array

import numpy as np

from benchlib import Child, pick_domain, require_loopback  # bench/ is on sys.path

ROOT = pathlib.Path(__file__).resolve().parents[1]
PARAMS = ROOT / "config" / "puma_sim.yaml"


class Commander:
    """Answers every new state with its gravity torque, stamped with the state's stamp."""

    def __init__(self, node, model, data):
        import pinocchio as pin
        from sensor_msgs.msg import JointState

        self.pin, self.model, self.data = pin, model, data
        self.zero = np.zeros(model.nv)
        self.pub = node.create_publisher(JointState, "effort_command", 10)
        self.out = JointState()
        self.out.name = [model.names[i] for i in range(1, model.njoints)]
        # the sim applies commands from one commander only, named in header.frame_id
        self.out.header.frame_id = f"/bench_sim_lockstep#{secrets.token_hex(4)}"
        self.last_ns = -1
        self.times: list[float] = []
        self.q_first = self.q_last = None
        node.create_subscription(JointState, "joint_states", self.on_state, 10)

    def on_state(self, msg):
        s = msg.header.stamp
        ns = s.sec * 1_000_000_000 + s.nanosec
        if ns <= self.last_ns:   # a re-published state we already answered
            return
        self.last_ns = ns
        self.times.append(time.perf_counter())
        q = np.frombuffer(msg.position, dtype=float)
        if self.q_first is None:
            self.q_first = q.copy()
        self.q_last = q
        tau = self.pin.rnea(self.model, self.data, q, self.zero, self.zero)
        self.out.header.stamp = s
        self.out.effort = array("d", tau.tobytes())
        self.pub.publish(self.out)


def run_profile(rclpy, domain, env, profile, steps, warmup, timeout):
    import pinocchio as pin
    from rclpy.executors import SingleThreadedExecutor

    from puma_description.robot import load_robot

    exe = ROOT / "install" / "puma_sim" / "lib" / "puma_sim" / "puma_sim"
    if not exe.exists():
        sys.exit(f"{exe} missing: build puma_sim first (colcon build --packages-select puma_sim)")
    sim = Child("puma_sim", [str(exe), "--ros-args", "--params-file", str(PARAMS),
                            "-p", "mode:=lockstep", "-p", f"profile:={profile}",
                            "-p", "initial_positions:=[0.0, 0.6, -0.9, 0.0, 0.5, 0.0]"], env)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(f"bench_commander_{os.getpid()}", context=ctx)
    model = load_robot("puma560").pin_model()
    cmd = Commander(node, model, model.createData())
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    try:
        deadline = time.monotonic() + timeout
        total = warmup + steps + 1
        while len(cmd.times) < total and time.monotonic() < deadline:
            if sim.popen.poll() is not None:
                sys.exit(f"puma_sim exited {sim.popen.returncode}:\n{sim.output()[-3000:]}")
            ex.spin_once(timeout_sec=0.1)
        if len(cmd.times) < total:
            sys.exit(f"only {len(cmd.times)} of {total} steps in {timeout} s:\n{sim.output()[-3000:]}")
        t = np.array(cmd.times[warmup:total])
        drift = float(np.max(np.abs(cmd.q_last - cmd.q_first)))
        return t, drift
    finally:
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        sim.stop()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000, help="timed steps per profile (default 5000)")
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--profiles", nargs="+", default=["ideal", "realistic"])
    ap.add_argument("--domain", type=int, default=int(os.environ.get("MINJERK_BENCH_DOMAIN", 93)))
    ap.add_argument("--timeout", type=float, default=40.0, help="s per profile")
    a = ap.parse_args()
    require_loopback("bench_sim_lockstep.py")
    import rclpy

    domain, ctx, node, ex = pick_domain(rclpy, a.domain, "bench_sim_lockstep", "bench_sim_lockstep.py")
    ex.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=ctx)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    dt = 1e-3
    print(f"Python {platform.python_version()}, {os.environ.get('RMW_IMPLEMENTATION', '?')}, "
          f"{os.cpu_count()} CPUs (shared), ROS_DOMAIN_ID {domain}, loopback discovery; "
          f"sim: SingleThreadedExecutor, commander: this process, dt = {dt * 1e3:g} ms\n")
    print("| profile | steps | wall (s) | real-time factor | step p50 (ms) | step p99 (ms) | step max (ms) "
          "| drift (rad) |")
    print("|---|---|---|---|---|---|---|---|")
    rtfs = {}
    for profile in a.profiles:
        t, drift = run_profile(rclpy, domain, env, profile, a.steps, a.warmup, a.timeout)
        d = np.diff(t) * 1e3
        wall = t[-1] - t[0]
        rtf = a.steps * dt / wall
        rtfs[profile] = rtf
        print(f"| {profile} | {a.steps} | {wall:.3f} | {rtf:.2f} | {np.percentile(d, 50):.3f} "
              f"| {np.percentile(d, 99):.3f} | {d.max():.3f} | {drift:.2e} |", flush=True)
    summary = ", ".join(f"{p} {r:.2f}x" for p, r in rtfs.items())
    ok = all(r >= 1.0 for r in rtfs.values())
    print(f"\nbench_sim_lockstep: 1 kHz lockstep round trip across processes, real-time factor "
          f"{summary} (goal >= 1x: {'met' if ok else 'NOT met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
