"""The plant of any serial arm: PyBullet rigid-body dynamics plus actuator effects (no rclpy).

One ``Plant`` owns one PyBullet client (DIRECT unless ``gui``) with the robot's URDF
(``Robot.urdf_text`` of ``puma_description.robot``: the chain's joints movable, every
other joint fixed, mesh paths absolute; see :func:`plant_urdf`) loaded as a fixed-base
multibody, ``URDF_USE_INERTIA_FROM_FILE`` (DIRECT: ``URDF_IGNORE_VISUAL_SHAPES``), gravity and
time step set, the default velocity motors disabled (``VELOCITY_CONTROL`` with
force 0), link and joint damping 0 and ``maxJointVelocity`` raised. Each
``step(tau_cmd)`` advances one ``dt`` with PyBullet's semi-implicit Euler
(``qd+ = qd + dt qdd``, ``q+ = q + dt qd+``).

Profiles (``config/sim.yaml``, read with ``load_sim_config``) switch on, in the
order a command meets them::

    tau_cmd -> [command delay, N steps] -> [saturation at +-tau_max]
            -> [first-order lag, bandwidth f] = tau          (PlantState.tau)
    (M(q) + Ia) qdd + h(q, qd) = tau - f(qd)                  ([armature], [friction])
    q, qd -> [encoder quantisation] -> PlantState.q, .qd

``tau`` (``PlantState.tau``) is the torque the actuators deliver at the joints;
friction is reported separately (``Plant.friction_torque``, the torque friction
exerts, opposite to the motion).

PyBullet has no rotor inertia. With ``armature`` on, the plant hands PyBullet

    tau_bullet = h + M (M + Ia)^-1 (tau - f - h)

(computed as ``rnea(model, q, qd, aba(model_Ia, q, qd, tau - f))`` with
Pinocchio on the plant's own URDF, ``model_Ia.armature = Ia``), so that
PyBullet's ``qdd = M^-1 (tau_bullet - h)`` is the armature-laden
``(M + Ia)^-1 (tau - f - h)``. One step therefore equals Pinocchio ``aba``
with ``model.armature = robot.armature``. PyBullet still enforces the robot's
position limits on top (``limit_hit`` reports them).

Every number of the arm comes from the :class:`~puma_description.robot.Robot`: joint
names and order, position limits (written into the URDF PyBullet loads, so that a robot
file's ``joint_limits`` narrower than its URDF are the stops), ``tau_max`` (saturation),
``armature``, ``viscous``, ``coulomb_pos/neg``, and the gear ratios behind the encoder
resolution (the PUMA table's ``G``; a robot without gear ratios gets the profile's
``encoder.default_gear_ratio``). A robot file without actuator numbers has zero
armature and friction: its ``realistic`` plant adds lag, quantisation and saturation only.

Coulomb friction follows roboticstoolbox's ``Link.friction`` (asymmetric
levels chosen by the sign of the *joint* velocity, ``|G|`` scaling, so
negative gear ratios need no care), smoothed as ``tanh(qd / width)``.

``brake()`` is an ideal brake: the step's joint torque is chosen so that the
integrated velocity is ``(q_hold - q) / dt`` with ``q_hold`` the position at the
first of consecutive brake calls, i.e. the arm stops dead in one step and then
holds ``q_hold`` exactly (no drift). The torque needed is unbounded (it is the
brake's, not the motors') and is reported as ``PlantState.tau``. The actuator
state (lag, delay line) is set to that torque clipped to ``tau_max``, so that
releasing the brake starts from a holding torque rather than from zero.

The plant starts at :func:`default_positions` (the robot's ``demo.start_joints``, else 0
where 0 is inside a joint's limits, else the middle of its range), at rest, ``t = 0``.
"""
from __future__ import annotations

import collections
import copy
import ctypes
import math
import operator
import os
import pathlib
import sys
import tempfile
import xml.etree.ElementTree as ET
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import yaml

from puma_description import config_file, friction_torque
from puma_description.friction import FrictionLaw
from puma_description.robot import Robot, load_robot

SIM_FILE = "sim.yaml"
PROFILES = ("ideal", "realistic")


def _import_pybullet_quietly():
    """Import pybullet without its build-time line (a C printf, to stderr in this build)."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = {fd: os.dup(fd) for fd in (1, 2)}
    except (OSError, ValueError, AttributeError):
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in saved:
            os.dup2(devnull, fd)
        import pybullet

        try:  # flush C stdio while it still points at /dev/null
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
    finally:
        for fd, copy_fd in saved.items():
            os.dup2(copy_fd, fd)
            os.close(copy_fd)
        os.close(devnull)
    return pybullet


pb = _import_pybullet_quietly()


# ----------------------------------------------------------------------------- config

_PROFILE_KEYS = {
    "armature": bool,
    "friction": {"viscous": bool, "coulomb": bool, "coulomb_tanh_width": float},
    "saturation": bool,
    "actuator_lag": {"enabled": bool, "bandwidth_hz": float},
    "command_delay_steps": int,
    "payload": {"mass": float, "com": list, "inertia": list},
    "encoder": {"enabled": bool, "lines": int, "quadrature": int, "velocity": str, "default_gear_ratio": float},
}
_COMMON_KEYS = {"gravity": list, "max_joint_velocity": float, "limit_tolerance": float}


def default_sim_config_path() -> pathlib.Path:
    """The suite's ``sim.yaml`` (``puma_description.config_file``: one lookup rule for all)."""
    return config_file(SIM_FILE)


def _check_keys(where: str, raw, spec) -> None:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: expected a mapping, got {raw!r}")
    missing = set(spec) - set(raw)
    unknown = set(raw) - set(spec)
    if missing or unknown:
        raise ValueError(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(unknown)}")
    for key, kind in spec.items():
        value = raw[key]
        if isinstance(kind, dict):
            _check_keys(f"{where}.{key}", value, kind)
        elif kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{where}.{key}: expected a finite number, got {value!r}")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{where}.{key}: expected an integer, got {value!r}")
        elif not isinstance(value, kind):
            raise ValueError(f"{where}.{key}: expected {kind.__name__}, got {value!r}")


def validate_sim_config(cfg: dict) -> dict:
    """Check a flat profile dict (as ``load_sim_config`` returns); raise ValueError naming the key."""
    where = f"sim config ({cfg.get('source', '?')}, profile {cfg.get('profile', '?')})"
    body = {k: v for k, v in cfg.items() if k not in ("profile", "source")}
    _check_keys(where, body, {**_COMMON_KEYS, **_PROFILE_KEYS})
    if len(cfg["gravity"]) != 3:
        raise ValueError(f"{where}.gravity: need 3 components")
    if cfg["max_joint_velocity"] <= 0 or cfg["limit_tolerance"] < 0:
        raise ValueError(f"{where}: max_joint_velocity must be > 0 and limit_tolerance >= 0")
    if cfg["friction"]["coulomb_tanh_width"] <= 0:
        raise ValueError(f"{where}.friction.coulomb_tanh_width must be > 0 (rad/s)")
    if cfg["actuator_lag"]["bandwidth_hz"] <= 0:
        raise ValueError(f"{where}.actuator_lag.bandwidth_hz must be > 0")
    if cfg["command_delay_steps"] < 0:
        raise ValueError(f"{where}.command_delay_steps must be >= 0")
    p = cfg["payload"]
    if p["mass"] < 0 or len(p["com"]) != 3 or len(p["inertia"]) != 3 or min(p["inertia"]) < 0:
        raise ValueError(f"{where}.payload: mass >= 0, com and inertia of 3 values, inertia >= 0")
    e = cfg["encoder"]
    if e["lines"] <= 0 or e["quadrature"] <= 0 or e["default_gear_ratio"] <= 0:
        raise ValueError(f"{where}.encoder: lines, quadrature and default_gear_ratio must be positive")
    if e["velocity"] not in ("exact", "difference"):
        raise ValueError(f"{where}.encoder.velocity must be 'exact' or 'difference', got {e['velocity']!r}")
    return cfg


def load_sim_config(path=None, profile: str | None = None) -> dict:
    """One plant profile of ``config/sim.yaml`` as a flat dict.

    Keys: ``profile``, ``source`` (the file), the ``common`` keys (``gravity``,
    ``max_joint_velocity``, ``limit_tolerance``) and the profile's keys
    (``armature``, ``friction``, ``saturation``, ``actuator_lag``,
    ``command_delay_steps``, ``payload``, ``encoder``). ``profile`` defaults to
    the file's ``default_profile``. The dict is a fresh copy: edit it freely.
    """
    path = pathlib.Path(path) if path else default_sim_config_path()
    raw = yaml.safe_load(path.read_text())
    if not isinstance(raw, dict) or "profiles" not in raw or "common" not in raw:
        raise ValueError(f"{path}: expected top-level keys default_profile, common, profiles")
    name = profile if profile is not None else raw.get("default_profile")
    if name not in raw["profiles"]:
        raise ValueError(f"{path}: no plant profile {name!r}; the file has {sorted(raw['profiles'])}")
    cfg = {"profile": name, "source": str(path)}
    cfg.update(copy.deepcopy(raw["common"]))
    cfg.update(copy.deepcopy(raw["profiles"][name]))
    return validate_sim_config(cfg)


def as_robot(robot) -> Robot:
    """``robot`` as a :class:`Robot`: a Robot, or a robot name / robot file path (``load_robot``)."""
    if isinstance(robot, Robot):
        return robot
    if robot is None or isinstance(robot, (str, os.PathLike)):
        return load_robot(robot)
    raise TypeError(f"the plant takes a Robot (puma_description.robot.load_robot) or a robot name or "
                    f"robot file path, got a {type(robot).__name__}")


def default_positions(robot) -> np.ndarray:
    """Where an arm starts when nobody says: the robot file's ``demo.start_joints`` if it has
    them, else per joint 0 where 0 is strictly inside the position limits and the middle of
    the range where it is not (the PUMA: all zeros)."""
    robot = as_robot(robot)
    start = robot.demo.get("start_joints")
    if start is not None:
        q = np.asarray(start, dtype=float)
        if q.shape != (robot.n,) or not np.isfinite(q).all() or not robot.within_limits(q):
            raise ValueError(f"{robot.source}: demo.start_joints must be {robot.n} finite positions within "
                             f"the joint limits ({', '.join(robot.joint_names)}), got {start!r}")
        return q
    inside = (robot.q_min < 0.0) & (0.0 < robot.q_max)
    return np.where(inside, 0.0, 0.5 * (robot.q_min + robot.q_max))


def plant_urdf(robot) -> str:
    """The URDF text the plant loads: ``robot.urdf_text`` made to say what the robot file says,
    so that PyBullet and Pinocchio integrate the same arm:

    - the chain's position limits are the robot's (``q_min``, ``q_max``; a robot file may
      narrow its URDF's, and a continuous joint becomes revolute between them): PyBullet's
      stops are the robot's;
    - a chain joint's ``<dynamics damping friction>`` is zeroed: the actuators of the robot
      file (``armature``, ``viscous``, ``coulomb``; absent = zero) are the plant's only joint
      losses (PyBullet would apply the URDF's on top; Pinocchio's dynamics ignore them);
    - a link without ``<inertial>`` gets an explicit zero one: URDF and Pinocchio read it as
      massless, PyBullet would give it 1 kg and unit inertia.

    The text is unchanged when the URDF already says so (the PUMA's)."""
    robot = as_robot(robot)
    root = ET.fromstring(robot.urdf_text)
    index = {name: i for i, name in enumerate(robot.joint_names)}
    changed = False
    for joint in root.findall("joint"):
        i = index.get(joint.get("name"))
        if i is None:
            continue
        limit = joint.find("limit")
        if limit is None:
            limit = ET.SubElement(joint, "limit", effort=repr(float(robot.tau_max[i])),
                                  velocity=repr(float(robot.v_max[i])))
            changed = True
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            changed = True
        for attr, value in (("lower", float(robot.q_min[i])), ("upper", float(robot.q_max[i]))):
            given = limit.get(attr)
            if given is None or float(given) != value:
                limit.set(attr, repr(value))
                changed = True
        for dyn in joint.findall("dynamics"):
            for attr in ("damping", "friction"):
                if float(dyn.get(attr, "0")) != 0.0:
                    dyn.set(attr, "0.0")
                    changed = True
    for link in root.findall("link"):
        if link.find("inertial") is None:
            inertial = ET.Element("inertial")
            ET.SubElement(inertial, "mass", value="0.0")
            ET.SubElement(inertial, "inertia", ixx="0.0", ixy="0.0", ixz="0.0", iyy="0.0", iyz="0.0", izz="0.0")
            link.insert(0, inertial)
            changed = True
    return ET.tostring(root, encoding="unicode") if changed else robot.urdf_text


def urdf_with_payload(urdf: str, mass: float, com, inertia, parent: str) -> str:
    """``urdf`` with a rigid payload (``mass`` kg, COM ``com`` in ``parent``, principal
    moments ``inertia`` about the COM along ``parent``'s axes) fixed to the link ``parent``
    (the plant uses the robot's ``tip_link``)."""
    c = " ".join(repr(float(x)) for x in com)
    ixx, iyy, izz = (repr(float(x)) for x in inertia)
    extra = (
        '  <link name="payload">\n'
        "    <inertial>\n"
        f'      <origin xyz="{c}" rpy="0 0 0"/>\n'
        f'      <mass value="{float(mass)!r}"/>\n'
        f'      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/>\n'
        "    </inertial>\n"
        "  </link>\n"
        f'  <joint name="{parent}_to_payload" type="fixed">\n'
        f'    <parent link="{parent}"/>\n    <child link="payload"/>\n'
        '    <origin xyz="0 0 0" rpy="0 0 0"/>\n'
        "  </joint>\n"
    )
    head, sep, tail = urdf.rpartition("</robot>")
    if not sep:
        raise ValueError("URDF has no </robot>")
    return head + extra + sep + tail


def gear_ratios(robot, default: float) -> np.ndarray:
    """Motor-to-joint ratio per joint, for the encoder resolution: the robot's gear ratios
    when its data has them (the PUMA table's ``G``), else ``default`` for every joint."""
    robot = as_robot(robot)
    given = getattr(robot.table, "G", None) if robot.table is not None else None
    if given is None:
        return np.full(robot.n, float(default))
    g = np.asarray(given, dtype=float)
    if g.shape != (robot.n,) or not np.all(np.isfinite(g) & (g != 0)):
        raise ValueError(f"{robot.source}: the gear ratios G must be {robot.n} finite non-zero numbers, got {given!r}")
    return g


# ----------------------------------------------------------------------------- plant


class PlantState(NamedTuple):
    """What the plant's sensors report after a step (or reset).

    ``t`` sim time (s); ``q``, ``qd`` joint positions (rad) and velocities
    (rad/s) as the encoders see them (exact in ``ideal``); ``tau`` the torque
    actually applied at the joints by the actuators (after delay, saturation
    and lag; by the brake in ``brake()``), N m, friction not included (see
    ``Plant.friction_torque``); ``limit_hit`` per joint: at or beyond a URDF
    position limit.
    """

    t: float
    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    limit_hit: np.ndarray


class Plant:
    """PyBullet model of one robot with the actuator effects of one ``sim.yaml`` profile.

    ``Plant(robot, config=None, dt=1e-3, gui=False)``: ``robot`` a
    :class:`~puma_description.robot.Robot` (or a robot name / robot file path, loaded
    with ``load_robot``): joint names, limits, actuators and the URDF PyBullet and
    Pinocchio load; ``config`` a dict from ``load_sim_config`` (``None``: the file's
    default profile). Starts at :func:`default_positions` (the PUMA: ``q = 0``), at
    rest, ``t = 0``. Bad input raises ``ValueError``.
    """

    def __init__(self, robot, config: dict | None = None, dt: float = 1e-3, gui: bool = False):
        robot = as_robot(robot)
        if isinstance(config, (str, os.PathLike)):
            raise TypeError("Plant(robot, config, dt, gui): config is a dict from load_sim_config, not a "
                            f"path ({config!r}); the URDF is the robot's (robot.urdf_text)")
        cfg = validate_sim_config(copy.deepcopy(config if config is not None else load_sim_config()))
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
        self.robot = robot
        self.config = cfg
        self.profile = cfg["profile"]
        self.dt = float(dt)
        self.joint_names = tuple(robot.joint_names)
        self.n = n = len(self.joint_names)
        self._client = None

        text = plant_urdf(robot)
        pay = cfg["payload"]
        if pay["mass"] > 0:
            text = urdf_with_payload(text, pay["mass"], pay["com"], pay["inertia"], parent=robot.tip_link)

        # Pinocchio copy of exactly what PyBullet integrates (payload included).
        self.model = pin.buildModelFromXML(text)
        self.model.gravity = pin.Motion(np.asarray(cfg["gravity"], dtype=float), np.zeros(3))
        names = tuple(self.model.names[1:])
        if names != self.joint_names or self.model.nq != n or self.model.nv != n:
            raise ValueError(f"{robot.source}: Pinocchio reads the URDF's joints as {names} "
                             f"(nq {self.model.nq}), the robot file's chain is {self.joint_names}")
        self._data = self.model.createData()
        self._model_ia = self.model.copy()
        self._armature = np.asarray(robot.armature, float) if cfg["armature"] else np.zeros(n)
        self._model_ia.armature = self._armature.copy()
        self._data_ia = self._model_ia.createData()
        self.q_min = self.model.lowerPositionLimit.copy()   # = robot.q_min (plant_urdf wrote them)
        self.q_max = self.model.upperPositionLimit.copy()
        self.tau_max = np.asarray(robot.tau_max, float).copy()

        fr = cfg["friction"]
        self._viscous = np.asarray(robot.viscous, float) if fr["viscous"] else np.zeros(n)
        self._coulomb_pos = np.asarray(robot.coulomb_pos, float) if fr["coulomb"] else np.zeros(n)
        self._coulomb_neg = np.asarray(robot.coulomb_neg, float) if fr["coulomb"] else np.zeros(n)
        self._width = float(fr["coulomb_tanh_width"])
        self._has_friction = bool(fr["viscous"] or fr["coulomb"])
        self._friction_law = FrictionLaw(self._viscous, self._coulomb_pos, self._coulomb_neg, self._width)
        self._check_friction_stiffness()

        lag = cfg["actuator_lag"]
        self._lag_gain = (1.0 - math.exp(-2.0 * math.pi * lag["bandwidth_hz"] * self.dt)) if lag["enabled"] else 1.0
        self._saturate = bool(cfg["saturation"])
        self._delay = int(cfg["command_delay_steps"])
        enc = cfg["encoder"]
        self._encoder = bool(enc["enabled"])
        self.gear_ratio = gear_ratios(robot, enc["default_gear_ratio"])
        self.encoder_resolution = (2.0 * math.pi / (enc["lines"] * enc["quadrature"] * np.abs(self.gear_ratio))
                                   if self._encoder else np.zeros(n))
        self._velocity_difference = self._encoder and enc["velocity"] == "difference"
        self._limit_tol = float(cfg["limit_tolerance"])
        # per-tick constants (the hot path works on n-element arrays: numpy's per-call cost dominates)
        self._neg_tau_max = -self.tau_max
        self._armature_on = bool(cfg["armature"])
        self._lag_gains = np.full(n, self._lag_gain)  # array * array: cheaper than scalar * array
        self._limit_lo = self.q_min + self._limit_tol
        self._limit_hi = self.q_max - self._limit_tol
        # the same as lists: the usual step is checked with builtins (cheaper than numpy on a few values)
        self._tau_max_list = self.tau_max.tolist()
        self._limit_lo_list, self._limit_hi_list = self._limit_lo.tolist(), self._limit_hi.tolist()

        # PyBullet: own client, everything addressed by physicsClientId.
        self._client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self._client < 0:
            raise RuntimeError("pybullet.connect failed (a second GUI in one process?)")
        cid = self._client
        pb.setGravity(*[float(g) for g in cfg["gravity"]], physicsClientId=cid)
        pb.setTimeStep(self.dt, physicsClientId=cid)
        # DIRECT: no renderer, so the visual meshes need not be read (the collision shapes still are)
        flags = pb.URDF_USE_INERTIA_FROM_FILE | (0 if gui else pb.URDF_IGNORE_VISUAL_SHAPES)
        # PyBullet loads files only: the text in a private temporary directory, removed at once
        # (the URDF's mesh paths are absolute, so nothing is looked up next to it)
        with tempfile.TemporaryDirectory(prefix="puma_sim_") as tmp:
            path = pathlib.Path(tmp) / f"{robot.name}.urdf"
            path.write_text(text)
            self._body = pb.loadURDF(str(path), useFixedBase=True, flags=flags, physicsClientId=cid)
        if self._body < 0:
            raise ValueError(f"{robot.source}: PyBullet could not load the robot's URDF")
        by_name = {}
        for j in range(pb.getNumJoints(self._body, physicsClientId=cid)):
            info = pb.getJointInfo(self._body, j, physicsClientId=cid)
            by_name[info[1].decode()] = j
        try:
            self._idx = [by_name[name] for name in self.joint_names]
        except KeyError as e:
            raise ValueError(f"{robot.source}: PyBullet found no joint {e} in the robot's URDF") from None
        for link in range(-1, pb.getNumJoints(self._body, physicsClientId=cid)):
            pb.changeDynamics(self._body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              maxJointVelocity=float(cfg["max_joint_velocity"]), physicsClientId=cid)
        pb.setJointMotorControlArray(self._body, self._idx, pb.VELOCITY_CONTROL, forces=[0.0] * n,
                                     physicsClientId=cid)

        self._t0 = 0.0
        self._k = 0
        self.reset(default_positions(robot))

    # ------------------------------------------------------------------ helpers

    def _check_friction_stiffness(self) -> None:
        """Refuse friction that the explicit 1-step scheme cannot integrate stably."""
        if not self._has_friction:
            return
        slope = self._viscous + np.maximum(self._coulomb_pos, self._coulomb_neg) / self._width
        inertia = self._armature + np.diag(pin.crba(self.model, self._data, pin.neutral(self.model)))
        ratio = self.dt * slope / inertia
        if np.any(ratio >= 2.0):
            j = int(np.argmax(ratio))
            raise ValueError(
                f"friction is too stiff for dt = {self.dt} s on {self.joint_names[j]}: "
                f"dt * d(friction)/d(qd) / inertia = {ratio[j]:.3g} >= 2 (unstable). Enable the armature "
                "(light distal links alone may weigh ~1e-3 kg m^2), widen coulomb_tanh_width or shorten dt")

    def vector(self, what: str, value, default=None) -> np.ndarray:
        """``value`` as one finite number per joint, else ValueError saying what is wrong."""
        if value is None and default is not None:
            return np.array(default, dtype=float)
        try:
            v = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be {self.n} numbers, got {value!r}") from None
        if v.shape != (self.n,):
            raise ValueError(f"{what} must have {self.n} values ({', '.join(self.joint_names)}), "
                             f"got shape {v.shape}")
        # a sum of finite values is finite unless it overflows: then look element by element
        if not math.isfinite(sum(v.tolist())) and not np.isfinite(v).all():
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(v))]
            raise ValueError(f"{what} must be finite; NaN/inf at {bad}")
        return v

    def friction(self, qd) -> np.ndarray:
        """Resisting friction torque ``f(qd)`` of the profile (N m): the joints get ``tau - f``.

        The suite's one law (``puma_description.friction_torque``) with the profile's
        switches and its ``tanh(qd / width)`` smoothing; roboticstoolbox ``Link.friction``
        is ``-f`` for ``|qd| >> width``.
        """
        return friction_torque(qd, self._viscous, self._coulomb_pos, self._coulomb_neg, self._width)

    def _read(self):
        states = pb.getJointStates(self._body, self._idx, physicsClientId=self._client)
        q, qd, _, _ = zip(*states)  # (position, velocity, reaction forces, applied torque) per joint
        return np.array(q), np.array(qd)

    def _advance(self, tau_bullet: np.ndarray) -> None:
        pb.setJointMotorControlArray(self._body, self._idx, pb.TORQUE_CONTROL, forces=tau_bullet.tolist(),
                                     physicsClientId=self._client)
        pb.stepSimulation(physicsClientId=self._client)
        self._q, self._qd = self._read()
        self._k += 1
        q_meas = self._quantise(self._q)
        if self._velocity_difference:
            self._qd_meas = (q_meas - self._q_meas) / self.dt
        else:
            self._qd_meas = self._qd
        self._q_meas = q_meas

    def _quantise(self, q: np.ndarray) -> np.ndarray:
        if not self._encoder:
            return q
        x = q / self.encoder_resolution
        np.rint(x, out=x)  # what np.round(x) does (half to even), without its wrapper
        x *= self.encoder_resolution
        return x

    def _set_actuator(self, tau: np.ndarray) -> None:
        """Lag state and delay line at ``tau`` (clipped if the profile saturates)."""
        if self._saturate:
            tau = np.minimum(np.maximum(tau, self._neg_tau_max), self.tau_max)
        self._tau_act = tau.copy()
        self._queue = collections.deque([tau.copy() for _ in range(self._delay)])

    # ------------------------------------------------------------------ API

    @property
    def t(self) -> float:
        return self._t0 + self._k * self.dt

    @property
    def state(self) -> PlantState:
        """The sensed state (encoder-quantised when the profile says so)."""
        return PlantState(self._t0 + self._k * self.dt, self._q_meas.copy(), self._qd_meas.copy(),
                          self._tau.copy(), self._limit_hit())

    @property
    def true_state(self) -> PlantState:
        """The integrator's exact state (for tests and diagnostics; a real arm has none)."""
        return PlantState(self.t, self._q.copy(), self._qd.copy(), self._tau.copy(), self._limit_hit())

    @property
    def friction_torque(self) -> np.ndarray:
        """Torque friction exerted on the joints in the last step, ``-f(qd)`` (opposes motion)."""
        return -self._f.copy()

    @property
    def bullet_torque(self) -> np.ndarray:
        """Torque handed to PyBullet in the last step (armature-free model; internal)."""
        return self._tau_bullet.copy()

    def _limit_hit(self) -> np.ndarray:
        q = self._q.tolist()
        if all(map(operator.lt, self._limit_lo_list, q)) and all(map(operator.lt, q, self._limit_hi_list)):
            return np.zeros(self.n, dtype=bool)  # the usual step: every joint strictly inside
        return (self._q <= self._limit_lo) | (self._q >= self._limit_hi)

    def reset(self, q, qd=None, *, tau=None, t: float | None = None) -> PlantState:
        """Put the arm at ``q`` (within the URDF limits) with velocity ``qd`` (default 0).

        ``tau``: the actuators' torque at reset (lag state and delay line;
        default 0). ``t``: the new sim time; default: the clock keeps its value
        (sim time never runs backwards unless asked).
        """
        q = self.vector("reset q", q)
        qd = self.vector("reset qd", qd, default=np.zeros(self.n))
        tau0 = self.vector("reset tau", tau, default=np.zeros(self.n))
        out = (q < self.q_min) | (q > self.q_max)
        if np.any(out):
            bad = {self.joint_names[i]: float(q[i]) for i in np.flatnonzero(out)}
            raise ValueError(f"reset q outside the joint limits {bad} (rad); limits "
                             f"{np.round(self.q_min, 4).tolist()} .. {np.round(self.q_max, 4).tolist()}")
        if t is not None:
            if not math.isfinite(t):
                raise ValueError(f"reset t must be finite, got {t!r}")
            self._t0, self._k = float(t), 0
        for j, i in enumerate(self._idx):
            pb.resetJointState(self._body, i, float(q[j]), float(qd[j]), physicsClientId=self._client)
        self._q, self._qd = self._read()
        self._q_meas = self._quantise(self._q)
        self._qd_meas = self._qd.copy()
        self._set_actuator(tau0)
        self._tau = self._tau_act.copy()
        self._f = np.zeros(self.n)
        self._tau_bullet = np.zeros(self.n)
        self._q_hold = None
        return self.state

    def step(self, tau_cmd, *, checked: bool = False) -> PlantState:
        """Apply the joint torque command ``tau_cmd`` (N m, ``n`` finite values) for one ``dt``.

        ``checked=True``: ``tau_cmd`` is already an ``(n,)`` float array of finite values
        that the caller hands over (``SimStepper``'s ``CommandValidator`` made it, the edge
        where commands are checked): it is not checked and copied a second time.
        """
        if not checked:
            tau_cmd = self.vector("tau command", tau_cmd)
        self._q_hold = None
        if self._delay:
            self._queue.append(tau_cmd)
            tau_cmd = self._queue.popleft()
        # = np.clip for finite values, without its wrapper; a command within the limits (the
        # controller's already is) passes as it is
        if self._saturate and not all(map(operator.le, map(abs, tau_cmd.tolist()), self._tau_max_list)):
            tau_cmd = np.minimum(np.maximum(tau_cmd, self._neg_tau_max), self.tau_max)
        self._tau_act = self._tau_act + self._lag_gains * (tau_cmd - self._tau_act)
        tau = self._tau_act
        q, qd = self._q, self._qd
        f = self._friction_law(qd) if self._has_friction else np.zeros(self.n)
        if self._armature_on:
            qdd = pin.aba(self._model_ia, self._data_ia, q, qd, tau - f)
            tau_bullet = pin.rnea(self.model, self._data, q, qd, qdd)  # a fresh array (Pinocchio copies)
        else:
            tau_bullet = tau - f
        # tau (= _tau_act) is a fresh array every step and never changed in place: no copy
        self._tau, self._f, self._tau_bullet = tau, f, tau_bullet
        self._advance(tau_bullet)
        return self.state

    def brake(self) -> PlantState:
        """One step of the ideal brake: stop dead, then hold the position of the first brake call."""
        q, qd = self._q, self._qd
        if self._q_hold is None:
            self._q_hold = q.copy()
        qdd = ((self._q_hold - q) / self.dt - qd) / self.dt
        tau_bullet = pin.rnea(self.model, self._data, q, qd, qdd)
        f = self.friction(qd) if self._has_friction else np.zeros(self.n)
        # the real joint torque: armature-laden dynamics, friction helping
        tau = pin.rnea(self._model_ia, self._data_ia, q, qd, qdd) + f
        self._set_actuator(tau)
        self._tau, self._f, self._tau_bullet = tau.copy(), f, tau_bullet
        self._advance(tau_bullet)
        return self.state

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if self._client is not None:
            try:
                pb.disconnect(physicsClientId=self._client)
            except pb.error:
                pass
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
