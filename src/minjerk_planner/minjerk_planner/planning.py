"""Plan one motion: validate the request, solve the goal (and via poses) by IK,
time it, sample the chosen kind and check the result. ROS-free; the node and
the CLI are thin shells over :func:`plan`.

Kinds: the paper's joint profiles (``minmax_jerk``, ``min_energy``), its
Cartesian baselines (``cartesian_triangular``, ``cartesian_constant_velocity``)
and the Section 5 kinds solved numerically along the same line
(``cartesian_minmax_jerk``, ``cartesian_min_energy``: section5.py, with the
torque limits always part of the problem and ``cost_weights`` as R).

Beyond rest to rest (joint kinds only): a moving start (``start_velocities``,
``start_accelerations``: boundary.py) and via points (``via_joints``, or
``via_poses`` solved by IK in the start's configuration: vias.py). The via
times are knots of the samples and reported in ``via_times``.

Timing (``timing``): ``kinematic`` (default; (3.15)/(4.8)/(3.16) with the jerk
term) or ``dynamic`` (also the torque limits with the controller's model:
dynamic_timing.py) for the rest-to-rest fixed-shape kinds; the plan then
reports ``peak_effort``. ``cartesian_constant_velocity`` is refused with
dynamic timing (its acceleration is impulsive, so its torque is unbounded),
and so are moving starts and vias (no torque bound for them here).

Hard limits: every trajectory is resampled finely (``VERIFY_POINTS`` uniform
points plus every knot, both sides of it, and every sample) with its own
trajectory object before it is returned; a violation of v/a/j (or of the
torque limits, when they are part of the request) beyond ``LIMIT_RTOL``
(``SECTION5_RTOL`` / ``EFFORT_RTOL`` for the numerical solutions and torques)
is refused, never returned. ``cartesian_constant_velocity`` is checked for
velocity only: its acceleration impulses are the baseline's point.

Every way a request can be wrong raises :class:`PlanningError` with a message
that says what was wrong and why; nothing else is raised for bad input.

Resource budget: a request may ask for at most ``MAX_SAMPLES`` samples (one
more is refused with the cap in the message) and ``MAX_VIAS`` vias. Work is
done in chunks of at most ``trajectory.CHUNK`` / ``path.CHUNK`` points (and
only the one IK configuration in use is solved), so the working memory beyond
the returned arrays (5 arrays of ``(samples, 6)`` float64 and the times) stays
bounded; bench/README.md has the measured peak memory of the largest allowed
request.

Sample times (``sample_times``): ``N = ceil(T / dt - SAMPLE_EPS) + 1`` samples
(at least 2 for T > 0: t = 0 and t = T are always there), ``t_k = k dt`` and
the last exactly at ``T`` (so the last interval lies in
``[SAMPLE_EPS dt, (1 + SAMPLE_EPS) dt)``). ``minmax_jerk`` adds its switch
times T/4 and 3T/4, the Section 5 kinds their solver's knots, moving starts
and vias their pieces' breaks (``with_breakpoints``): the interior sample
nearest to one, when closer than ``BREAK_MERGE dt``, is moved onto it, else the
knot is inserted (no interval shorter than that between a break and a regular
sample: the controller's quintic interpolation turns the round-off of two
positions a few microseconds apart into a jerk of thousands of rad/s^3).
"""
from __future__ import annotations

import contextlib
import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from minjerk_common.quoting import quote

from . import boundary, cartesian, dynamic_timing, ik, kinematics, profiles, timing
from . import vias as via_planning
from .cartesian import CARTESIAN_CONSTANT_VELOCITY, CARTESIAN_KINDS, CARTESIAN_MIN_ENERGY, SECTION5_KINDS
from .path import CartesianPath
from .profiles import JOINT_KINDS
from .trajectory import KnotLaw, PathTrajectory, PiecewiseTrajectory, ProfileTrajectory, RestTrajectory, neighbour_zoom

KINDS = JOINT_KINDS + CARTESIAN_KINDS + SECTION5_KINDS
KINEMATIC, DYNAMIC = "kinematic", "dynamic"
TIMINGS = (KINEMATIC, DYNAMIC)
# The cap on samples per request: 50 s at 1 kHz. Beyond it a request is more likely a
# mistake (a sample period in ms instead of s) than a motion, and its memory and time
# (in the planner and in every node that handles the message) grow with it.
MAX_SAMPLES = 50_000
# The cap on vias per request: the spline's system and the minmax LP grow with them.
MAX_VIAS = 100
# Sample-count rule tolerance, in sample periods (see the module docstring).
SAMPLE_EPS = 1e-3
# A break (switch time, solver knot) this close to a sample, in sample periods, moves it.
BREAK_MERGE = 0.2
# The fine resampling of every returned trajectory (plus its knots and samples).
VERIFY_POINTS = 2001
# Allowed relative overshoot on that resampling: closed-form and root-based peaks are
# exact to round-off; the Section 5 NLP is verified by its solver to section5.LIMIT_RTOL;
# the torque of a time-scaled profile binds at the sampled-and-zoomed T_min (dynamic_timing).
LIMIT_RTOL = 1e-9
SECTION5_RTOL = 1e-6
EFFORT_RTOL = 1e-6
# Transcription intervals of the Section 5 kinds (a multiple of 4: the triangular warm start):
# 48 intervals put limits on 97 path points, as many as TOPP-RA's usual 101-point grid; the
# costs' distance to the converged ones and the solve times per N are in bench/README.md.
SECTION5_INTERVALS = 48
_LIMIT_NAMES = ("velocity", "acceleration", "jerk", "effort")


class PlanningError(ValueError):
    """A request that cannot be planned; the message says what and why."""


@contextlib.contextmanager
def _as_planning_error():
    """Bad input found inside the planners (a ValueError, boundary.Infeasible among them)
    reaches the caller as a PlanningError with the planner's reason."""
    try:
        yield
    except PlanningError:
        raise
    except ValueError as e:
        raise PlanningError(str(e)) from None


def _check_above_t_min(duration: float, t_min: float, what: str) -> None:
    if duration < t_min * (1 - 1e-9):
        raise PlanningError(f"duration {duration:.6g} s is below T_min = {t_min:.6g} s, the shortest {what} that "
                            "keeps every joint within its velocity, acceleration and jerk limits")


@dataclass
class MotionRequest:
    """What to plan. Give ``goal_joints`` or a goal pose ``(p, n, o, a)``.

    ``start_velocities`` / ``start_accelerations`` (n,) default to rest;
    ``via_joints`` (k, n) or ``via_poses`` (k, 12: p, n, o, a) pass through vias in
    order (flat lists are reshaped); ``timing`` "" / "kinematic" / "dynamic";
    ``cost_weights`` the diagonal of R for ``cartesian_min_energy``."""

    start_joints: np.ndarray
    kind: str
    sample_period: float
    goal_joints: np.ndarray | None = None
    goal_pose: tuple | None = None  # (p, n, o, a), each 3 values
    duration: float = 0.0  # 0 = t_min
    configuration: str = ""  # "" = the IK solution nearest the start
    start_velocities: np.ndarray | None = None
    start_accelerations: np.ndarray | None = None
    via_joints: np.ndarray | None = None
    via_poses: np.ndarray | None = None
    timing: str = ""
    cost_weights: np.ndarray | None = None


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
    t_min_per_joint: np.ndarray  # empty where no per-joint minimum exists (Section 5, vias)
    peak_velocity: np.ndarray
    peak_acceleration: np.ndarray
    peak_jerk: np.ndarray
    configuration: str
    message: str = field(default="")
    # What defines the motion: at_time(t), peaks(), jerk_energy() (trajectory.py).
    trajectory: object = field(default=None, repr=False)
    timing: str = KINEMATIC
    via_times: np.ndarray = field(default_factory=lambda: np.empty(0))
    jerk_limits: np.ndarray | None = None
    effort_limits: np.ndarray | None = None
    peak_effort: np.ndarray | None = None  # with dynamic timing and the Section 5 kinds
    binding_limit: str = ""  # what sets T_min: "<joint> <limit> at t = <s> s"


_TORQUE_MODELS = {}


def torque_model(table):
    """The controller's torque model of ``table`` (dynamics.build_torque_model), built once."""
    from .dynamics import build_torque_model

    key = id(table)
    if key not in _TORQUE_MODELS:
        _TORQUE_MODELS.clear()  # one table in use at a time
        _TORQUE_MODELS[key] = (table, build_torque_model(table))
    return _TORQUE_MODELS[key][1]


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
    The nearest interior sample within ``BREAK_MERGE dt`` of a switch is moved onto
    it (one switch per sample: the nearest); otherwise the switch is inserted.
    """
    t = t.copy()
    b = np.asarray(breaks, dtype=float).reshape(-1)
    if b.size == 0:
        return t
    # The nearest sample of each break (t is sorted), all breaks at once.
    j = np.clip(np.searchsorted(t, b), 1, t.size - 1)
    k = np.where(np.abs(t[j - 1] - b) <= np.abs(t[j] - b), j - 1, j)
    d = np.abs(t[k] - b)
    move = (k > 0) & (k < t.size - 1) & (d <= BREAK_MERGE * dt)
    # Of the breaks that would move one sample, only the nearest does.
    order = np.lexsort((d, k))
    first = np.r_[True, k[order][1:] != k[order][:-1]]
    nearest = np.zeros(b.size, dtype=bool)
    nearest[order[first]] = True
    move &= nearest
    t[k[move]] = b[move]
    missing = b[~move & (t[k] != b)]
    return np.sort(np.concatenate([t, missing])) if missing.size else t


def _validate_common(req: MotionRequest, table):
    n = table.n
    if req.kind not in KINDS:
        raise PlanningError(f"unknown kind {quote(req.kind)}; known kinds: {', '.join(KINDS)}")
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
        solver = ik.for_robot(table)
        try:
            config = solver.parse_configuration(req.configuration)
        except ValueError:
            raise PlanningError(_unknown_configuration(req.configuration, solver)) from None
    return n, dt, d, q0, config


def _unknown_configuration(value, solver) -> str:
    if solver.numeric:
        return (f"unknown configuration {quote(value)}; this robot has numeric IK (the solution reached by "
                "continuation from the start), so the known ones are '' and 'nearest'")
    return (f"unknown configuration {quote(value)}; known: {', '.join(kinematics.CONFIGURATIONS)} (in any order, "
            "or Corke's letters such as 'run'), or '' for the solution nearest the start")


def _goal_pose(req: MotionRequest) -> np.ndarray:
    p, nv, o, a = req.goal_pose
    p = _vector("goal p", p, 3)
    nv, o, a = (_vector(f"goal {k}", v, 3) for k, v in (("n", nv), ("o", o), ("a", a)))
    try:
        return kinematics.pose_from_pnoa(p, nv, o, a)
    except ValueError as e:
        raise PlanningError(f"goal orientation: {e}") from None


def _optional_vector(name, value, n):
    if value is None or np.size(value) == 0:
        return np.zeros(n)
    return _vector(name, value, n)


def _rows(name, value, width, what):
    """``value`` as (k, width) rows (a flat list of width values per row); (0, width) if empty."""
    if value is None or np.size(value) == 0:
        return np.empty((0, width))
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PlanningError(f"{name} must be numbers, {width} per {what}, got {value!r}") from None
    if v.size % width or (v.ndim == 2 and v.shape[1] != width) or v.ndim > 2:
        raise PlanningError(f"{name} need {width} values per {what}, got {v.size} values")
    v = v.reshape(-1, width)
    if not np.all(np.isfinite(v)):
        k = int(np.argwhere(~np.isfinite(v))[0, 0])
        raise PlanningError(f"{name}: {what} {k + 1} has non-finite values (NaN or inf)")
    if v.shape[0] > MAX_VIAS:
        raise PlanningError(f"{v.shape[0]} vias: the cap is {MAX_VIAS} per request")
    return v


def _timing(value) -> str:
    t = (value or KINEMATIC).strip().lower()
    if t not in TIMINGS:
        raise PlanningError(f"unknown timing {quote(value)}; known: {', '.join(TIMINGS)} "
                            "(kinematic: velocity/acceleration/jerk limits; dynamic: also the torque limits)")
    return t


def plan(req: MotionRequest, table) -> MotionPlan:
    """Plan ``req`` on the arm described by ``table`` (see module docstring)."""
    n, dt, duration, q0, config = _validate_common(req, table)
    kind = req.kind
    timing_ = _timing(req.timing)
    qd0 = _optional_vector("start velocities", req.start_velocities, n)
    qdd0 = _optional_vector("start accelerations", req.start_accelerations, n)
    moving = bool(np.any(qd0 != 0) or np.any(qdd0 != 0))
    via_q = _rows("via joints", req.via_joints, n, "via")
    via_T = _rows("via poses", req.via_poses, 12, "via pose")
    if via_q.size and via_T.size:
        raise PlanningError("give via joints or via poses, not both")
    has_vias = bool(via_q.size or via_T.size)
    weights = None
    if req.cost_weights is not None and np.size(req.cost_weights):
        if kind != CARTESIAN_MIN_ENERGY:
            raise PlanningError(f"cost weights (R) apply to cartesian_min_energy only, not to {kind}")
        weights = _vector("cost weights", req.cost_weights, n)
        if np.any(weights < 0):
            raise PlanningError(f"cost weights must be >= 0 (the diagonal of R), got {weights.tolist()}")
    if kind not in JOINT_KINDS and (moving or has_vias):
        what = "a moving start" if moving else "vias"
        raise PlanningError(f"{kind} moves from rest along one straight line; {what} need a joint kind "
                            f"({', '.join(JOINT_KINDS)})")
    if timing_ == DYNAMIC:
        if kind == CARTESIAN_CONSTANT_VELOCITY:
            raise PlanningError("cartesian_constant_velocity cannot have dynamic timing: its acceleration is "
                                "impulsive (the velocity steps at both ends), so its torque exceeds any limit "
                                "at every duration")
        if moving or has_vias:
            raise PlanningError("dynamic timing covers rest-to-rest motions of one segment; with a moving start "
                                "or vias use timing kinematic")
    if moving:
        try:
            boundary.check_state("start", boundary.State(q0, qd0, qdd0), _limits(table))
        except boundary.Infeasible as e:
            raise PlanningError(str(e)) from None
    solver = ik.for_robot(table)
    ik_note = ""
    try:
        if req.goal_joints is not None:
            qf = _vector("goal joints", req.goal_joints, n)
            _check_limits("goal joints", qf, table)
            Tf = None  # only the Cartesian kinds need the poses
            goal_config = solver.configuration_of(qf)
        else:
            if n < 6:
                raise PlanningError(f"a goal pose fixes 6 coordinates (position and orientation); this robot "
                                    f"has {n} joints: give goal joints")
            Tf = _goal_pose(req)
            qf = None
            goal_config = None
        if kind in JOINT_KINDS:
            if qf is None:
                qf, goal_config, ik_note = solver.ikine(Tf, configuration=config or None, q_near=q0)
            elif config and config != goal_config:
                raise PlanningError(
                    f"goal joints are in configuration {goal_config!r}, not the requested {config!r}")
            if via_T.size:
                via_q = _solve_via_poses(via_T, q0, table)
            if moving or has_vias:
                for k, v in enumerate(via_q):
                    _check_limits(f"via {k + 1}", v, table)
                return _noted(_plan_beyond(kind, q0, qd0, qdd0, via_q, qf, duration, dt, table, goal_config),
                              ik_note)
            return _noted(_plan_joint(kind, q0, qf, duration, dt, table, goal_config, timing_), ik_note)
        if n < 6:
            raise PlanningError(f"{kind} moves the tool on a 6-D line (position and orientation); this robot "
                                f"has {n} joints: use a joint kind ({', '.join(JOINT_KINDS)})")
        T0 = solver.fkine(q0)
        Tf = solver.fkine(qf) if Tf is None else Tf
        if kind in SECTION5_KINDS:
            return _plan_section5(kind, q0, T0, Tf, duration, dt, table, config, weights)
        return _plan_cartesian(kind, q0, T0, Tf, duration, dt, table, config, timing_)
    except kinematics.IKError as e:
        raise PlanningError(str(e)) from None


def _noted(p: MotionPlan, note: str) -> MotionPlan:
    if note:
        p.message = f"{p.message}; goal IK: {note}"
    return p


def _limits(table) -> boundary.Limits:
    return boundary.Limits(np.asarray(table.v_max, float), np.asarray(table.a_max, float),
                           np.asarray(table.j_max, float), np.asarray(table.q_min, float),
                           np.asarray(table.q_max, float))


def _solve_via_poses(rows, q0, table) -> np.ndarray:
    """Joint angles of each via pose, by IK in the start's configuration, each nearest the one before."""
    solver = ik.for_robot(table)
    conf = solver.configuration_of(q0)
    out, near = [], q0
    for k, r in enumerate(rows):
        try:
            T = kinematics.pose_from_pnoa(r[0:3], r[3:6], r[6:9], r[9:12])
            q, _, _ = solver.ikine(T, configuration=conf, q_near=near)
        except ValueError as e:  # IKError is a ValueError
            raise PlanningError(f"via pose {k + 1} (in the start's configuration {conf!r}): {e}") from None
        out.append(q)
        near = q
    return np.array(out)


def _joint_binding(kind, S, table):
    """What sets the kinematic T_min of a rest-to-rest joint profile: joint, limit, time."""
    cv, ca, cj, _ = profiles.PEAK_COEFFICIENTS[kind]
    A = np.abs(S)
    per = np.stack([cv * A / table.v_max, np.sqrt(ca * A / table.a_max), np.cbrt(cj * A / table.j_max)])
    li, j = np.unravel_index(np.argmax(per), per.shape)
    # Where that peak is, in normalised time, from the profile's shape.
    s = np.linspace(0.0, 1.0, 4001)
    f = dynamic_timing.joint_shape(kind, s)[li + 1]
    return int(j), _LIMIT_NAMES[li], float(s[int(np.argmax(np.abs(f)))])


def _describe(table, j, limit, t):
    return f"{table.joint_names[j]} {limit} at t = {t:.4g} s"


def _plan_joint(kind, q0, qf, duration, dt, table, configuration, timing_=KINEMATIC) -> MotionPlan:
    S = qf - q0
    tmin_j = timing.t_min_per_joint(kind, S, table.v_max, table.a_max, table.j_max)
    tmin = float(tmin_j.max())
    bound = None
    if timing_ == DYNAMIC and tmin > 0:
        try:
            bound = dynamic_timing.joint_t_min(kind, q0, qf, table, torque_model(table),
                                               limits=dynamic_timing.LIMIT_KINDS)
        except dynamic_timing.InfeasibleAtRest as e:
            raise PlanningError(str(e)) from None
        # The closed form is exact for v/a/j; the sampled bound adds the torque.
        tmin_j = np.maximum(tmin_j, bound.t_min_per_joint)
        tmin = max(tmin, bound.t_min)
    T = _duration(duration, tmin, timing_)
    breaks = (0.25, 0.75) if kind == profiles.MINMAX_JERK else ()
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        return _at_rest(kind, q0, t, tmin_j, table, configuration, timing_)
    if breaks:
        t = with_breakpoints(t, T * np.array(breaks), dt)
        check_sample_count(T, dt, t.size - sample_count(T, dt))
    t = on_ns_grid(t)
    traj = ProfileTrajectory(kind, q0, S, T)
    r = traj.at_time(t)
    pk = traj.peaks()
    if bound is not None and bound.t_min >= float(timing.t_min(kind, S, table.v_max, table.a_max, table.j_max)):
        binding = _describe(table, bound.joint, bound.limit, bound.s * T)
    else:
        j, lim_name, s = _joint_binding(kind, S, table)
        binding = _describe(table, j, lim_name, s * T)
    p = MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, tmin, tmin_j,
                   pk.velocity, pk.acceleration, pk.jerk, configuration,
                   f"planned {kind}: T = {T:.4f} s (T_min = {tmin:.4f} s, {timing_} timing), {t.size} samples",
                   traj, timing=timing_, binding_limit=binding)
    knots = T * np.array(breaks)
    return _finish(p, table, knots, effort=timing_ == DYNAMIC, direction=np.sign(S))


def _at_rest(kind, q0, t, tmin_j, table, configuration, timing_=KINEMATIC) -> MotionPlan:
    traj = RestTrajectory(kind, q0)
    r = traj.at_time(t)
    z = np.zeros(table.n)
    p = MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, 0.0, 0.0, np.asarray(tmin_j),
                   z, z.copy(), z.copy(), configuration, "already at the goal: nothing to do", traj,
                   timing=timing_)
    return _finish(p, table, np.empty(0), effort=False)


def _plan_cartesian(kind, q0, T0, Tf, duration, dt, table, config, timing_=KINEMATIC) -> MotionPlan:
    start_config = _start_configuration(q0, table, config)
    # The sample count does not depend on the path: refuse an oversized request before solving it.
    if duration > 0:
        check_sample_count(duration, dt)
    path = CartesianPath(T0, Tf, q0, table, configuration=start_config)  # solved and checked once
    tmin, tmin_j = cartesian.t_min_of_path(kind, path, table)
    tmin, tmin_j = float(tmin), np.asarray(tmin_j)
    kin_tmin = tmin
    bound = None
    if timing_ == DYNAMIC and not path.is_point:
        try:
            bound = dynamic_timing.path_t_min(path, table, torque_model(table), limits=dynamic_timing.LIMIT_KINDS)
        except dynamic_timing.InfeasibleAtRest as e:
            raise PlanningError(str(e)) from None
        tmin_j = np.maximum(tmin_j, bound.t_min_per_joint)
        tmin = max(tmin, bound.t_min)
    T = _duration(duration, tmin, timing_)
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        return _at_rest(kind, q0, t, tmin_j, table, start_config, timing_)
    knots = T * np.asarray(cartesian.LAWS[kind].kinks, dtype=float)  # resampled on both sides
    t = on_ns_grid(t)
    traj = cartesian.cartesian_trajectory(kind, path, T)
    r = traj.at_time(t)
    cartesian.check_samples(path, r.q, t)
    pk = traj.peaks(jerk_energy=False)
    # The continuous peaks (between samples too) or the sampled ones (constant velocity's impulses).
    peak = [np.maximum(np.nan_to_num(p, posinf=0.0), np.abs(x).max(0))
            for p, x in zip(pk[:3], (r.qd, r.qdd, r.qddd))]
    p = MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, tmin, tmin_j,
                   *peak, start_config,
                   f"planned {kind}: T = {T:.4f} s (T_min = {tmin:.4f} s, {timing_} timing), {t.size} samples",
                   traj, timing=timing_)
    if bound is not None and bound.t_min >= kin_tmin:
        p.binding_limit = _describe(table, bound.joint, bound.limit, bound.s * T)
    direction = lambda tt: path(traj.law.smooth(tt)[0], 1)  # noqa: E731  Coulomb's sign along the path
    return _finish(p, table, knots, effort=timing_ == DYNAMIC, direction=direction,
                   scale_binding=not p.binding_limit, velocity_only=kind == CARTESIAN_CONSTANT_VELOCITY,
                   path=path)


def _start_configuration(q0, table, config):
    start_config = ik.for_robot(table).configuration_of(q0)
    if config and config != start_config:
        raise PlanningError(
            f"the Cartesian kinds move in the start's configuration ({start_config!r}); "
            f"the requested {config!r} would need a reconfiguration mid-path")
    return start_config


def _plan_section5(kind, q0, T0, Tf, duration, dt, table, config, weights) -> MotionPlan:
    from . import section5
    from .timing import DurationTooShort

    start_config = _start_configuration(q0, table, config)
    if duration > 0:
        check_sample_count(duration, dt)
    path = CartesianPath(T0, Tf, q0, table, configuration=start_config)
    if path.is_point:
        return _at_rest(kind, q0, sample_times(0.0, dt), np.zeros(table.n), table, start_config, DYNAMIC)
    try:
        problem, lock = _section5_problem(path, table, weights)
        with lock:
            best = problem.minimum_time()
            tmin = best.t_min
            if 0 < duration < tmin * (1 - 1e-9):  # no solve can succeed: say so at once
                raise DurationTooShort(
                    f"duration {duration:.6g} s is below T_min = {tmin:.6g} s, the shortest time that keeps every "
                    "joint within its velocity, acceleration, jerk and torque limits on this path")
            sol = problem.solve(kind, max(duration, tmin) if duration else 0.0, warm=best)
    except DurationTooShort as e:
        raise PlanningError(str(e)) from None
    except section5.SolverError as e:
        raise PlanningError(f"{kind}: the solver failed, no trajectory returned: {e}") from None
    except ValueError as e:
        raise PlanningError(f"{kind}: {e}") from None
    T = float(sol.duration)
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    knots = np.asarray(sol.knots[1:-1], dtype=float)
    t = with_breakpoints(t, knots, dt)
    check_sample_count(T, dt, t.size - sample_count(T, dt))
    t = on_ns_grid(t)
    traj = PathTrajectory(kind, path, KnotLaw(sol))
    r = traj.at_time(t)
    cartesian.check_samples(path, r.q, t)
    z = np.zeros(table.n)
    p = MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, float(tmin), np.empty(0),
                   z, z.copy(), z.copy(), start_config,
                   f"planned {kind}: T = {T:.4f} s (T_min = {tmin:.4f} s under the v/a/j and torque limits), "
                   f"cost {sol.cost:.6g}, IPOPT {sol.status} in {sol.iterations} iterations, {t.size} samples",
                   traj, timing=DYNAMIC)
    # What sets T_min: the limit closest to active in the minimum-time solution.
    names = [k for k in _LIMIT_NAMES if k in best.peak_ratio]
    ratios = np.stack([best.peak_ratio[k] for k in names])
    li, j = np.unravel_index(np.argmax(ratios), ratios.shape)
    p.binding_limit = (f"{table.joint_names[j]} {names[li]} in the minimum-time solution "
                       f"({ratios[li, j]:.6f} of its limit)")
    direction = lambda tt: path(traj.law(tt)[0], 1)  # noqa: E731
    return _finish(p, table, knots, effort=True, direction=direction, rtol=SECTION5_RTOL,
                   peaks_from_resampling=True, path=path)


_SECTION5_CACHE = OrderedDict()
_SECTION5_CACHE_SIZE = 4
_SECTION5_LOCK = threading.Lock()


def prebuild_section5(table, kinds=SECTION5_KINDS) -> float:
    """Build the NLP solvers that :func:`plan` needs for the Section 5 ``kinds`` on ``table``'s
    arm (minimum time, each kind, and their warm-start variants), shared by every later path.

    Seconds of wall time. Call it once at start-up, e.g. in a daemon thread (CasADi releases
    the GIL while it builds); a request that arrives first waits only for the solver it needs.
    """
    from . import section5

    unknown = [k for k in kinds if k not in SECTION5_KINDS]
    if unknown:
        raise PlanningError(f"unknown Section 5 kinds {unknown}; known: {', '.join(SECTION5_KINDS)}")
    return section5.prebuild(n_joints=table.n, n_intervals=SECTION5_INTERVALS, torque=True,
                             kinds=("min_time", *kinds))


def _section5_problem(path, table, weights):
    """The problem of this path and R (its path functions and minimum-time solution), kept for the next
    request on the same path; the NLP solvers are shared by all paths (section5.shared_solver).
    Each problem has its own lock (one solve at a time)."""
    from . import section5

    R = np.ones(table.n) if weights is None else np.asarray(weights, float)
    key = (id(table), path.T_start.tobytes(), path.T_goal.tobytes(), path.q_start.tobytes(), R.tobytes())
    with _SECTION5_LOCK:
        if key in _SECTION5_CACHE:
            _SECTION5_CACHE.move_to_end(key)
            return _SECTION5_CACHE[key]
    problem = section5.Section5Problem(path, table, torque_model(table), n_intervals=SECTION5_INTERVALS, R=R)
    with _SECTION5_LOCK:
        _SECTION5_CACHE[key] = (problem, threading.Lock())
        while len(_SECTION5_CACHE) > _SECTION5_CACHE_SIZE:
            _SECTION5_CACHE.popitem(last=False)
        return _SECTION5_CACHE[key]


def _plan_beyond(kind, q0, qd0, qdd0, via_q, qf, duration, dt, table, configuration) -> MotionPlan:
    """A joint kind from a moving start (boundary.py) and/or through vias (vias.py), kinematic timing."""
    lim = _limits(table)
    n = table.n
    x0 = boundary.State(q0, qd0, qdd0)
    x1 = boundary.State(qf, np.zeros(n), np.zeros(n))
    moving = bool(np.any(qd0 != 0) or np.any(qdd0 != 0))
    via_times = np.empty(0)
    tmin_j = np.empty(0)
    if duration > 0:
        check_sample_count(duration, dt)
    with _as_planning_error():
        if via_q.size:
            P = np.vstack([q0, via_q, qf])
            start = x0 if moving else None
            vp = via_planning.plan(kind, P, lim, start=start)  # the shortest total
            tmin = float(vp.duration)
            if duration > 0:
                _check_above_t_min(duration, tmin, "total through these vias")
                vp = via_planning.plan(kind, P, lim, start=start, duration=duration)
            _, keep = via_planning._dedupe(P)
            times = vp.via_times[np.cumsum(keep) - 1]
            via_times = times[1:-1]
            poly = vp.trajectory
        else:
            tmin = float(boundary.t_min(kind, x0, x1, lim))
            if duration > 0:
                _check_above_t_min(duration, tmin, "time from this start state")
            poly = boundary.plan(kind, x0, x1, lim, duration or None)
            tmin_j = _per_joint_t_min(kind, x0, x1, lim)
    traj = PiecewiseTrajectory(kind, poly)
    T = traj.T
    check_sample_count(T, dt)
    t = sample_times(T, dt)
    if T == 0.0:
        return _at_rest(kind, q0, t, tmin_j, table, configuration)
    knots = np.union1d(traj.knots, via_times)
    knots = knots[(knots > 0) & (knots < T)]
    t = with_breakpoints(t, knots, dt)
    check_sample_count(T, dt, t.size - sample_count(T, dt))
    t = on_ns_grid(t)
    r = traj.at_time(t)
    pk = traj.peaks()
    what = (f"through {len(via_q)} via(s)" if via_q.size else "") + \
        (" from a moving start" if moving else "")
    p = MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, tmin, tmin_j,
                   pk.velocity, pk.acceleration, pk.jerk, configuration,
                   f"planned {kind} {what.strip()}: T = {T:.4f} s (T_min = {tmin:.4f} s), {t.size} samples",
                   traj, via_times=via_times)
    return _finish(p, table, knots, effort=False, check_position=True, scale_binding=False)


def plan_waypoints(waypoints, table, kind: str = profiles.MIN_ENERGY, duration: float = 0.0,
                   sample_period: float = 0.01) -> MotionPlan:
    """Time a geometric waypoint path (m, n) from rest to rest (parameterize.time_parameterize:
    the minimum-jerk spline through every waypoint, the shortest total within the v/a/j limits,
    or ``duration``), sampled with the waypoint times as knots and checked like :func:`plan`.
    ``via_times`` are the times of all m waypoints. At most ``MAX_VIAS`` waypoints."""
    from .parameterize import time_parameterize

    if kind not in JOINT_KINDS:
        raise PlanningError(f"unknown kind {quote(kind)} for a waypoint path; known: {', '.join(JOINT_KINDS)}")
    dt = float(sample_period)
    if not np.isfinite(dt) or dt <= 0:
        raise PlanningError(f"sample period must be a positive number of seconds, got {sample_period}")
    d = float(duration)
    if not np.isfinite(d) or d < 0:
        raise PlanningError(f"duration must be a finite number >= 0 s (0 = the shortest), got {duration}")
    P = _rows("waypoints", waypoints, table.n, "waypoint")
    if P.shape[0] < 2:
        raise PlanningError(f"a waypoint path needs at least 2 waypoints, got {P.shape[0]}")
    for k, q in enumerate(P):
        _check_limits(f"waypoint {k + 1}", q, table)
    if d > 0:
        check_sample_count(d, dt)
    with _as_planning_error():
        shortest = time_parameterize(P, _limits(table), kind)
        tp = shortest
        if d > 0:
            _check_above_t_min(d, shortest.duration, "total through these waypoints")
            tp = time_parameterize(P, _limits(table), kind, duration=d)
    traj = PiecewiseTrajectory(kind, tp.trajectory)
    T = traj.T
    check_sample_count(T, dt)
    knots = np.union1d(traj.knots, tp.waypoint_times)
    knots = knots[(knots > 0) & (knots < T)]
    t = with_breakpoints(sample_times(T, dt), knots, dt)
    check_sample_count(T, dt, t.size - sample_count(T, dt))
    t = on_ns_grid(t)
    r = traj.at_time(t)
    pk = tp.peaks
    p = MotionPlan(kind, table.joint_names, t, r.q, r.qd, r.qdd, r.qddd, T, float(shortest.duration), np.empty(0),
                   pk.velocity, pk.acceleration, pk.jerk, ik.for_robot(table).configuration_of(P[0]),
                   f"timed {P.shape[0]} waypoints with {kind}: T = {T:.4f} s (shortest {shortest.duration:.4f} s), "
                   f"{t.size} samples", traj, via_times=np.asarray(tp.waypoint_times, float))
    return _finish(p, table, knots, effort=False, check_position=True, scale_binding=False)


def _per_joint_t_min(kind, x0, x1, lim):
    """Each joint's own T_min from its boundary states (the synchronised one is their max or more)."""
    col = lambda x: np.asarray(x, float).reshape(-1, 1)  # noqa: E731  one single-joint motion per joint
    xs0 = boundary.State(col(x0.q), col(x0.qd), col(x0.qdd))
    xs1 = boundary.State(col(x1.q), col(x1.qd), col(x1.qdd))
    ls = boundary.Limits(col(lim.v_max), col(lim.a_max), col(lim.j_max), col(lim.q_min), col(lim.q_max))
    T, ok = boundary.t_min_batch(kind, xs0, xs1, ls)
    return np.where(ok, T, np.nan)


def _fine_times(T, knots, t_samples):
    t = np.linspace(0.0, T, VERIFY_POINTS)
    k = np.asarray(knots, dtype=float)
    k = k[(k > 0) & (k < T)]
    # Both sides of each knot (jerk jumps there), and every sample the plan carries.
    return np.unique(np.concatenate([t, k, np.nextafter(k, -np.inf), t_samples]))


def _finish(p: MotionPlan, table, knots, effort, direction=None, rtol=LIMIT_RTOL, scale_binding=True,
            velocity_only=False, peaks_from_resampling=False, check_position=False, path=None) -> MotionPlan:
    """Limits and reports of ``p``: resample its trajectory finely, refuse a violation, fill the
    peaks (if asked), peak_effort and binding_limit (if still empty)."""
    p.jerk_limits = np.asarray(table.j_max, float).copy()
    p.effort_limits = np.asarray(table.tau_max, float).copy()
    if p.duration == 0.0:
        if effort:
            p.peak_effort = np.zeros(table.n)
        return p
    T = p.duration
    t = _fine_times(T, knots, p.time)
    if velocity_only:  # constant velocity: its continuous part (the impulses are the baseline's point)
        law = p.trajectory.law
        sigma, sd, _, _ = law.smooth(t)
        qd = path(sigma, 1) * sd[:, None]
        vals, caps = [qd], [table.v_max]
    else:
        r = p.trajectory.at_time(t)
        vals, caps = [r.qd, r.qdd, r.qddd], [table.v_max, table.a_max, table.j_max]
    ratio = np.stack([np.abs(x) / c for x, c in zip(vals, caps)])  # (limits, m, n)
    worst = ratio.max(axis=1)  # (limits, n)
    if effort:
        tm = torque_model(table)
        d = direction(t) if callable(direction) else np.broadcast_to(direction, r.q.shape)
        from .dynamics import inverse_dynamics

        tau = inverse_dynamics(tm, r.q, r.qd, r.qdd, direction=d)
        p.peak_effort = np.abs(tau).max(axis=0)
        eff = np.abs(tau) / tm.tau_max
        if eff.max() > 1 + max(rtol, EFFORT_RTOL):
            k, j = np.unravel_index(np.argmax(eff), eff.shape)
            raise PlanningError(f"{p.kind}: the trajectory would need {abs(tau[k, j]):.6g} N m on "
                                f"{table.joint_names[j]} at t = {t[k]:.6g} s, beyond its torque limit "
                                f"{tm.tau_max[j]:.6g} N m (fine resampling); refused rather than returned")
    over = worst.max(axis=1)
    if over.max() > 1 + rtol:
        li = int(np.argmax(over))
        j = int(np.argmax(worst[li]))
        k = int(np.argmax(ratio[li, :, j]))
        raise PlanningError(f"{p.kind}: the trajectory would exceed {table.joint_names[j]}'s "
                            f"{_LIMIT_NAMES[li]} limit by {100 * (ratio[li, k, j] - 1):.3g} % at t = {t[k]:.6g} s "
                            "(fine resampling, between samples too); refused rather than returned")
    if check_position and not velocity_only:
        span = table.q_max - table.q_min
        lo = r.q < table.q_min - rtol * span
        hi = r.q > table.q_max + rtol * span
        if lo.any() or hi.any():
            k, j = np.argwhere(lo | hi)[0]
            raise PlanningError(f"{p.kind}: {table.joint_names[j]} would reach {r.q[k, j]:.6g} rad at "
                                f"t = {t[k]:.6g} s, outside its limits [{table.q_min[j]:.6g}, "
                                f"{table.q_max[j]:.6g}]; refused rather than returned")
    if peaks_from_resampling:
        p.peak_velocity, p.peak_acceleration, p.peak_jerk = _zoomed_peaks(p.trajectory, t, vals)
    if not p.binding_limit:
        rows = ratio
        if effort:
            rows = np.concatenate([ratio, eff[None]])
        if scale_binding and not effort:
            # A fixed shape time-scaled: limit k of joint j alone would need T (ratio)^(1/k).
            powers = np.array([1.0, 2.0, 3.0])[:len(vals)]
            score = worst ** (1.0 / powers[:, None])
        else:
            score = rows.max(axis=1)
        li, j = np.unravel_index(np.argmax(score), score.shape)
        k = int(np.argmax(rows[li, :, j]))
        at, share = t[k], rows[li, k, j]
        if li < 3 and not velocity_only:  # a kinematic peak between two resampling points: zoom in
            tz = neighbour_zoom(t, k, 201)
            rz = p.trajectory.at_time(tz)
            xz = np.abs((rz.qd, rz.qdd, rz.qddd)[li][:, j]) / caps[li][j]
            if xz.max() > share:
                at, share = tz[int(np.argmax(xz))], xz.max()
        p.binding_limit = _describe(table, int(j), _LIMIT_NAMES[li], at) + f" ({share:.6f} of its limit)"
    return p


def _zoomed_peaks(traj, t, vals, points=101):
    """Per-order, per-joint maxima of |vals| (the derivatives 1..3 on times t), each zoomed
    into ``points`` exact evaluations between the neighbours of its sample (one batch)."""
    k = np.stack([np.argmax(np.abs(x), axis=0) for x in vals])  # (orders, n)
    r = traj.at_time(neighbour_zoom(t, k, points))
    zoom = (r.qd, r.qdd, r.qddd)
    return [np.maximum(np.abs(x).max(axis=0), np.abs(z).max(axis=0)) for x, z in zip(vals, zoom)]


def _duration(duration: float, tmin: float, timing_=KINEMATIC) -> float:
    try:
        T = timing.resolve_duration(duration, tmin)
    except ValueError as e:
        msg = str(e)
        if timing_ == DYNAMIC:
            msg = msg.replace("velocity, acceleration and jerk limits",
                              "velocity, acceleration, jerk and torque limits")
        raise PlanningError(msg) from None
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
