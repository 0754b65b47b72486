"""builtin_interfaces Time/Duration <-> integer nanoseconds.

Integer nanoseconds are the suite's time base (lockstep stamps are k * dt_ns, so
an echoed stamp matches exactly); floats only at the edges.
"""
from __future__ import annotations

import numpy as np

NS = 1_000_000_000


def to_ns(stamp) -> int:
    """A builtin_interfaces Time or Duration as integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def to_seconds(stamp) -> float:
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def durations_to_seconds(durations) -> np.ndarray:
    """Seconds (K,) of a sequence of Time/Duration messages (e.g. points' time_from_start),
    ``sec + nanosec * 1e-9`` as :func:`to_seconds` gives one."""
    durations = list(durations)
    sec = np.fromiter((d.sec for d in durations), np.int64, len(durations))
    nsec = np.fromiter((d.nanosec for d in durations), np.int64, len(durations))
    return sec.astype(float) + nsec * 1e-9


def set_ns(stamp, ns: int):
    """Fill a Time/Duration in place from integer nanoseconds (negative ones floor to
    sec < 0, nanosec in [0, 1e9), as builtin_interfaces requires); returns it."""
    sec, nsec = divmod(int(ns), NS)
    stamp.sec, stamp.nanosec = sec, nsec
    return stamp


def seconds_to_ns(t) -> np.ndarray:
    """Seconds (scalar or array) to integer nanoseconds, rounded to the nearest."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)


def split_ns(ns) -> tuple[np.ndarray, np.ndarray]:
    """Arrays of (sec, nanosec) for an array of integer nanoseconds."""
    return np.divmod(np.asarray(ns, dtype=np.int64), NS)
