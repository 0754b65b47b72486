"""Shared pieces of the command line: paths, argument parsing of vectors and goals."""
from __future__ import annotations

import argparse
import os
import pathlib

import numpy as np

VECTOR_OPTIONS = ("--start-joints", "--goal-joints", "--goal-p", "--goal-n", "--goal-o", "--goal-a")



def __getattr__(name):
    # The paper's Section 6 move (wrist-centre positions, orientation held) is the PUMA robot
    # file's demo: PAPER_START / PAPER_GOAL read it there, {p, n, o, a} each.
    if name in ("PAPER_START", "PAPER_GOAL"):
        from puma_description.robot import load_robot

        d = load_robot("puma560").demo["start_pose" if name == "PAPER_START" else "goal_pose"]
        return {k: tuple(float(x) for x in d[k]) for k in "pnoa"}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def config_dir() -> pathlib.Path:
    from puma_description import default_config_dir

    root = os.environ.get("MINJERK_ROOT")
    if root and (pathlib.Path(root) / "config").is_dir():
        return pathlib.Path(root) / "config"
    return default_config_dir()


def executable(package: str, name: str) -> str:
    from ament_index_python.packages import get_package_prefix

    return str(pathlib.Path(get_package_prefix(package)) / "lib" / package / name)


def join_vector_args(argv):
    """Let ``--goal-p -0.2,0.4,0`` work: argparse takes '-0.2,...' for an option."""
    out, it = [], iter(argv)
    for a in it:
        if a in VECTOR_OPTIONS:
            nxt = next(it, None)
            out.append(a if nxt is None else f"{a}={nxt}")
        else:
            out.append(a)
    return out


def vector(text: str) -> np.ndarray:
    try:
        return np.array([float(x) for x in text.replace(" ", "").split(",") if x != ""])
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def add_robot_argument(p: argparse.ArgumentParser, running: bool = False) -> None:
    if running:  # a client of the running graph: the robot is the nodes'; --robot checks it
        p.add_argument("--robot", default=None,
                       help="the robot the running planner must plan for (a name in config/robots or a robot "
                            "file's path); refused if it runs another; default: whatever it runs")
        return
    p.add_argument("--robot", default="puma560",
                   help="the robot: a name in config/robots (puma560, ur5, panda) or a robot file's path "
                        "(default puma560)")


def load_robot_arg(args):
    """The Robot of ``--robot``; a bad robot file raises RobotFileError (the CLI prints one line, exit 2)."""
    from puma_description.robot import load_robot

    return load_robot(getattr(args, "robot", None) or "puma560")


def robot_ros_args(robot) -> list[str]:
    """``-p robot:=<file>`` for a node: the resolved robot file, so every node reads the same file."""
    return ["-p", f"robot:={robot.spec}"]


def add_goal_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--kind", default="", help="minmax_jerk | min_energy | cartesian_triangular | "
                   "cartesian_constant_velocity (default: the planner's default_kind)")
    p.add_argument("--start-joints", type=vector, help="q1,...,qn (rad), n = the robot's joints")
    p.add_argument("--goal-joints", type=vector, help="q1,...,qn (rad)")
    for k, what in (("p", "position x,y,z (m)"), ("n", "normal n (column 1 of R)"),
                    ("o", "orientation o (column 2 of R)"), ("a", "approach a (column 3 of R)")):
        p.add_argument(f"--goal-{k}", type=vector, help=f"goal {what}")
    p.add_argument("--duration", type=float, default=0.0, help="T (s); 0 = the minimum time T_min")
    p.add_argument("--dt", type=float, default=0.0, help="sample period (s); 0 = the default")
    p.add_argument("--configuration", default="",
                   help='IK configuration of the PUMA, e.g. "right up noflip"; default: nearest the start '
                        '(a numeric-IK robot takes "" or "nearest")')


def goal_pose(args):
    from minjerk_planner.planning import goal_pose_of

    return goal_pose_of(args.goal_p, args.goal_n, args.goal_o, args.goal_a,
                        names=("--goal-p", "--goal-n", "--goal-o", "--goal-a"))
