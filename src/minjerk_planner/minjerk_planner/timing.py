"""Minimum execution time from joint velocity, acceleration and jerk limits.

Per joint (eq. 3.15 for ``minmax_jerk``, eq. 4.8 for ``min_energy``)::

    T_i = max(sqrt(c_a |S_i| / a_max_i), c_v |S_i| / v_max_i [, cbrt(c_j |S_i| / j_max_i)])

where ``c_v``, ``c_a``, ``c_j`` are the profile's peak velocity, acceleration and
jerk per unit ``|S|/T``, ``|S|/T^2``, ``|S|/T^3``: ``(2, 8, 32)`` for the bang-bang
jerk profile (``sqrt(8) = 2.8284``) and ``(15/8, 10/sqrt(3), 60)`` for the quintic
(``sqrt(10/sqrt(3)) = 2.4028``). The jerk term is ours: the paper's two terms
alone let a short move's jerk grow as ``|S|^(-1/2)`` at T_min, past any jerk
limit; with ``j_max`` given it is the third bound of the same form. All joints
share one duration, the largest ``T_i`` (eq. 3.16). At ``T = T_i`` the binding
limit is met with equality, so any ``T >= max T_i`` keeps every joint within its
limits (each peak falls monotonically with T).
"""
from __future__ import annotations

import numpy as np

from .profiles import PEAK_COEFFICIENTS


class DurationTooShort(ValueError):
    """A requested duration below the minimum time."""


def t_min_per_joint(kind: str, S, v_max, a_max, j_max=None) -> np.ndarray:
    """Per-joint minimum time; ``S`` has shape ``(..., n)``, the limits ``(n,)``;
    ``j_max=None`` gives the paper's (3.15)/(4.8) alone."""
    try:
        cv, ca, cj, _ = PEAK_COEFFICIENTS[kind]
    except KeyError:
        raise ValueError(f"no closed-form minimum time for kind {kind!r}") from None
    S = np.abs(np.asarray(S, dtype=float))
    T = np.maximum(np.sqrt(ca * S / np.asarray(a_max, float)), cv * S / np.asarray(v_max, float))
    if j_max is not None:
        T = np.maximum(T, np.cbrt(cj * S / np.asarray(j_max, float)))
    return T


def t_min(kind: str, S, v_max, a_max, j_max=None) -> np.ndarray:
    """Synchronised minimum time (eq. 3.16): the largest per-joint minimum."""
    return t_min_per_joint(kind, S, v_max, a_max, j_max).max(axis=-1)


def resolve_duration(duration: float, t_minimum: float, rtol: float = 1e-9) -> float:
    """Duration 0 means ``t_minimum``; a positive duration below it is refused."""
    if not np.isfinite(duration) or duration < 0:
        raise ValueError(f"duration must be a finite number >= 0 (0 = T_min), got {duration}")
    if duration == 0:
        return float(t_minimum)
    if duration < t_minimum * (1 - rtol):
        raise DurationTooShort(
            f"duration {duration:.6g} s is below T_min = {t_minimum:.6g} s, the shortest time "
            "that keeps every joint within its velocity, acceleration and jerk limits"
        )
    return float(duration)
