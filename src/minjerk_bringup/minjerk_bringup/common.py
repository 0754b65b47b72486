"""Shared pieces of the command line: paths, argument parsing of vectors and goals."""
from __future__ import annotations

import argparse
import math
import os
import pathlib
import re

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


# ------------------------------------------------------------------ --params-file, as rcl reads it
#: rcl's booleans (rcl_yaml_param_parser get_value): plain scalars only, quoted ones are strings
_RCL_TRUE = {"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_RCL_FALSE = {"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}
_RCL_INF_NAN = {".nan", ".NaN", ".NAN", ".inf", ".Inf", ".INF", "+.inf", "+.Inf", "+.INF", "-.inf", "-.Inf",
                "-.INF"}
#: what C strtol(value, &end, 0) reads whole: decimal, 0x hex, leading-0 octal
_C_INT = re.compile(r"[+-]?(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)")
#: what C strtod reads whole (decimal, inf/infinity/nan, hex floats); Python's float() also
#: takes underscores and surrounding blanks, strtod does not
_C_FLOAT = re.compile(r"[+-]?((\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|inf(inity)?|nan(\([0-9A-Za-z_]*\))?"
                      r"|0[xX]([0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)([pP][+-]?\d+)?)", re.IGNORECASE)


def _rcl_scalar(text: str, style):
    """A YAML scalar as rcl types it: quoted = string; else bool words, a C integer, a C
    double (out of range = neither), else a string. YAML tags play no part."""
    if style in ("'", '"'):
        return text
    if text in _RCL_TRUE:
        return True
    if text in _RCL_FALSE:
        return False
    if _C_INT.fullmatch(text):
        body = text.lstrip("+-")
        v = int(body, 16) if body[:2] in ("0x", "0X") else int(body, 8) if body.startswith("0") else int(body)
        v = -v if text.startswith("-") else v
        if -2**63 <= v < 2**63:  # else strtol reports ERANGE and strtod has its turn
            return v
    if text in _RCL_INF_NAN:
        return float(text.replace(".", ""))
    if _C_FLOAT.fullmatch(text):
        body = text.lstrip("+-")
        v = float.fromhex(text) if body[:2].lower() == "0x" else float(text)
        digits = re.sub(r"[eEpP].*", "", body)
        overflow = math.isinf(v) and not body.lower().startswith("inf")
        underflow = v == 0.0 and re.search(r"[1-9a-fA-F]", digits[2:] if body[:2].lower() == "0x" else digits)
        if not (overflow or underflow):  # strtod's ERANGE: rcl keeps the text as a string
            return v
    return text


def _rcl_value(node, where: str):
    import yaml

    if isinstance(node, yaml.ScalarNode):
        if node.style not in ("'", '"') and node.value == "":
            raise ValueError(f"{where}: no value")
        return _rcl_scalar(node.value, node.style)
    if isinstance(node, yaml.SequenceNode):
        if not node.value:
            return None  # rcl: not set
        items = []
        for item in node.value:
            if not isinstance(item, yaml.ScalarNode):
                raise ValueError(f"{where}: an array holds scalars only")
            items.append(_rcl_value(item, where))
        kinds = {type(v) for v in items}
        if len(kinds) > 1:
            raise ValueError(f"{where}: the values of an array must be of one type, got {sorted(k.__name__ for k in kinds)}")
        return items
    raise ValueError(f"{where}: not a parameter value")


def _params_file_sections(path) -> list[tuple[str, dict]]:
    """(node-name pattern, {parameter: value}) in file order, as rcl's YAML parser reads them:
    names nest by "/" down to ``ros__parameters``, parameter names by "."."""
    import yaml

    text = pathlib.Path(path).read_text()
    root = yaml.compose(text)
    out: list[tuple[str, dict]] = []
    if root is None:
        return out
    if not isinstance(root, yaml.MappingNode):
        raise ValueError(f"{path}: a params file is a mapping of node names")

    def params(node, prefix, into, where):
        for k, v in node.value:
            name = f"{prefix}{k.value}"
            if isinstance(v, yaml.MappingNode):
                params(v, name + ".", into, where)
            else:
                into[name] = _rcl_value(v, f"{path}: {where} {name}")

    def nodes(node, prefix):
        for k, v in node.value:
            if k.value == "ros__parameters":
                if not isinstance(v, yaml.MappingNode):
                    raise ValueError(f"{path}: {prefix or '/'}: ros__parameters is not a mapping")
                into: dict = {}
                params(v, "", into, prefix)
                out.append((prefix, into))
            elif isinstance(v, yaml.MappingNode):
                nodes(v, re.sub("/+", "/", f"{prefix}/{k.value}" if prefix else k.value))
            else:
                raise ValueError(f"{path}: {prefix}/{k.value} is neither a node nor ros__parameters")

    nodes(root, "")
    return out


def _node_name_matches(pattern: str, fqn: str) -> bool:
    """rcl's node-name match: a leading "/" is implied; ``/**`` stands for any number of
    namespace levels (none too), ``/*`` for exactly one name."""
    pattern = "/" + pattern.lstrip("/") if not pattern.startswith("/") else re.sub("^/+", "/", pattern)
    regex = "".join("(/[^/]+)*" if tok == "/**" else "/[^/]+" if tok == "/*" else re.escape(tok)
                    for tok in re.split(r"(/\*\*|/\*)", pattern) if tok)
    return re.fullmatch(regex, fqn) is not None


def params_file_overrides(paths, node_fqn: str) -> dict:
    """The parameters a node named ``node_fqn`` (e.g. "/ct_pid_controller") gets from
    ``--params-file`` ``paths`` (in their command-line order), as rclpy hands them to it.

    As rcl merges them: every section (node-name pattern) of every file, in the order each
    pattern first appeared; a pattern seen again (in a later file, or twice in one) updates
    its own values in place; every pattern that matches the node applies, in that order,
    later ones over earlier ones (so ``/**`` after ``/ct_pid_controller`` wins, before it
    loses). ``name`` and ``/name`` are two patterns. An empty array is None (rcl: not set).
    tests/test_params_file.py checks this against what real nodes load."""
    sections: dict[str, dict] = {}
    for path in paths:
        for pattern, values in _params_file_sections(path):
            sections.setdefault(pattern, {}).update(values)
    out: dict = {}
    for pattern, values in sections.items():
        if _node_name_matches(pattern, node_fqn):
            out.update(values)
    return out
