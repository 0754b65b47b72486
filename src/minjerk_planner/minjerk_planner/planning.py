"""Plan one rest-to-rest motion: validate the request, solve the goal by IK,
time it, and sample the chosen profile. ROS-free; the node and the CLI are
thin shells over :func:`plan`.

Every way a request can be wrong raises :class:`PlanningError` with a message
that says what was wrong and why; nothing else is raised for bad input.

Resource budget: a request may ask for at most ``MAX_SAMPLES`` samples (one
more is refused with the cap in the message). Work is done in chunks of at
most ``trajectory.CHUNK`` / ``path.CHUNK`` points (and only the one IK
configuration in use is solved), so the working memory beyond the returned
arrays (5 arrays of ``(samples, 6)`` float64 and the times) stays bounded;
bench/README.md has the measured peak memory of the largest allowed request.

Sample times (``sample_times``): ``N = ceil(T / dt - SAMPLE_EPS) + 1`` samples
(at least 2 for T > 0: t = 0 and t = T are always there), ``t_k = k dt`` and
the last exactly at ``T`` (so the last interval lies in
``[SAMPLE_EPS dt, (1 + SAMPLE_EPS) dt)``). ``minmax_jerk`` adds its switch
times T/4 and 3T/4 (``with_breakpoints``): a sample closer than
``SAMPLE_EPS dt`` to one is moved onto it, else the switch is inserted. The
count depends only on T, dt and the kind.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import cartesian, kinematics, profiles, timing
from .cartesian import CARTESIAN_KINDS
from .path import CartesianPath
from .profiles import JOINT_KINDS
from .trajectory import ProfileTrajectory, RestTrajectory

KINDS = JOINT_KINDS + CARTESIAN_KINDS
# The cap on samples per request: 50 s at 1 kHz. Beyond it a request is more likely a
# mistake (a sample period in ms instead of s) than a motion, and its memory and time
# (in the planner and in every node that handles the message) grow with it.
MAX_SAMPLES = 50_000
# Sample-count rule tolerance, in sample periods (see the module docstring).
SAMPLE_EPS = 1e-3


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
    # What defines the motion: at_time(t), peaks(), jerk_energy() (trajectory.py).
    trajectory: object = field(default=None, repr=False)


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
        bad = [int(i) + 1 for i in np.flatnonzero(~np.isfinite(v))]
        raise PlanningError(f"{name} has non-finite values (NaN or inf) at element(s) {bad}")
    return v


def _check_limits(name: str, q: np.ndarray, table) -> None:
    out = np.flatnonzero((q < table.q_min - 1e-12) | (q > table.q_max + 1e-12))
    if out.size:
        i = int(out[0])
        x, lo, hi = kinematics.limit_numbers(q[i], table.q_min[i], table.q_max[i])
        raise PlanningError(f"{name}: joint {i + 1} = {x} deg is outside its limits [{lo}, {hi}] deg")


def sample_count(duration: float, dt: float) -> int:
    """Samples of ``sample_times(duration, dt)``: ``ceil(T / dt - SAMPLE_EPS) + 1``, at least 2 (1 if T = 0)."""
    if duration == 0.0:
        return 1
    return max(int(np.ceil(duration / dt - SAMPLE_EPS)), 1) + 1


def sample_times(duration: float, dt: float) -> np.ndarray:
    """0, dt, 2 dt, ... and exactly ``duration`` last (see the module docstring for the count)."""
    m = sample_count(duration, dt)
    t = np.arange(m, dtype=float) * dt
    t[-1] = duration
    return t


def on_ns_grid(t: np.ndarray) -> np.ndarray:
    """Sample times rounded to whole nanoseconds, as a message carries them.

    The profile is evaluated at these very times, so (q, q', q'') at each knot are
    those of the time the controller reads; evaluated at the unrounded times, a
    knot a few microseconds from a switch time makes the controller's quintic
    Hermite segment there inconsistent, and its jerk between the knots passes
    the limit although the profile's does not."""
    return np.round(np.asarray(t, dtype=float) * 1e9) / 1e9


def with_breakpoints(t: np.ndarray, breaks, dt: float) -> np.ndarray:
    """The samples ``t`` with the profile's switch times ``breaks`` as samples.

    Between its switches the bang-bang jerk profile is one cubic, so a quintic
    Hermite interpolation of (q, q', q'') between samples (as the controller
    does) reproduces it exactly at any sample period once the switches are knots.
    An interior sample within ``SAMPLE_EPS dt`` of a switch is moved onto it
    (no near-duplicate knots); otherwise the switch is inserted.
    """
    t = t.copy()
    missing = []
    for b in breaks:
        k = int(np.argmin(np.abs(t - b)))
        if 0 < k < t.size - 1 and abs(t[k] - b) <= SAMPLE_EPS * dt:
            t[k] = b
        elif t[k] != b:
            missing.append(b)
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
    tmin_j = timing.t_min_per_joint(kind, S, table.v_max, table.a_max, table.j_max)
    tmin = float(tmin_j.max())
    T = _duration(duration, tmin)
    breaks = (0.25, 0.75) if kind == profiles.MINMAX_JERK else ()
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        return _at_rest(kind, q0, t, tmin_j, table, configuration)
    if breaks:
        t = with_breakpoints(t, T * np.array(breaks), dt)
        check_sample_count(T, dt, t.size - sample_count(T, dt))
    t = on_ns_grid(t)
    traj = ProfileTrajectory(kind, q0, S, T)
    r = traj.at_time(t)
    pk = traj.peaks()
    return MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, tmin, tmin_j,
                      pk.velocity, pk.acceleration, pk.jerk, configuration,
                      f"planned {kind}: T = {T:.4f} s (T_min = {tmin:.4f} s), {t.size} samples", traj)


def _at_rest(kind, q0, t, tmin_j, table, configuration) -> MotionPlan:
    traj = RestTrajectory(kind, q0)
    r = traj.at_time(t)
    z = np.zeros(table.n)
    return MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, 0.0, 0.0, np.asarray(tmin_j),
                      z, z.copy(), z.copy(), configuration, "already at the goal: nothing to do", traj)


def _plan_cartesian(kind, q0, T0, Tf, duration, dt, table, config) -> MotionPlan:
    start_config = kinematics.configuration_of(q0, table)
    if config and config != start_config:
        raise PlanningError(
            f"the Cartesian baselines move in the start's configuration ({start_config!r}); "
            f"the requested {config!r} would need a reconfiguration mid-path")
    # The sample count does not depend on the path: refuse an oversized request before solving it.
    if duration > 0:
        check_sample_count(duration, dt)
    path = CartesianPath(T0, Tf, q0, table, configuration=start_config)  # solved and checked once
    tmin, tmin_j = cartesian.t_min_of_path(kind, path, table)
    T = _duration(duration, float(tmin))
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        return _at_rest(kind, q0, t, tmin_j, table, start_config)
    t = on_ns_grid(t)
    traj = cartesian.cartesian_trajectory(kind, path, T)
    r = traj.at_time(t)
    cartesian.check_samples(path, r.q, t)
    pk = traj.peaks(jerk_energy=False)
    # The continuous peaks (between samples too) or the sampled ones (constant velocity's impulses).
    peak = [np.maximum(np.nan_to_num(p, posinf=0.0), np.abs(x).max(0))
            for p, x in zip(pk[:3], (r.qd, r.qdd, r.qddd))]
    return MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, float(tmin), np.asarray(tmin_j),
                      *peak, start_config,
                      f"planned {kind}: T = {T:.4f} s (T_min = {float(tmin):.4f} s), {t.size} samples", traj)


def _duration(duration: float, tmin: float) -> float:
    try:
        T = timing.resolve_duration(duration, tmin)
    except ValueError as e:
        raise PlanningError(str(e)) from None
    return T


def check_sample_count(duration: float, dt: float, extra: int = 0) -> None:
    """Refuse a request of more than MAX_SAMPLES samples (``extra``: switch times it adds)."""
    ratio = duration / dt
    # No int() of a huge ratio: anything above the cap is refused before counting.
    n = sample_count(duration, dt) + extra if ratio <= MAX_SAMPLES else None
    if n is None or n > MAX_SAMPLES:
        count = f"{n}" if n is not None else f"{ratio:.6g}"
        raise PlanningError(
            f"{duration:.6g} s at a sample period of {dt:.6g} s is {count} samples; "
            f"the cap is {MAX_SAMPLES} samples per request (is the sample period in seconds?)")


def plan_joints(kind: str, q0, qf, dt: float, table, duration: float = 0.0) -> MotionPlan:
    """Joint-space goal shortcut (benchmarks, scripts)."""
    return plan(MotionRequest(start_joints=q0, goal_joints=qf, kind=kind, sample_period=dt,
                              duration=duration), table)
