"""``./minjerk plan``: plan offline with the planner core, no ROS graph.

:func:`add_arguments` adds the options beyond the goal (timing, a moving start,
vias, the Section 5 cost weights) to the ``plan`` subcommand's parser."""
from __future__ import annotations

import csv
import json
import sys

import numpy as np

DEFAULT_DT = 0.01
# Options whose value may start with a minus sign (joined as --opt=value before parsing).
VECTOR_OPTIONS = ("--start-velocities", "--start-accelerations", "--via", "--cost-weights")


def add_arguments(p) -> None:
    """The ``plan`` options beyond ``common.add_goal_arguments``."""
    from .common import vector

    p.add_argument("--timing", default="", help="kinematic (default: the v/a/j limits, eq. 3.16) | dynamic "
                   "(also the torque limits with the controller's model)")
    p.add_argument("--start-velocities", type=vector, help="q'1,...,q'n (rad/s) at the start; default rest "
                   "(joint kinds only)")
    p.add_argument("--start-accelerations", type=vector, help="q''1,...,q''n (rad/s^2) at the start; default rest")
    p.add_argument("--via", type=vector, action="append", default=None,
                   help="q1,...,qn (rad): a via point; repeat in order (joint kinds only)")
    p.add_argument("--cost-weights", type=vector, help="R1,...,Rn: the diagonal of R of cartesian_min_energy")


def join_vector_args(argv):
    """Let ``--via -0.2,0.4,...`` work (argparse takes '-0.2,...' for an option)."""
    out, it = [], iter(argv)
    for a in it:
        nxt = None
        if a in VECTOR_OPTIONS:
            nxt = next(it, None)
        out.append(a if nxt is None else f"{a}={nxt}")
    return out


def run(args) -> int:
    # Imported here: the parser (add_arguments) is built for every subcommand.
    from minjerk_planner.planning import MotionRequest, PlanningError, plan
    from puma_description.robot import RobotFileError

    from .common import load_robot_arg

    try:
        table = load_robot_arg(args)
    except RobotFileError as e:
        print(f"minjerk plan: {e}", file=sys.stderr)
        return 2
    try:
        from .common import goal_pose

        pose = goal_pose(args)
        if args.start_joints is None:
            raise ValueError(f"--start-joints q1,...,q{table.n} is required offline (no /joint_states to read)")
        if pose is None and args.goal_joints is None:
            raise ValueError("give --goal-joints or --goal-p/--goal-n/--goal-o/--goal-a")
        vias = getattr(args, "via", None)
        p = plan(MotionRequest(start_joints=args.start_joints, kind=args.kind or "minmax_jerk",
                               sample_period=args.dt or DEFAULT_DT, goal_joints=args.goal_joints,
                               goal_pose=pose, duration=args.duration, configuration=args.configuration,
                               start_velocities=getattr(args, "start_velocities", None),
                               start_accelerations=getattr(args, "start_accelerations", None),
                               via_joints=_via_rows(vias, table.n),
                               timing=getattr(args, "timing", ""),
                               cost_weights=getattr(args, "cost_weights", None)),
                 table)
    except (PlanningError, ValueError) as e:
        print(f"minjerk plan: {e}", file=sys.stderr)
        return 2
    if args.json:
        json.dump({
            "kind": p.kind, "duration": p.duration, "t_min": p.t_min,
            "t_min_per_joint": p.t_min_per_joint.tolist(),
            "velocity_limits": table.v_max.tolist(), "acceleration_limits": table.a_max.tolist(),
            "robot": table.name, "joint_names": list(p.joint_names), "configuration": p.configuration,
            "time": p.time.tolist(), "positions": p.q.tolist(), "velocities": p.qd.tolist(),
            "accelerations": p.qdd.tolist(), "jerks": p.qddd.tolist(),
            "timing": p.timing, "jerk_limits": p.jerk_limits.tolist(), "effort_limits": p.effort_limits.tolist(),
            "via_times": p.via_times.tolist(), "binding_limit": p.binding_limit,
            "peak_velocity": p.peak_velocity.tolist(), "peak_acceleration": p.peak_acceleration.tolist(),
            "peak_jerk": p.peak_jerk.tolist(),
            **({"peak_effort": p.peak_effort.tolist()} if p.peak_effort is not None else {}),
        }, sys.stdout)
        sys.stdout.write("\n")
    elif args.csv:
        w = csv.writer(sys.stdout)
        cols = [f"{q}_{n}" for q in ("q", "qd", "qdd", "qddd") for n in p.joint_names]
        w.writerow(["time", *cols])
        data = np.column_stack([p.time, p.q, p.qd, p.qdd, p.qddd])
        w.writerows([f"{x:.12g}" for x in row] for row in data)
    else:
        print(f"robot {table.describe()}")
        print_summary(p.kind, p.duration, p.t_min, p.t_min_per_joint, p.peak_velocity,
                      p.peak_acceleration, p.peak_jerk, p.joint_names, p.configuration, p.message)
        if p.binding_limit:
            print(f"  T_min set by: {p.binding_limit}")
        if p.via_times.size:
            print(f"  via times (s): {', '.join(f'{x:.4f}' for x in p.via_times)}")
        if p.peak_effort is not None:
            print(f"  peak |torque| (N m): {', '.join(f'{x:.2f}' for x in p.peak_effort)}"
                  f"  (limits {', '.join(f'{x:.0f}' for x in p.effort_limits)})")
    return 0


def _via_rows(vias, n):
    """The repeated ``--via`` vectors as (k, n) rows (each must have n values)."""
    if not vias:
        return None
    for k, v in enumerate(vias):
        if len(v) != n:
            raise ValueError(f"--via number {k + 1} must have {n} values (q1,...,q{n}), got {len(v)}")
    return np.array(vias)


def print_summary(kind, duration, t_min, t_min_j, pv, pa, pj, names, configuration, message, out=sys.stdout):
    print(f"{kind}: T = {duration:.4f} s, T_min = {t_min:.4f} s, configuration {configuration!r}", file=out)
    # an omit_trajectory answer carries no joint names: number the joints its peaks describe
    names = list(names) or [f"joint {i + 1}" for i in range(len(pv))]
    w = max([8, *(len(n) for n in names)])
    print(f"  {'joint':<{w}} {'T_min_i (s)':>11} {'|v| (rad/s)':>12} {'|a| (rad/s2)':>13} {'|j| (rad/s3)':>13}", file=out)
    for i, n in enumerate(names):
        # No per-joint T_min for the Section 5 kinds and through vias (the joints share one solution).
        ti = f"{t_min_j[i]:>11.4f}" if len(t_min_j) == len(names) else f"{'-':>11}"
        print(f"  {n:<{w}} {ti} {pv[i]:>12.4f} {pa[i]:>13.4f} {pj[i]:>13.2f}", file=out)
    if message:
        print(f"  {message}", file=out)
