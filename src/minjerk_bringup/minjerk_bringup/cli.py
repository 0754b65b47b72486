"""``./minjerk``: the project's command line.

  plan      plan offline with the core (no ROS graph); --json / --csv
  call      call the running planner's service and print the response
  planner   start the planner node with config/planner.yaml
"""
from __future__ import annotations

import argparse
import os
import sys

from .common import add_goal_arguments, config_dir, executable, join_vector_args


def _exec_node(package, exe, params, extra=()):
    argv = [executable(package, exe), *extra, "--ros-args", "--params-file", str(config_dir() / params)]
    os.execv(argv[0], argv)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="minjerk", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan offline, no ROS graph")
    add_goal_arguments(p)
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--json", action="store_true", help="one JSON object with every sample")
    fmt.add_argument("--csv", action="store_true", help="CSV: time and q, qd, qdd, qddd per joint")

    c = sub.add_parser("call", help="call /minjerk_planner/plan_motion")
    add_goal_arguments(c)
    c.add_argument("--execute", action="store_true", help="also publish the trajectory for execution")
    c.add_argument("--wait", action="store_true", help="with --execute: wait for the motion summary and print it")
    c.add_argument("--json", action="store_true", help="print the response as JSON")
    c.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the service (and motion)")

    sub.add_parser("planner", help="start the minjerk_planner node (config/planner.yaml)")
    return ap


def main(argv=None) -> int:
    args = parser().parse_args(join_vector_args(sys.argv[1:] if argv is None else argv))
    if args.command == "plan":
        from . import offline

        return offline.run(args)
    if args.command == "call":
        from . import client

        return client.run(args)
    if args.command == "planner":
        _exec_node("minjerk_planner", "minjerk_planner", "planner.yaml")
    return 2


if __name__ == "__main__":
    sys.exit(main())
