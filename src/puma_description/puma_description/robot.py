"""The robot as data: ``load_robot(name_or_path) -> Robot`` from a robot file.

A robot file (``config/robots/<name>.yaml``) names a URDF, the chain that is planned and
controlled (``base_link`` .. ``tip_link``), the limits in the ROS ``joint_limits`` overlay
convention (what ros2_control and MoveIt read), optional actuator numbers, the IK and an
optional demo move. Every core of the suite takes the one :class:`Robot` built from it:
nothing else names a joint count or a robot's number.

- ``urdf``: a path (relative to the robot file, or absolute) or ``package://<pkg>/<path>``,
  resolved through the ament index, then a pip package's data directory (``share/<pkg>`` under
  the environment, or cmeel's ``cmeel.prefix/share/<pkg>`` as example-robot-data installs it),
  then this workspace's ``src/<pkg>``.
- Movable joints of the URDF that are not on the chain are fixed at zero: the robot's URDF
  (:attr:`Robot.urdf_text`) has them as ``fixed`` joints, and its mesh references are
  absolute file paths, so PyBullet and Pinocchio load the same text.
- ``joint_limits``: per chain joint, ``has_position_limits/min_position/max_position``,
  ``has_velocity_limits/max_velocity``, ``has_acceleration_limits/max_acceleration``,
  ``has_jerk_limits/max_jerk``, ``has_effort_limits/max_effort``. What is given overrides the
  URDF's ``<limit>``. URDF has no acceleration or jerk limit, and the suite needs all five:
  a joint left without one is refused with the joint and the key to add (MoveIt's Ruckig
  smoothing assumes 1000 rad/s^3 when jerk is missing; we refuse instead).
- ``actuators`` (per joint, optional): ``armature`` (kg m^2), ``viscous`` (N m s/rad),
  ``coulomb`` (N m; one value or ``[positive, negative]``), ``stiffness`` (N m/rad) and
  ``damping`` (N m s/rad) of the joint's elasticity; absent = zero.
- ``table`` (the PUMA's robot file): the PUMA table whose numbers are the limits and
  actuators (the table stays their one source); ``joint_limits`` / ``actuators`` entries
  still override it.
- ``ik``: ``numeric`` (default) or ``puma560`` (the closed form, eight configurations; needs
  ``table``).
- ``demo``: the move ``./minjerk reproduce --robot NAME`` runs.

A bad file raises :class:`RobotFileError` with one line that says what and where.
"""
from __future__ import annotations

import math
import os
import pathlib
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import yaml

ROBOTS_DIR = "robots"
DEFAULT_ROBOT = "puma560"
IK_KINDS = ("numeric", "puma560")
MOVABLE = ("revolute", "continuous", "prismatic")
LIMIT_KEYS = {
    "position": ("has_position_limits", ("min_position", "max_position")),
    "velocity": ("has_velocity_limits", ("max_velocity",)),
    "acceleration": ("has_acceleration_limits", ("max_acceleration",)),
    "jerk": ("has_jerk_limits", ("max_jerk",)),
    "effort": ("has_effort_limits", ("max_effort",)),
}
# ros2_control keys we read but do not use (accepted so that a MoveIt/ros2_control overlay loads).
IGNORED_LIMIT_KEYS = ("has_deceleration_limits", "max_deceleration", "angle_wraps", "has_soft_limits",
                      "k_position", "k_velocity", "soft_lower_limit", "soft_upper_limit")
ACTUATOR_KEYS = ("armature", "viscous", "coulomb", "stiffness", "damping")
TOP_KEYS = ("name", "description", "urdf", "base_link", "tip_link", "joint_limits", "actuators", "ik",
            "table", "demo", "sources")
DEMO_KEYS = ("start_joints", "start_pose", "configuration", "goal_joints", "goal_pose", "duration")


class RobotFileError(ValueError):
    """A robot file that cannot be used; the message is one line naming the file and the fault."""


@dataclass(frozen=True, eq=False)
class ChainJoint:
    """One movable joint of the chain: its URDF origin (parent link -> joint frame) and axis."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4)
    axis: np.ndarray  # (3,) unit, in the joint frame


@dataclass(frozen=True, eq=False)
class Robot:
    """One serial arm: the chain, its limits (arrays over the chain's joints, SI units, rad)
    and actuators, the URDF text every simulator and model loads, and its IK kind.

    ``q_min q_max v_max a_max j_max tau_max armature viscous coulomb_pos coulomb_neg
    stiffness damping`` are ``(n,)`` arrays in chain order (``joint_names``). ``table`` is
    the PUMA table when the robot is the PUMA (its closed-form IK reads the DH numbers).
    """

    name: str
    source: str
    urdf_path: pathlib.Path
    urdf_text: str
    base_link: str
    tip_link: str
    joint_names: tuple
    chain: tuple  # ChainJoint per movable joint, base to tip
    base_to_first: np.ndarray  # (4, 4): base_link -> the first movable joint's parent link
    tip_offset: np.ndarray  # (4, 4): the last movable joint's child link -> tip_link
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray
    tau_max: np.ndarray
    armature: np.ndarray
    viscous: np.ndarray
    coulomb_pos: np.ndarray
    coulomb_neg: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    ik: str = "numeric"
    table: object = None
    demo: dict = field(default_factory=dict)
    fixed_joints: tuple = ()
    limit_sources: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def size(self) -> int:  # the number of joints, as the limit arrays' size
        return len(self.joint_names)

    @property
    def spec(self) -> str:
        """How to name this robot to a node or a CLI: its name when it is the robot file of that
        name in config/robots, else the file's path."""
        try:
            if robot_file(self.name).resolve() == pathlib.Path(self.source).resolve():
                return self.name
        except RobotFileError:
            pass
        return self.source

    def describe(self) -> str:
        """One line for banners and logs: name, joints, IK, file."""
        return f"{self.name} ({self.n} joints {self.base_link} -> {self.tip_link}, ik {self.ik}; {self.source})"

    @cached_property
    def kinematics(self):
        """The robot's kinematics (:mod:`puma_description.chain`): FK, Jacobian and its
        derivatives along a motion, vectorised over leading axes."""
        from .chain import ChainKinematics

        return ChainKinematics(self)

    def pin_model(self):
        """A new Pinocchio ``Model`` of the chain (the other movable joints fixed), built from
        :attr:`urdf_text`; joint order = ``joint_names``. Armature and friction are the
        caller's choice (the controller's and planner's models set them)."""
        import pinocchio as pin

        model = pin.buildModelFromXML(self.urdf_text)
        names = tuple(model.names[1:])
        if names != self.joint_names:
            raise RobotFileError(f"{self.source}: Pinocchio reads the chain joints as {names}, "
                                 f"the robot file as {self.joint_names}")
        return model

    def __getattr__(self, name):
        # The PUMA's closed-form kinematics reads its DH numbers (a, d, alpha, offset, ...) from the
        # table: a robot that has one lends them; its limits and actuators stay the robot's own.
        table = self.__dict__.get("table")
        if table is not None and not name.startswith("_"):
            try:
                return getattr(table, name)
            except AttributeError:
                pass
        raise AttributeError(f"robot {self.__dict__.get('name')!r} has no {name!r}")

    def within_limits(self, q, tol: float = 1e-9) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.q_min - tol) & (q <= self.q_max + tol), axis=-1)


# ---------------------------------------------------------------------------------- lookup
def default_robots_dir() -> pathlib.Path:
    from .assets import config_file

    return config_file(f"{ROBOTS_DIR}/{DEFAULT_ROBOT}.yaml").parent


def robot_file(name_or_path: str | os.PathLike | None) -> pathlib.Path:
    """The robot file for ``name_or_path``: a name of ``config/robots`` or a file path."""
    if name_or_path is None or str(name_or_path) == "":
        name_or_path = DEFAULT_ROBOT
    s = str(name_or_path)
    p = pathlib.Path(s).expanduser()
    if p.suffix in (".yaml", ".yml") or os.sep in s or p.exists():
        if not p.is_file():
            raise RobotFileError(f"robot file {s}: no such file")
        return p.resolve()
    if not s.replace("_", "").replace("-", "").isalnum():
        raise RobotFileError(f"robot {s[:80]!r}: not a robot name (letters, digits, - and _) nor a .yaml path")
    d = default_robots_dir()
    f = d / f"{s}.yaml"
    if not f.is_file():
        known = sorted(x.stem for x in d.glob("*.yaml"))
        raise RobotFileError(f"robot {s!r}: no file {f}; known robots: {', '.join(known)} "
                             "(or pass a robot file's path)")
    return f


def known_robots() -> list[str]:
    return sorted(x.stem for x in default_robots_dir().glob("*.yaml"))


def _pip_share_dirs(pkg: str):
    prefixes = {sys.prefix, sys.base_prefix, os.environ.get("VIRTUAL_ENV", sys.prefix)}
    for prefix in prefixes:
        yield pathlib.Path(prefix) / "share" / pkg
        for sp in pathlib.Path(prefix).glob("lib/python3*/site-packages"):
            yield sp / "cmeel.prefix" / "share" / pkg
    for entry in sys.path:
        if entry.endswith("site-packages"):
            yield pathlib.Path(entry) / "cmeel.prefix" / "share" / pkg


def package_dir(pkg: str) -> pathlib.Path:
    """Where ``package://<pkg>/`` points: the ament index, a pip package's data dir, this
    workspace's ``src/<pkg>``."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return pathlib.Path(get_package_share_directory(pkg))
    except Exception:  # not in the ament index (or no index on this path)
        pass
    for d in _pip_share_dirs(pkg):
        if d.is_dir():
            return d
    for parent in pathlib.Path(__file__).resolve().parents:
        if (parent / "src" / pkg).is_dir():
            return parent / "src" / pkg
    raise FileNotFoundError(f"package://{pkg}: not in the ament index, nor installed as a pip package's "
                            f"data (share/{pkg}), nor in this workspace's src/")


def resolve_uri(uri: str, base_dir: pathlib.Path) -> pathlib.Path:
    """A file for ``uri``: ``package://pkg/path``, ``file://path``, or a path (relative to ``base_dir``)."""
    if uri.startswith("package://"):
        rest = uri[len("package://"):]
        pkg, _, sub = rest.partition("/")
        return package_dir(pkg) / sub
    if uri.startswith("file://"):
        uri = uri[len("file://"):]
    p = pathlib.Path(uri).expanduser()
    return p if p.is_absolute() else (base_dir / p)


# ---------------------------------------------------------------------------------- URDF
def _floats(text, n, what):
    try:
        vals = [float(x) for x in (text or "").split()] if text else [0.0] * n
    except ValueError:  # a word where a number belongs: reported below with what it is
        vals = []
    if len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what} must be {n} finite numbers, got {text!r}")
    return np.array(vals)


def origin_matrix(xyz, rpy) -> np.ndarray:
    """URDF origin: translation ``xyz`` and fixed-axis roll-pitch-yaw ``rpy`` (R = Rz Ry Rx)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = xyz
    return T


def _parse_urdf(text: str, where: str):
    try:
        root = ET.fromstring(text)
    except ET.ParseError as e:
        raise RobotFileError(f"{where}: the URDF does not parse ({e})") from None
    if root.tag != "robot":
        raise RobotFileError(f"{where}: the URDF's root element is <{root.tag}>, not <robot>")
    links = {ln.get("name") for ln in root.findall("link")}
    joints = {}
    for j in root.findall("joint"):
        name, jtype = j.get("name"), j.get("type")
        par, chi = j.find("parent"), j.find("child")
        if not name or par is None or chi is None:
            raise RobotFileError(f"{where}: a <joint> without name, parent or child")
        o = j.find("origin")
        try:
            xyz = _floats(o.get("xyz") if o is not None else None, 3, f"joint {name} origin xyz")
            rpy = _floats(o.get("rpy") if o is not None else None, 3, f"joint {name} origin rpy")
            ax = j.find("axis")
            axis = _floats(ax.get("xyz") if ax is not None else "1 0 0", 3, f"joint {name} axis")
        except ValueError as e:
            raise RobotFileError(f"{where}: {e}") from None
        joints[name] = dict(name=name, type=jtype, parent=par.get("link"), child=chi.get("link"),
                            origin=origin_matrix(xyz, rpy), axis=axis, element=j)
    return root, links, joints


def _chain(links, joints, base, tip, where):
    for what, link in (("base_link", base), ("tip_link", tip)):
        if link not in links:
            raise RobotFileError(f"{where}: {what} {link!r} is not a link of the URDF "
                                 f"(links: {', '.join(sorted(links))[:300]})")
    by_child = {j["child"]: j for j in joints.values()}
    path, link = [], tip
    while link != base:
        j = by_child.get(link)
        if j is None:
            raise RobotFileError(f"{where}: tip_link {tip!r} does not descend from base_link {base!r}")
        path.append(j)
        link = j["parent"]
    return path[::-1]


def _check_meshes(root, base_dir, where):
    for m in root.iter("mesh"):
        fn = m.get("filename", "")
        try:
            p = resolve_uri(fn, base_dir)
        except FileNotFoundError as e:
            raise RobotFileError(f"{where}: mesh {fn}: {e}") from None
        if not p.is_file():
            raise RobotFileError(f"{where}: mesh {fn} is missing ({p})")
        m.set("filename", str(p))


# ---------------------------------------------------------------------------------- limits
def _number(value, where, positive=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RobotFileError(f"{where} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise RobotFileError(f"{where} must be finite, got {value!r}")
    if positive and not v > 0:
        raise RobotFileError(f"{where} must be positive, got {value!r}")
    return v


def _urdf_limits(j):
    lim = j["element"].find("limit")
    out = {}
    if lim is None:
        return out
    for attr, key in (("lower", "min_position"), ("upper", "max_position"), ("velocity", "max_velocity"),
                      ("effort", "max_effort")):
        if lim.get(attr) is not None:
            try:
                out[key] = float(lim.get(attr))
            except ValueError:  # a word: _limits refuses it with the joint and the key
                out[key] = lim.get(attr)
    if j["type"] == "continuous":
        out.pop("min_position", None)
        out.pop("max_position", None)
    return out


def _limits(chain, overlay, table_limits, where):
    names = [j["name"] for j in chain]
    overlay = overlay or {}
    if not isinstance(overlay, dict):
        raise RobotFileError(f"{where}: joint_limits must map joint names to their limits")
    for name in overlay:
        if name not in names:
            raise RobotFileError(f"{where}: joint_limits names {name!r}, which is not a joint of the chain "
                                 f"({', '.join(names)})")
    out = {k: np.zeros(len(chain)) for k in ("q_min", "q_max", "v_max", "a_max", "j_max", "tau_max")}
    sources = {}
    for i, j in enumerate(chain):
        name = j["name"]
        given = overlay.get(name) or {}
        if not isinstance(given, dict):
            raise RobotFileError(f"{where}: joint_limits.{name} must be a mapping of limit keys")
        known = {k for flag, vals in LIMIT_KEYS.values() for k in (flag, *vals)} | set(IGNORED_LIMIT_KEYS)
        for k in given:
            if k not in known:
                raise RobotFileError(f"{where}: joint_limits.{name}.{k} is not a joint_limits key "
                                     f"(keys: {', '.join(sorted(known - set(IGNORED_LIMIT_KEYS)))})")
        base = {**_urdf_limits(j), **table_limits.get(name, {})}
        for kind, (flag, keys) in LIMIT_KEYS.items():
            has = given.get(flag)
            if has is not None and not isinstance(has, bool):
                raise RobotFileError(f"{where}: joint_limits.{name}.{flag} must be true or false, got {has!r}")
            if has is False:
                raise RobotFileError(f"{where}: joint {name}: {flag} is false, but the suite plans and checks "
                                     f"every {kind} limit; give {', '.join(keys)}")
            vals = []
            for k in keys:
                if k in given:
                    vals.append(_number(given[k], f"{where}: joint_limits.{name}.{k}", positive=k.startswith("max_")
                                        and kind != "position"))
                    sources[(name, k)] = "robot file"
                elif k in base:
                    vals.append(_number(base[k], f"{where}: joint {name} {k} (URDF/table)",
                                        positive=kind != "position"))
                    sources[(name, k)] = "table" if k in table_limits.get(name, {}) else "URDF"
                else:
                    hint = " (URDF has no acceleration or jerk limits)" if kind in ("acceleration", "jerk") else ""
                    raise RobotFileError(f"{where}: joint {name} has no {kind} limit{hint}: add "
                                         f"joint_limits.{name}.{flag}: true and {', '.join(keys)}")
            if kind == "position":
                if not vals[0] < vals[1]:
                    raise RobotFileError(f"{where}: joint {name}: min_position {vals[0]} is not below "
                                         f"max_position {vals[1]}")
                out["q_min"][i], out["q_max"][i] = vals
            else:
                out[{"velocity": "v_max", "acceleration": "a_max", "jerk": "j_max", "effort": "tau_max"}[kind]][i] = vals[0]
    return out, sources


def _actuators(chain, given, table_act, where):
    names = [j["name"] for j in chain]
    n = len(names)
    out = {k: np.zeros(n) for k in ("armature", "viscous", "coulomb_pos", "coulomb_neg", "stiffness", "damping")}
    for k, v in table_act.items():
        out[k] = np.array(v, dtype=float)
    given = given or {}
    if not isinstance(given, dict):
        raise RobotFileError(f"{where}: actuators must map joint names to their actuator numbers")
    for name, vals in given.items():
        if name not in names:
            raise RobotFileError(f"{where}: actuators names {name!r}, which is not a joint of the chain "
                                 f"({', '.join(names)})")
        if not isinstance(vals, dict):
            raise RobotFileError(f"{where}: actuators.{name} must be a mapping")
        i = names.index(name)
        for k, v in vals.items():
            w = f"{where}: actuators.{name}.{k}"
            if k not in ACTUATOR_KEYS:
                raise RobotFileError(f"{w} is not an actuator key (keys: {', '.join(ACTUATOR_KEYS)})")
            if k == "coulomb":
                pair = v if isinstance(v, (list, tuple)) else [v, v]
                if len(pair) != 2:
                    raise RobotFileError(f"{w} must be one value or [positive, negative], got {v!r}")
                cp, cn = (abs(_number(x, w)) for x in pair)
                out["coulomb_pos"][i], out["coulomb_neg"][i] = cp, cn
            else:
                x = _number(v, w)
                if x < 0:
                    raise RobotFileError(f"{w} must be >= 0, got {v!r}")
                out[k][i] = x
    return out


def _table_numbers(table):
    names = table.joint_names
    lim = {name: {"min_position": float(table.q_min[i]), "max_position": float(table.q_max[i]),
                  "max_velocity": float(table.v_max[i]), "max_acceleration": float(table.a_max[i]),
                  "max_jerk": float(table.j_max[i]), "max_effort": float(table.tau_max[i])}
           for i, name in enumerate(names)}
    act = {"armature": table.armature, "viscous": table.viscous, "coulomb_pos": table.coulomb_pos,
           "coulomb_neg": table.coulomb_neg}
    return lim, act


# ---------------------------------------------------------------------------------- load
def load_robot(name_or_path: str | os.PathLike | None = None) -> Robot:
    """The :class:`Robot` of a robot file: a name in ``config/robots`` or a path (module docstring)."""
    if isinstance(name_or_path, Robot):
        return name_or_path
    path = robot_file(name_or_path)
    where = str(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise RobotFileError(f"{where}: not YAML ({str(e).splitlines()[0]})") from None
    if not isinstance(raw, dict):
        raise RobotFileError(f"{where}: a robot file is a mapping of keys ({', '.join(TOP_KEYS)})")
    for k in raw:
        if k not in TOP_KEYS:
            raise RobotFileError(f"{where}: unknown key {k!r} (keys: {', '.join(TOP_KEYS)})")
    for k in ("urdf", "base_link", "tip_link"):
        if not isinstance(raw.get(k), str) or not raw[k]:
            raise RobotFileError(f"{where}: {k} is missing (a string)")
    ik = raw.get("ik", "numeric")
    if ik not in IK_KINDS:
        raise RobotFileError(f"{where}: ik {str(ik)[:40]!r} is not one of {', '.join(IK_KINDS)}")
    base_dir = path.parent
    try:
        urdf_path = resolve_uri(raw["urdf"], base_dir)
    except FileNotFoundError as e:
        raise RobotFileError(f"{where}: urdf {raw['urdf']}: {e}") from None
    if not urdf_path.is_file():
        raise RobotFileError(f"{where}: urdf {raw['urdf']}: no such file ({urdf_path})")
    uwhere = f"{where}: {urdf_path.name}"
    root, links, joints = _parse_urdf(urdf_path.read_text(), uwhere)
    _check_meshes(root, urdf_path.parent, uwhere)
    chain_all = _chain(links, joints, raw["base_link"], raw["tip_link"], uwhere)
    chain = [j for j in chain_all if j["type"] in MOVABLE]
    if not chain:
        raise RobotFileError(f"{uwhere}: the chain {raw['base_link']} -> {raw['tip_link']} has no movable joint")
    for j in chain:
        if j["type"] == "prismatic":
            raise RobotFileError(f"{uwhere}: joint {j['name']} is prismatic; the suite plans revolute chains only")
        if np.linalg.norm(j["axis"]) < 1e-9:
            raise RobotFileError(f"{uwhere}: joint {j['name']} has a zero axis")
    for j in chain_all:
        if j["type"] not in MOVABLE + ("fixed",):
            raise RobotFileError(f"{uwhere}: joint {j['name']} of the chain has type {j['type']!r} "
                                 "(revolute, continuous or fixed only)")
    chain_names = {j["name"] for j in chain}
    fixed = []
    for name, j in joints.items():
        if j["type"] in MOVABLE + ("floating", "planar") and name not in chain_names:
            j["element"].set("type", "fixed")
            fixed.append(name)
    table = None
    table_lim, table_act = {}, {}
    if raw.get("table") is not None:
        from .table import load_table

        try:
            table = load_table(resolve_uri(str(raw["table"]), base_dir))
        except (OSError, ValueError, KeyError) as e:
            raise RobotFileError(f"{where}: table {raw['table']}: {e}") from None
        if tuple(table.joint_names) != tuple(j["name"] for j in chain):
            raise RobotFileError(f"{where}: the table's joints {table.joint_names} are not the chain's "
                                 f"{tuple(j['name'] for j in chain)}")
        table_lim, table_act = _table_numbers(table)
    if ik == "puma560" and table is None:
        raise RobotFileError(f"{where}: ik puma560 (the closed form) needs the PUMA table: add table: <file>")
    lims, sources = _limits(chain, raw.get("joint_limits"), table_lim, where)
    act = _actuators(chain, raw.get("actuators"), table_act, where)
    for i, j in enumerate(chain):
        if j["type"] == "continuous":
            # Pinocchio models a continuous joint with (cos, sin), nq != n: in the robot's URDF it is
            # the revolute joint with the robot file's limits that the suite plans it as.
            j["element"].set("type", "revolute")
            lim = j["element"].find("limit")
            if lim is None:
                lim = ET.SubElement(j["element"], "limit")
            for attr, key in (("lower", "q_min"), ("upper", "q_max"), ("velocity", "v_max"), ("effort", "tau_max")):
                lim.set(attr, repr(float(lims[key][i])))
    demo = raw.get("demo") or {}
    if not isinstance(demo, dict) or any(k not in DEMO_KEYS for k in demo):
        raise RobotFileError(f"{where}: demo is a mapping of {', '.join(DEMO_KEYS)}")
    # Fixed transforms around the movable joints (fixed joints of the chain folded in).
    pre = np.eye(4)
    cj = []
    acc = np.eye(4)
    for j in chain_all:
        if j["type"] == "fixed":
            acc = acc @ j["origin"]
            continue
        if not cj:
            pre, acc = acc, np.eye(4)
            origin = j["origin"]
        else:
            origin = acc @ j["origin"]
            acc = np.eye(4)
        cj.append(ChainJoint(j["name"], j["type"], j["parent"], j["child"], origin,
                             j["axis"] / np.linalg.norm(j["axis"])))
    tip_offset = acc
    # the first joint's origin is relative to its parent link; fold base -> parent into it
    first = cj[0]
    cj[0] = ChainJoint(first.name, first.type, first.parent, first.child, pre @ first.origin, first.axis)
    return Robot(
        name=str(raw.get("name") or path.stem), source=where, urdf_path=urdf_path,
        urdf_text=ET.tostring(root, encoding="unicode"), base_link=raw["base_link"], tip_link=raw["tip_link"],
        joint_names=tuple(j.name for j in cj), chain=tuple(cj), base_to_first=pre, tip_offset=tip_offset,
        **lims, **act, ik=ik, table=table, demo=demo, fixed_joints=tuple(fixed), limit_sources=sources)
