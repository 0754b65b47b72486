"""Goal checks: a trajectory the arm cannot follow is refused before it runs.

:func:`check_trajectory` turns the arrays of a goal into a :class:`~.sampling.Trajectory`
(in the controller's joint order) or raises :class:`GoalRefused` with an error code
and the first problem found. What is checked, in order:

1. joint names (every controlled joint exactly once; others refused): INVALID_JOINTS;
2. shape and values: at least one point, at most :data:`MAX_POINTS` (the cost of the
   check and of the trajectory's memory is bounded by it), finite strictly increasing
   times from >= 0, finite values; velocities and accelerations are each given at every
   point or at none: none are fitted (:mod:`.fitting`: the minimum-jerk spline through
   the positions, or through positions and velocities, from the arm's desired state at
   the goal's start to rest), accelerations without velocities are refused; a first
   point later than 0 s is reached from the arm's desired state at the goal's start (a
   knot at t = 0 with its q, q', q'', as JTC starts from its state before the trajectory);
3. limits on the interpolated curve the controller will follow (its own quintic
   Hermite), not only at the knots: every segment is resampled at spacing
   <= :data:`CHECK_STEP` and at least :data:`MIN_SUBSAMPLES` points inside; joint
   position, velocity, acceleration and jerk (when ``Limits.j_max`` is given) against
   the robot's limits (:meth:`Limits.from_robot`; v/a/j within a relative ``slack``,
   default :data:`LIMIT_SLACK`), vectorised over chunks of samples;
4. torque (when a dynamics function is given): the feedforward torque of the
   controller's model (rnea plus friction) over the resampled points (which start every
   segment at its knot) and the last knot, thinned evenly to at most
   :data:`MAX_TORQUE_POINTS` rnea calls.

The check runs in a worker thread of the node: it works in chunks of :data:`CHUNK`
samples and hands the GIL over between chunks and every :data:`YIELD_EVERY` rnea calls,
so that a control tick waits for it at most that long.

The first violation in time is reported with joint, time, value and limit.
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable, NamedTuple

import numpy as np

from .fitting import fit_accelerations, fit_positions
from .sampling import Trajectory

MAX_POINTS = 200_000
CHECK_STEP = 1e-3
MIN_SUBSAMPLES = 4
MAX_CHECK_SAMPLES = 4_000_000
MAX_TORQUE_POINTS = 400_000
CHUNK = 4096
#: rnea calls between two GIL hand-overs to the control thread
YIELD_EVERY = 128
#: default relative slack on the v/a/j limits: a plan at t_min touches its limits, and
#: round-off in its samples and in the controller's interpolation must not refuse it
LIMIT_SLACK = 0.01
#: slack on positions (rad): round-off only
POSITION_SLACK = 1e-6

# Result codes (mirror minjerk_interfaces/action/ExecuteTrajectory; a test checks they agree).
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5
PREEMPTED = -10
CANCELED = -11
ABORTED_STATE_TIMEOUT = -12
ABORTED_STATE_JUMP = -13
ABORTED_BAD_STATE = -14
ABORTED_LOST_ARM = -15


class GoalRefused(ValueError):
    """A goal the controller does not run: ``code`` (result code) and the reason; ``t``: the
    trajectory time of a limit violation (None for other refusals)."""

    def __init__(self, code: int, reason: str, t: float | None = None):
        super().__init__(reason)
        self.code = int(code)
        self.reason = reason
        self.t = t


class Limits(NamedTuple):
    """Joint limits in the controller's joint order; ``j_max`` None = no jerk check."""

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray
    j_max: np.ndarray | None = None

    @classmethod
    def from_robot(cls, robot) -> "Limits":
        """The robot's limits (``q_min q_max v_max a_max tau_max j_max``, chain order)."""
        j = getattr(robot, "j_max", None)
        return cls(*(np.asarray(x, dtype=float) for x in (robot.q_min, robot.q_max, robot.v_max,
                                                          robot.a_max, robot.tau_max)),
                   None if j is None else np.asarray(j, dtype=float))

    #: the same from anything with those attributes (a PumaTable has them)
    from_table = from_robot


def _hand_over_gil() -> None:
    """Let the control thread have the GIL now (the node checks goals in a worker thread).
    Alone in its process (the in-process engine) there is nobody to hand it to, and on a
    loaded machine ``sleep(0)`` gives the core away to other processes: then it is skipped."""
    if threading.active_count() > 1:
        time.sleep(0)


def _checks(limits: Limits):
    """(what, derivative order, unit, lower, upper): one line per limit checked."""
    rows = [("position", 0, "rad", limits.q_min, limits.q_max),
            ("velocity", 1, "rad/s", -limits.v_max, limits.v_max),
            ("acceleration", 2, "rad/s^2", -limits.a_max, limits.a_max)]
    if limits.j_max is not None:
        rows.append(("jerk", 3, "rad/s^3", -limits.j_max, limits.j_max))
    return rows


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def check_point_count(K: int) -> None:
    """GoalRefused for no point or above :data:`MAX_POINTS` (the front door asks this before it
    converts a goal, and before its joint names: an empty goal is told it is empty)."""
    if K == 0:
        raise GoalRefused(INVALID_GOAL, "the trajectory has no points")
    if K > MAX_POINTS:
        raise GoalRefused(INVALID_GOAL, f"the trajectory has {K} points; the controller accepts at "
                                        f"most {MAX_POINTS} (split it or sample it more coarsely)")


def _arrays(names, joint_names, times, pos, vel, acc):
    from minjerk_common.joints import JointMismatch, order
    from minjerk_common.quoting import quote_items

    names = [str(x) for x in names]
    unknown = [x for x in names if x not in joint_names]
    if unknown:
        raise GoalRefused(INVALID_JOINTS, f"unknown joint names {quote_items(unknown)}; this controller drives "
                                          f"{list(joint_names)}")
    try:
        idx = order(names, joint_names)
    except JointMismatch as e:
        raise GoalRefused(INVALID_JOINTS, f"{e}; a goal must name every joint of "
                                          f"{list(joint_names)} once") from None
    times = np.asarray(times, dtype=float).reshape(-1)
    K = len(times)
    if K == 0:
        raise GoalRefused(INVALID_GOAL, "the trajectory has no points")
    check_point_count(K)
    out = []
    for label, arr in (("positions", pos), ("velocities", vel), ("accelerations", acc)):
        a = np.asarray(arr if arr is not None else [], dtype=float)
        if a.size == 0 and label != "positions":
            out.append(None)  # fitted (see fitting.py)
            continue
        if a.shape != (K, len(names)):
            raise GoalRefused(INVALID_GOAL, f"{label} must have one value per joint name at every "
                                            f"point (shape ({K}, {len(names)})), got {a.shape}"
                                            + ("" if label == "positions" else
                                               "; or leave them empty at every point to have them fitted"))
        out.append(a)
    if out[2] is not None and out[1] is None:
        raise GoalRefused(INVALID_GOAL, "the points carry accelerations but no velocities; give velocities too, "
                                        "or neither (then both are fitted)")
    if not np.all(np.isfinite(times)):
        k = int(np.argmin(np.isfinite(times)))
        raise GoalRefused(INVALID_GOAL, f"time_from_start of point {k} is not finite")
    if times[0] < 0.0:
        raise GoalRefused(INVALID_GOAL, f"time_from_start must be >= 0, point 0 has {times[0]} s")
    if K > 1 and np.any(np.diff(times) <= 0.0):
        k = int(np.argmax(np.diff(times) <= 0.0))
        raise GoalRefused(INVALID_GOAL, f"time_from_start must increase strictly: point {k + 1} at "
                                        f"{times[k + 1]} s does not follow point {k} at {times[k]} s")
    for label, a in zip(("positions", "velocities", "accelerations"), out):
        if a is None:
            continue
        bad = ~np.isfinite(a)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise GoalRefused(INVALID_GOAL, f"non-finite {label[:-1]} at point {k}, joint {names[j]}: {a[k, j]}")
    if idx is not None:
        out = [None if a is None else a[:, idx] for a in out]
    return times, out


def check_samples(times, derivatives, limits: Limits, joint_names, t_offset=0.0, slack=LIMIT_SLACK):
    """Raise GoalRefused for the first sample (in time) outside a limit.

    ``derivatives[order]`` are arrays (m, n) at ``times`` (m,)."""
    first = None
    for what, k, unit, lo, hi in _checks(limits):
        x = derivatives[k]
        margin = POSITION_SLACK if k == 0 else slack * hi
        bad = (x < lo - margin) | (x > hi + margin)
        if bad.any():
            i = int(np.argmax(bad.any(axis=1)))
            if first is None or i < first[0]:
                j = int(np.argmax(bad[i]))
                first = (i, j, what, unit, x[i, j], lo[j], hi[j])
    if first is not None:
        i, j, what, unit, v, lo, hi = first
        bound = hi if v > hi else lo
        raise GoalRefused(INVALID_GOAL, f"{what} of {joint_names[j]} is {_fmt(v)} {unit} at t = "
                                        f"{_fmt(times[i] + t_offset)} s, beyond its limit {_fmt(bound)} {unit} "
                                        f"(the arm's range is [{_fmt(lo)}, {_fmt(hi)}])", t=float(times[i] + t_offset))


def resample_times(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Segment index and local time of the check samples: each segment at spacing <=
    CHECK_STEP and >= MIN_SUBSAMPLES inside, the whole bounded by MAX_CHECK_SAMPLES."""
    h = np.diff(times)
    m = np.maximum(np.ceil(h / CHECK_STEP), MIN_SUBSAMPLES + 1).astype(np.int64)
    total = int(m.sum())
    if total > MAX_CHECK_SAMPLES:  # long coarse trajectories: coarser, but never fewer inside
        scale = MAX_CHECK_SAMPLES / total
        m = np.maximum(np.floor(m * scale), MIN_SUBSAMPLES + 1).astype(np.int64)
        total = int(m.sum())
    seg = np.repeat(np.arange(len(h)), m)
    start = np.cumsum(m) - m
    frac = (np.arange(total) - start[seg]) / m[seg]
    return seg, frac * h[seg]


def _check_torque(t, state, dynamics, tau_limit, joint_names) -> None:
    tau_ff = dynamics(*state)
    over = np.abs(tau_ff) > tau_limit
    if over.any():
        i = int(np.argmax(over.any(axis=1)))
        j = int(np.argmax(over[i]))
        raise GoalRefused(INVALID_GOAL, f"torque of {joint_names[j]} is {_fmt(tau_ff[i, j])} N m at t = {_fmt(t[i])} s "
                                        f"(the controller's model), beyond its limit {_fmt(tau_limit[j])} N m",
                          t=float(t[i]))


def _from_start(times, p, v, a, start):
    """The goal's points after a knot at t = 0 with the desired state ``start`` (q, q', q''):
    what a trajectory whose first point is later than 0 s starts from (as JTC interpolates
    from its state before the trajectory). Velocities and accelerations the points do not
    carry stay missing (fitted next, from this knot)."""
    def row(x, arr):
        return None if arr is None else np.vstack([np.asarray(x, dtype=float).reshape(1, -1), arr])

    return np.r_[0.0, times], row(start.q, p), row(start.qd, v), row(start.qdd, a)


def _fit(times, p, v, start):
    """Fill in what the points do not carry (:mod:`.fitting`); returns v, a and what was fitted."""
    try:
        if v is None:
            v, a = fit_positions(times, p, start)
            return v, a, "positions"
        return v, fit_accelerations(times, p, v, start), "velocities"
    except (ValueError, np.linalg.LinAlgError) as e:
        raise GoalRefused(INVALID_GOAL, f"cannot fit the minimum-jerk spline through the points: {e}") from None


def check_trajectory(names, joint_names, times, pos, vel=None, acc=None, limits: Limits | None = None,
                     dynamics: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None,
                     slack: float = LIMIT_SLACK, start=None) -> Trajectory:
    """The goal's trajectory in ``joint_names`` order, or GoalRefused (module docstring).

    ``dynamics(q, qd, qdd)`` with arrays (m, n) returns the feedforward torques (m, n);
    ``slack``: the fraction by which v/a/j (and torque) may pass their limits; ``start``
    (``q``, ``qd``, ``qdd`` in ``joint_names`` order; None = rest, position unknown): the
    arm's desired state at the goal's start. A first point later than 0 s is reached from
    ``start`` (a knot at t = 0 with that state: ``from_start`` set), and a fit begins there.
    A fitted trajectory has ``fitted`` set ("positions" or "velocities"); ``fit_start`` is
    ``start`` when anything was made from it."""
    joint_names = [str(x) for x in joint_names]
    times, (p, v, a) = _arrays(names, joint_names, times, pos, vel, acc)
    first = float(times[0])
    from_start = start is not None and first > 0.0
    if from_start:
        times, p, v, a = _from_start(times, p, v, a, start)
    fitted = ""
    if a is None:
        v, a, fitted = _fit(times, p, v, start)
    traj = Trajectory(times, p, v, a, joint_names)
    traj.fitted, traj.from_start = fitted, from_start
    traj.fit_start = start if (fitted or from_start) else None
    if limits is None:
        return traj
    try:
        _check_limits(traj, times, p, v, a, limits, dynamics, slack, joint_names)
    except GoalRefused as e:
        where = ""
        if from_start and e.t is not None and e.t < first:
            where = (f", on the way from the arm's desired state at the goal's start to the first point "
                     f"(time_from_start {_fmt(first)} s)")
        if fitted and not e.reason.startswith("position"):
            what = "positions" if fitted == "positions" else "positions and velocities"
            raise GoalRefused(e.code, f"{e.reason}{where}, on the minimum-jerk spline fitted through the "
                                      + ("arm's desired state at the start and the " if from_start else "")
                                      + f"points' {what} at their times: give the points more time",
                              e.t) from None
        if where:
            raise GoalRefused(e.code, f"{e.reason}{where}: give the first point more time", e.t) from None
        raise
    return traj


def _check_limits(traj, times, p, v, a, limits, dynamics, slack, joint_names) -> None:
    check_samples(times, (p, v, a, None), limits._replace(j_max=None), joint_names, slack=slack)  # knots first
    tau_limit = limits.tau_max * (1.0 + slack)
    if len(times) == 1:
        if dynamics is not None:
            _check_torque(times, (p, v, a), dynamics, tau_limit, joint_names)
        return
    seg, tau = resample_times(times)
    # evenly thinned torque samples; the resampling starts every segment at its knot
    keep_every = max(1, math.ceil(len(seg) / MAX_TORQUE_POINTS))
    for s in range(0, len(seg), CHUNK):
        k, x = seg[s:s + CHUNK], tau[s:s + CHUNK]
        d = traj.derivatives_at(k, x)
        t = times[k] + x
        check_samples(t, d, limits, joint_names, slack=slack)
        if dynamics is not None:
            sel = slice((-s) % keep_every, None, keep_every)
            _check_torque(t[sel], (d[0][sel], d[1][sel], d[2][sel]), dynamics, tau_limit, joint_names)
        _hand_over_gil()  # between chunks
    if dynamics is not None:
        _check_torque(times[-1:], (p[-1:], v[-1:], a[-1:]), dynamics, tau_limit, joint_names)


def model_dynamics(model, data, friction=None):
    """``dynamics(q, qd, qdd)`` for :func:`check_trajectory`: Pinocchio's rnea on batches of
    :data:`YIELD_EVERY` points (``rneaInParallel`` on one thread: the same rnea, per column,
    without a Python call per point) plus the friction feedforward, vectorised. ``data``
    is kept for callers; the batches use a pool made from ``model`` (one model copy)."""
    import pinocchio as pin

    from puma_description import friction_torque

    pool = pin.ModelPool(model, 1)

    def dynamics(Q, QD, QDD):
        out = np.empty_like(Q)
        for s in range(0, len(Q), YIELD_EVERY):
            b = slice(s, s + YIELD_EVERY)
            # points as columns (the (n, batch) layout rneaInParallel takes), back as rows
            out[b] = pin.rneaInParallel(1, pool, Q[b].T, QD[b].T, QDD[b].T).T
            _hand_over_gil()  # between batches
        if friction is not None:
            out += friction_torque(QD, friction.viscous, friction.coulomb_pos, friction.coulomb_neg,
                                   friction.velocity_epsilon)
        return out

    return dynamics
