"""``./minjerk plan``: plan offline with the planner core, no ROS graph."""
from __future__ import annotations

import csv
import json
import sys

import numpy as np

from minjerk_planner.planning import MotionRequest, PlanningError, plan
from puma_description import load_table

DEFAULT_DT = 0.01


def run(args) -> int:
    table = load_table()
    try:
        from .common import goal_pose

        pose = goal_pose(args)
        if args.start_joints is None:
            raise ValueError("--start-joints q1,...,q6 is required offline (no /joint_states to read)")
        if pose is None and args.goal_joints is None:
            raise ValueError("give --goal-joints or --goal-p/--goal-n/--goal-o/--goal-a")
        p = plan(MotionRequest(start_joints=args.start_joints, kind=args.kind or "minmax_jerk",
                               sample_period=args.dt or DEFAULT_DT, goal_joints=args.goal_joints,
                               goal_pose=pose, duration=args.duration, configuration=args.configuration),
                 table)
    except (PlanningError, ValueError) as e:
        print(f"minjerk plan: {e}", file=sys.stderr)
        return 2
    if args.json:
        json.dump({
            "kind": p.kind, "duration": p.duration, "t_min": p.t_min,
            "t_min_per_joint": p.t_min_per_joint.tolist(),
            "velocity_limits": table.v_max.tolist(), "acceleration_limits": table.a_max.tolist(),
            "joint_names": list(p.joint_names), "configuration": p.configuration,
            "time": p.time.tolist(), "positions": p.q.tolist(), "velocities": p.qd.tolist(),
            "accelerations": p.qdd.tolist(), "jerks": p.qddd.tolist(),
        }, sys.stdout)
        sys.stdout.write("\n")
    elif args.csv:
        w = csv.writer(sys.stdout)
        cols = [f"{q}_{n}" for q in ("q", "qd", "qdd", "qddd") for n in p.joint_names]
        w.writerow(["time", *cols])
        data = np.column_stack([p.time, p.q, p.qd, p.qdd, p.qddd])
        w.writerows([f"{x:.12g}" for x in row] for row in data)
    else:
        print_summary(p.kind, p.duration, p.t_min, p.t_min_per_joint, p.peak_velocity,
                      p.peak_acceleration, p.peak_jerk, p.joint_names, p.configuration, p.message)
    return 0


def print_summary(kind, duration, t_min, t_min_j, pv, pa, pj, names, configuration, message, out=sys.stdout):
    print(f"{kind}: T = {duration:.4f} s, T_min = {t_min:.4f} s, configuration {configuration!r}", file=out)
    print(f"  {'joint':<8} {'T_min_i (s)':>11} {'|v| (rad/s)':>12} {'|a| (rad/s2)':>13} {'|j| (rad/s3)':>13}", file=out)
    for i, n in enumerate(names):
        print(f"  {n:<8} {t_min_j[i]:>11.4f} {pv[i]:>12.4f} {pa[i]:>13.4f} {pj[i]:>13.2f}", file=out)
    if message:
        print(f"  {message}", file=out)
