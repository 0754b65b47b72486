"""``./minjerk``: the project's command line.

  plan      plan offline with the core (no ROS graph); --json / --csv
  call      call the running planner's service and print the response
  planner   start the planner node with config/planner.yaml
  bringup   start simulator, controller and planner (launch-less); Ctrl-C stops all
  errors    print the controller's tracking error at a chosen rate
  reproduce the paper's Section 6 experiment: figures, table, results, MCAP
"""
from __future__ import annotations

import argparse
import os
import sys

from .actions import EXIT_INTERRUPTED, FEEDBACK_SILENCE, SERVER_GONE_GRACE
from .common import add_goal_arguments, add_robot_argument, config_dir, executable, join_vector_args


def _exec_node(package, exe, params, extra=(), ros_args=()):
    argv = [executable(package, exe), *extra, "--ros-args", "--params-file", str(config_dir() / params), *ros_args]
    os.execv(argv[0], argv)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="minjerk", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan offline, no ROS graph")
    add_robot_argument(p)
    add_goal_arguments(p)
    from .offline import add_arguments as add_plan_arguments

    add_plan_arguments(p)
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="one JSON object with every sample")
    fmt.add_argument("--csv", action="store_true", help="CSV: time and q, qd, qdd, qddd per joint")

    c = sub.add_parser("call", help="call /minjerk_planner/plan_motion")
    add_robot_argument(c, running=True)
    add_goal_arguments(c)
    add_plan_arguments(c)
    c.add_argument("--execute", action="store_true",
                   help="also execute it: the planner sends the ExecuteTrajectory goal and answers with its goal id "
                        "once the controller accepted or refused it")
    c.add_argument("--wait", action="store_true",
                   help="with --execute: plan, send the goal from here, follow it (progress from feedback) and print "
                        "its result. Exit status 0 if it ends SUCCESSFUL, 1 refused or failed, 3 no answer: none "
                        f"within --timeout, or the planner or the controller left the graph for {SERVER_GONE_GRACE:g} "
                        f"s, or the running goal sent no feedback for {FEEDBACK_SILENCE:g} s of wall time; "
                        f"{EXIT_INTERRUPTED} on Ctrl-C (the goal is canceled)")
    c.add_argument("--omit-trajectory", action="store_true", help="leave the trajectory out of the response")
    c.add_argument("--json", action="store_true", help="print the response as JSON")
    c.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the service, for its one answer, and (with --wait) for the controller")

    pl = sub.add_parser("planner", help="start the minjerk_planner node (config/planner.yaml)")
    add_robot_argument(pl)

    b = sub.add_parser("bringup", help="start puma_sim, ct_pid_controller and minjerk_planner")
    add_robot_argument(b)
    b.add_argument("--plant", choices=("ideal", "realistic"), default=None,
                   help="plant profile (default: config/sim.yaml's)")
    b.add_argument("--mode", choices=("lockstep", "realtime"), default=None,
                   help="simulator mode (default: config/sim.yaml's)")
    b.add_argument("--single-process", action="store_true",
                   help="run the three nodes in this process (the simulator and the controller on "
                        "one executor, the planner on its own executor thread)")
    b.add_argument("--executor", choices=("events", "single"), default="events",
                   help="with --single-process: rclpy's EventsExecutor (default, faster) or the "
                        "SingleThreadedExecutor")

    e = sub.add_parser("errors", help="print /ct_pid_controller/tracking_error")
    e.add_argument("--rate", type=float, default=10.0, help="lines per second (default 10)")
    e.add_argument("--count", type=int, default=0, help="stop after this many lines (0 = until Ctrl-C)")
    e.add_argument("--json", action="store_true", help="one JSON object per line")

    r = sub.add_parser("reproduce", help="the paper's Section 6 experiment (make demo)")
    add_robot_argument(r)
    r.add_argument("--kinds", default=",".join(("minmax_jerk", "min_energy", "cartesian_triangular",
                                                 "cartesian_constant_velocity")),
                   help="comma-separated kinds (default: all four)")
    r.add_argument("--duration", type=float, default=None,
                   help="T (s) of every motion (default: the robot file's demo duration; the PUMA's is the paper's 1.8)")
    r.add_argument("--plant", default="realistic", help="ideal | realistic (default realistic)")
    r.add_argument("--out", default="results", help="output directory (default results/)")
    r.add_argument("--dt", type=float, default=0.001, help="trajectory sample period (s)")
    r.add_argument("--hold", type=float, default=0.5, help="hold at the goal after each motion (s of sim time)")
    r.add_argument("--in-process", action="store_true",
                   help="run the same cores in lockstep in this process (no DDS, no recording): the same numbers, "
                        "faster")
    r.add_argument("--study", choices=("section5",), default=None,
                   help="section5: every kind (the paper's four, the Section 5 kinds, TOPP-RA) over a sweep of "
                        "durations in closed loop, in-process; writes study.json/.csv and figures to --out")
    r.add_argument("--durations", default=None,
                   help="--study: comma-separated durations (s) above each kind's minimum (default 1.2,1.5,1.8)")
    r.add_argument("--study-kinds", default=None, help="--study: comma-separated kinds (default: all seven)")
    return ap


def main(argv=None) -> int:
    from puma_description.robot import RobotFileError

    try:
        return _main(argv)
    except RobotFileError as e:  # a bad robot file: one line, exit code 2
        print(f"minjerk: {e}", file=sys.stderr)
        return 2


def _main(argv=None) -> int:
    from .offline import join_vector_args as join_plan_vectors
    from .common import load_robot_arg, robot_ros_args

    args = parser().parse_args(join_plan_vectors(join_vector_args(sys.argv[1:] if argv is None else argv)))
    if args.command == "plan":
        from . import offline

        return offline.run(args)
    if args.command == "call":
        from . import client

        return client.run(args)
    if args.command == "planner":
        _exec_node("minjerk_planner", "minjerk_planner", "planner.yaml", ros_args=robot_ros_args(load_robot_arg(args)))
    if args.command == "bringup":
        from . import bringup

        return bringup.run(args)
    if args.command == "errors":
        from . import watch

        return watch.run_errors(args)
    if args.command == "reproduce":
        from . import reproduce

        return reproduce.run(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
