#!/usr/bin/env python
"""Any arm: the IK of a whole line and a whole Cartesian plan on each shipped robot, against
the PUMA's closed form and TOPP-RA on the same joint path, in one run.

    source scripts/env.sh && python bench/bench_robots.py [--repeats N]

1. IK along the robot's demo line on the 1201-point check grid (``CartesianPath``): the PUMA's
   closed form (every point at once) against the numeric continuation (ur5: 6 joints, panda: 7).
2. ``plan()`` of ``cartesian_triangular`` on the demo line (T = the demo's duration, dt = 0.01 s)
   against TOPP-RA (spline through the same path's 1201 samples, velocity + acceleration
   constraints, 200 grid points, compute_trajectory): alternating calls, median per-pair ratio
   (goal: ours within 3x TOPP-RA's time on the same path).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

ROBOTS = ("puma560", "ur5", "panda")


def median_time(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def fmt(t):
    return f"{t * 1e3:.2f} ms" if t >= 1e-3 else f"{t * 1e6:.0f} us"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=15)
    a = ap.parse_args()
    import toppra
    import toppra.algorithm as ta
    import toppra.constraint as tc
    from minjerk_planner import continuation, ik
    from minjerk_planner.path import CartesianPath
    from minjerk_planner.planning import MotionRequest, plan
    from puma_description.robot import load_robot

    toppra.setup_logging("WARNING")
    print(f"load {os.getloadavg()[0]:.2f} at the start, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}\n")
    rows = []
    for name in ROBOTS:
        robot = load_robot(name)
        d = ik.demo_move(robot)
        solver = ik.for_robot(robot)
        T0 = solver.fkine(d.start_joints)
        from minjerk_planner.kinematics import pose_from_pnoa

        T1 = pose_from_pnoa(*d.goal_pose)

        def build():
            if continuation.ContinuationPath._CACHE is not None:
                continuation.ContinuationPath._CACHE.clear()  # time the build, not the cache
            return CartesianPath(T0, T1, d.start_joints, robot, configuration=d.configuration or None)

        path = build()
        t_path = median_time(build, a.repeats)
        s_way, q_way = path.s_grid, path.grid[0]
        vlim = np.column_stack([-robot.v_max, robot.v_max])
        alim = np.column_stack([-robot.a_max, robot.a_max])
        grid = np.linspace(0.0, 1.0, 200)

        def toppra_solve():
            sp = toppra.SplineInterpolator(s_way, q_way)
            inst = ta.TOPPRA([tc.JointVelocityConstraint(vlim), tc.JointAccelerationConstraint(alim)], sp,
                             gridpoints=grid, parametrizer="ParametrizeConstAccel")
            return inst.compute_trajectory(0.0, 0.0)

        req = MotionRequest(start_joints=d.start_joints, kind="cartesian_triangular", sample_period=0.01,
                            goal_pose=d.goal_pose, duration=d.duration, configuration=d.configuration)

        def ours():
            if continuation.ContinuationPath._CACHE is not None:
                continuation.ContinuationPath._CACHE.clear()
            return plan(req, robot)

        p = ours()
        toppra_solve()
        pairs = np.empty((a.repeats, 2))
        for i in range(a.repeats):
            t0 = time.perf_counter()
            ours()
            t1 = time.perf_counter()
            toppra_solve()
            pairs[i] = t1 - t0, time.perf_counter() - t1
        nodes = len(getattr(path, "_s_nodes", [])) or "-"
        rows.append((name, robot.n, robot.ik, nodes, t_path, float(np.median(pairs[:, 0])),
                     float(np.median(pairs[:, 1])), float(np.median(pairs[:, 0] / pairs[:, 1])), len(p.time)))
    print(f"### IK of the demo line on the 1201-point check grid, and a whole Cartesian plan vs TOPP-RA "
          f"(median of {a.repeats})\n")
    print("| robot | joints | IK | continuation nodes | `CartesianPath` (IK of 1201 points + checks) | "
          "`plan()` cartesian_triangular, 181 samples | TOPP-RA on the same path | ours / TOPP-RA |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for name, n, kind, nodes, tp, to, tt, ratio, m in rows:
        print(f"| {name} | {n} | {kind} | {nodes} | {fmt(tp)} | {fmt(to)} | {fmt(tt)} | **{ratio:.2f}** |")
    print(f"\nload {os.getloadavg()[0]:.2f} at the end. Goal: a whole Cartesian plan within 3x TOPP-RA "
          "on the same path.")
    return 0


if __name__ == "__main__":
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        sys.exit("bench_robots.py: run `source scripts/env.sh` first")
    sys.exit(main())
