"""Time a geometric waypoint path: positions only in, a timed trajectory out.

A motion planner's path (OMPL/MoveIt, a ``JointTrajectory`` with positions
only) has no times. We pass through every waypoint with the minimum-jerk
spline of :mod:`.vias` (``min_energy``: the least integral of jerk^2, C4 at
the waypoints; or ``minmax_jerk``: the least peak jerk, by LP), from rest to
rest, and choose the waypoint times: the distribution that minimises jerk,
stretched to the shortest total that keeps every joint within its v/a/j
limits (hard limits: the peaks are exact). Unlike a time-optimal
parameterisation (TOPP-RA, TOTG), which rides the acceleration limits and
has unbounded jerk, the result is jerk-limited and smooth; it takes longer.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import vias as _vias
from .boundary import Limits, Peaks, Trajectory
from .profiles import MIN_ENERGY, MINMAX_JERK


class TimedPath(NamedTuple):
    trajectory: Trajectory
    waypoint_times: np.ndarray  # (m,) one per waypoint given (merged repeats share a time)
    duration: float
    peaks: Peaks  # exact per-joint max |q'|, |q''|, |q'''| and position range


def time_parameterize(waypoints, lim: Limits, kind: str = MIN_ENERGY, duration: float | None = None) -> TimedPath:
    """Timed trajectory through ``waypoints`` (m, n) from rest to rest within ``lim``.

    ``duration`` None or 0: the shortest total at the jerk-minimising
    distribution; a positive value: that total (refused if it breaks a limit).
    Consecutive repeated waypoints are merged; raises ``boundary.Infeasible``
    (limits) or ``ValueError`` (malformed input) with the reason.
    """
    P = np.asarray(waypoints, dtype=float)
    if P.ndim != 2 or P.shape[0] < 2:
        raise ValueError(f"a waypoint path needs at least 2 waypoints of {lim.v_max.size} joints, "
                         f"got an array of shape {P.shape}")
    if duration is not None and (not np.isfinite(duration) or duration < 0):
        raise ValueError(f"duration must be a finite number >= 0 s (0 = the shortest), got {duration}")
    if kind not in (MIN_ENERGY, MINMAX_JERK):
        raise ValueError(f"unknown kind {kind!r}; known: {MIN_ENERGY}, {MINMAX_JERK}")
    plan = _vias.plan(kind, P, lim, duration=duration or None)
    _, keep = _vias._dedupe(_vias._check_vias(P, lim.v_max.size))
    times = plan.via_times[np.cumsum(keep) - 1]
    return TimedPath(plan.trajectory, times, plan.duration, plan.peaks)
