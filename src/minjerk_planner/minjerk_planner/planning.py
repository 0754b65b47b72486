"""Plan one rest-to-rest motion: validate the request, solve the goal by IK,
time it, and sample the chosen profile. ROS-free; the node and the CLI are
thin shells over :func:`plan`.

Every way a request can be wrong raises :class:`PlanningError` with a message
that says what was wrong and why; nothing else is raised for bad input.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import cartesian, kinematics, profiles, timing
from .cartesian import CARTESIAN_KINDS
from .profiles import JOINT_KINDS

KINDS = JOINT_KINDS + CARTESIAN_KINDS
# A trajectory this long is a mistake (a sample period in ms instead of s, say).
MAX_SAMPLES = 2_000_000


class PlanningError(ValueError):
    """A request that cannot be planned; the message says what and why."""


@dataclass
class MotionRequest:
    """What to plan. Give ``goal_joints`` or a goal pose ``(p, n, o, a)``."""

    start_joints: np.ndarray
    kind: str
    sample_period: float
    goal_joints: np.ndarray | None = None
    goal_pose: tuple | None = None  # (p, n, o, a), each 3 values
    duration: float = 0.0  # 0 = t_min
    configuration: str = ""  # "" = the IK solution nearest the start


@dataclass
class MotionPlan:
    kind: str
    joint_names: tuple
    time: np.ndarray  # (m,)
    q: np.ndarray  # (m, n) absolute joint positions
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    duration: float
    t_min: float
    t_min_per_joint: np.ndarray
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray
    peak_jerk: np.ndarray
    configuration: str
    message: str = field(default="")


def goal_pose_of(p, n, o, a, names=("p", "n", "o", "a")):
    """``(p, n, o, a)`` when all four are given, None when none is; a partial pose is an error.
    ``names`` says them as the caller's user knows them (fields, command-line options)."""
    pose = (p, n, o, a)
    given = [v is not None and len(v) > 0 for v in pose]
    if not any(given):
        return None
    if not all(given):
        missing = [name for name, g in zip(names, given) if not g]
        raise PlanningError(f"a goal pose needs {', '.join(names)}; missing {', '.join(missing)}")
    return pose


def _vector(name: str, value, n: int) -> np.ndarray:
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlanningError(f"{name} must be {n} numbers, got {value!r}") from None
    if v.shape != (n,):
        raise PlanningError(f"{name} must have {n} values, got {v.size}")
    if not np.all(np.isfinite(v)):
        bad = [i + 1 for i in np.flatnonzero(~np.isfinite(v))]
        raise PlanningError(f"{name} has non-finite values (NaN or inf) at element(s) {bad}")
    return v


def _check_limits(name: str, q: np.ndarray, table) -> None:
    out = np.flatnonzero((q < table.q_min - 1e-12) | (q > table.q_max + 1e-12))
    if out.size:
        i = out[0]
        raise PlanningError(
            f"{name}: joint {i + 1} = {np.rad2deg(q[i]):.2f} deg is outside its limits "
            f"[{np.rad2deg(table.q_min[i]):.0f}, {np.rad2deg(table.q_max[i]):.0f}] deg"
        )


def sample_times(duration: float, dt: float) -> np.ndarray:
    """0, dt, 2 dt, ... and exactly ``duration`` last (a shorter final step if needed)."""
    if duration == 0.0:
        return np.zeros(1)
    m = int(np.ceil(duration / dt - 1e-9))
    t = np.arange(m + 1, dtype=float) * dt
    t[-1] = duration
    return t


def with_breakpoints(t: np.ndarray, breaks: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Add the profile's switch times to the samples.

    Between its switches the bang-bang jerk profile is one cubic, so a quintic
    Hermite interpolation of (q, q', q'') between samples (as the controller
    does) reproduces it exactly at any sample period once the switches are knots.
    """
    missing = [b for b in breaks if np.min(np.abs(t - b)) > tol]
    return np.sort(np.concatenate([t, missing])) if missing else t


def _validate_common(req: MotionRequest, table):
    n = table.n
    if req.kind not in KINDS:
        raise PlanningError(f"unknown kind {req.kind!r}; known kinds: {', '.join(KINDS)}")
    dt = float(req.sample_period)
    if not np.isfinite(dt) or dt <= 0:
        raise PlanningError(f"sample period must be a positive number of seconds, got {req.sample_period}")
    d = float(req.duration)
    if not np.isfinite(d) or d < 0:
        raise PlanningError(f"duration must be a finite number >= 0 s (0 = T_min), got {req.duration}")
    q0 = _vector("start joints", req.start_joints, n)
    _check_limits("start joints", q0, table)
    has_pose = req.goal_pose is not None
    has_joints = req.goal_joints is not None
    if has_pose == has_joints:
        raise PlanningError("give either a goal pose (p, n, o, a) or goal joints, not both and not neither")
    config = ""
    if req.configuration:
        try:
            config = kinematics.parse_configuration(req.configuration)
        except ValueError as e:
            raise PlanningError(str(e)) from None
    return n, dt, d, q0, config


def _goal_pose(req: MotionRequest) -> np.ndarray:
    p, nv, o, a = req.goal_pose
    p = _vector("goal p", p, 3)
    nv, o, a = (_vector(f"goal {k}", v, 3) for k, v in (("n", nv), ("o", o), ("a", a)))
    try:
        return kinematics.pose_from_pnoa(p, nv, o, a)
    except ValueError as e:
        raise PlanningError(f"goal orientation: {e}") from None


def plan(req: MotionRequest, table) -> MotionPlan:
    """Plan ``req`` on the arm described by ``table`` (see module docstring)."""
    n, dt, duration, q0, config = _validate_common(req, table)
    try:
        if req.goal_joints is not None:
            qf = _vector("goal joints", req.goal_joints, n)
            _check_limits("goal joints", qf, table)
            Tf = None  # only the Cartesian kinds need the poses
            goal_config = kinematics.configuration_of(qf, table)
        else:
            Tf = _goal_pose(req)
            qf = None
            goal_config = None
        if req.kind in JOINT_KINDS:
            if qf is None:
                qf, goal_config = kinematics.ikine(Tf, table, configuration=config or None, q_near=q0)
            elif config and config != goal_config:
                raise PlanningError(
                    f"goal joints are in configuration {goal_config!r}, not the requested {config!r}")
            return _plan_joint(req.kind, q0, qf, duration, dt, table, goal_config)
        T0 = kinematics.fkine(q0, table)
        Tf = kinematics.fkine(qf, table) if Tf is None else Tf
        return _plan_cartesian(req.kind, q0, T0, Tf, duration, dt, table, config)
    except kinematics.IKError as e:
        raise PlanningError(str(e)) from None


def _plan_joint(kind, q0, qf, duration, dt, table, configuration) -> MotionPlan:
    S = qf - q0
    tmin_j = timing.t_min_per_joint(kind, S, table.v_max, table.a_max)
    tmin = float(tmin_j.max())
    T = _duration(duration, tmin)
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        z = np.zeros((1, table.n))
        return MotionPlan(kind, table.joint_names, t, q0[None, :].copy(), z, z.copy(), z.copy(), 0.0, 0.0,
                          tmin_j, z[0], z[0], z[0], configuration, "already at the goal: nothing to do")
    if kind == profiles.MINMAX_JERK:
        t = with_breakpoints(t, T * np.array([0.25, 0.75]))
    r = profiles.evaluate(kind, S, T, t)
    pk = profiles.peaks(kind, S, T)
    return MotionPlan(kind, table.joint_names, t, q0 + r.q, r.qd, r.qdd, r.qddd, T, tmin, tmin_j,
                      pk.velocity, pk.acceleration, pk.jerk, configuration,
                      f"planned {kind}: T = {T:.4f} s (T_min = {tmin:.4f} s), {t.size} samples")


def _plan_cartesian(kind, q0, T0, Tf, duration, dt, table, config) -> MotionPlan:
    start_config = kinematics.configuration_of(q0, table)
    if config and config != start_config:
        raise PlanningError(
            f"the Cartesian baselines move in the start's configuration ({start_config!r}); "
            f"the requested {config!r} would need a reconfiguration mid-path")
    tmin, tmin_j = cartesian.cartesian_t_min(kind, T0, Tf, q0, table, configuration=start_config)
    T = _duration(duration, float(tmin))
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        z = np.zeros((1, table.n))
        return MotionPlan(kind, table.joint_names, t, q0[None, :].copy(), z, z.copy(), z.copy(), 0.0, 0.0,
                          np.asarray(tmin_j), z[0], z[0], z[0], start_config, "already at the goal: nothing to do")
    r = cartesian.cartesian_samples(kind, T0, Tf, q0, T, t, table, configuration=start_config)
    return MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, float(tmin), np.asarray(tmin_j),
                      np.abs(r.qd).max(0), np.abs(r.qdd).max(0), np.abs(r.qddd).max(0), start_config,
                      f"planned {kind}: T = {T:.4f} s (T_min = {float(tmin):.4f} s), {t.size} samples")


def _duration(duration: float, tmin: float) -> float:
    try:
        T = timing.resolve_duration(duration, tmin)
    except ValueError as e:
        raise PlanningError(str(e)) from None
    return T


def check_sample_count(duration: float, dt: float) -> None:
    if duration / dt > MAX_SAMPLES:
        raise PlanningError(
            f"{duration:.3g} s at a sample period of {dt:.3g} s is {duration / dt:.3g} samples; "
            f"the limit is {MAX_SAMPLES} (is the sample period in seconds?)")


def plan_joints(kind: str, q0, qf, dt: float, table, duration: float = 0.0) -> MotionPlan:
    """Joint-space goal shortcut (benchmarks, scripts)."""
    return plan(MotionRequest(start_joints=q0, goal_joints=qf, kind=kind, sample_period=dt,
                              duration=duration), table)
