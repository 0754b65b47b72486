"""The paper's two optimal rest-to-rest joint profiles (Sections 3 and 4).

Both are evaluated in normalised time ``s = t / T`` and scaled by the signed
displacement ``S``: ``q = S f(s)``, ``q' = S f'(s) / T``, ``q'' = S f''(s) / T^2``,
``q''' = S f'''(s) / T^3``. Everything broadcasts: ``S`` has shape ``(..., n)``
(n joints, any number of leading motions), ``T`` has shape ``(...)`` (one
synchronised duration per motion, eq. 3.16 / 4.9), ``t`` has shape ``(m,)``;
results have shape ``(..., m, n)``. Before 0 the joint is at rest at 0, after
``T`` at rest at ``S``.

Formulas follow docs/PAPER_NOTES.md (the corrected formulas: the OCR has sign slips in 3.10).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

MINMAX_JERK = "minmax_jerk"
MIN_ENERGY = "min_energy"
JOINT_KINDS = (MINMAX_JERK, MIN_ENERGY)


class Samples(NamedTuple):
    """Position (relative to the start), velocity, acceleration, jerk."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray


def _normalised(S, T, t):
    S = np.asarray(S, dtype=float)
    T = np.asarray(T, dtype=float)
    t = np.asarray(t, dtype=float)
    if np.any(T <= 0):
        raise ValueError("duration T must be positive")
    Tb = T[..., None, None]
    s = t[..., :, None] / Tb
    return S[..., None, :], Tb, s


def _scale(S, T, f, f1, f2, f3, inside):
    # Outside [0, T] the motion is at rest: derivatives vanish. Mask on the
    # normalised curves (one column per motion), then broadcast over joints.
    return Samples(
        S * f,
        S * (np.where(inside, f1, 0.0) / T),
        S * (np.where(inside, f2, 0.0) / T**2),
        S * (np.where(inside, f3, 0.0) / T**3),
    )


def minmax_jerk(S, T, t) -> Samples:
    """Minimum of max |jerk| (Section 3): bang-bang jerk +a, -a, +a, ``a = 32 S / T^3``.

    Switches at T/4 and 3T/4 (eqs. 3.9-3.12, corrected sign in phase II).
    """
    S, T, s = _normalised(S, T, t)
    inside = (s >= 0.0) & (s <= 1.0)
    s = np.clip(s, 0.0, 1.0)
    a = 32.0
    p1 = s < 0.25
    p3 = s >= 0.75
    # Phase I, II, III in normalised time (T = 1, S = 1).
    f3 = np.where(p1 | p3, a, -a)
    f2 = np.where(p1, a * s, np.where(p3, a * (s - 1.0), -a * s + a / 2))
    f1 = np.where(p1, a * s**2 / 2, np.where(p3, a * (s - 1.0) ** 2 / 2,
                                               -a * s**2 / 2 + a * s / 2 - a / 16))
    f0 = np.where(
        p1,
        a * s**3 / 6,
        np.where(
            p3,
            a * s**3 / 6 - a * s**2 / 2 + a * s / 2 - 13 * a / 96,
            -a * s**3 / 6 + a * s**2 / 4 - a * s / 16 + a / 192,
        ),
    )
    return _scale(S, T, f0, f1, f2, f3, inside)


def min_energy(S, T, t) -> Samples:
    """Minimum of the integral of jerk squared (Section 4): the quintic (eq. 4.5)."""
    S, T, s = _normalised(S, T, t)
    inside = (s >= 0.0) & (s <= 1.0)
    s = np.clip(s, 0.0, 1.0)
    f0 = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    f1 = s**2 * (30.0 - 60.0 * s + 30.0 * s**2)
    f2 = s * (60.0 - 180.0 * s + 120.0 * s**2)
    f3 = 60.0 - 360.0 * s + 360.0 * s**2
    return _scale(S, T, f0, f1, f2, f3, inside)


PROFILES = {MINMAX_JERK: minmax_jerk, MIN_ENERGY: min_energy}

# Closed-form peaks of |q'|, |q''|, |q'''| per unit |S| / T^k, and the integral
# of jerk^2 per unit S^2 / T^5 (ERRATA, "Derived facts").
PEAK_COEFFICIENTS = {
    MINMAX_JERK: (2.0, 8.0, 32.0, 1024.0),
    MIN_ENERGY: (15.0 / 8.0, 10.0 / np.sqrt(3.0), 60.0, 720.0),
}


class Peaks(NamedTuple):
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    jerk_energy: np.ndarray


def peaks(kind: str, S, T) -> Peaks:
    """Closed-form peak |q'|, |q''|, |q'''| and the integral of jerk^2, per joint."""
    cv, ca, cj, ce = PEAK_COEFFICIENTS[kind]
    S = np.abs(np.asarray(S, dtype=float))
    T = np.asarray(T, dtype=float)[..., None]
    return Peaks(cv * S / T, ca * S / T**2, cj * S / T**3, ce * S**2 / T**5)


def evaluate(kind: str, S, T, t) -> Samples:
    """Evaluate the joint-space profile ``kind`` (see module docstring for shapes)."""
    try:
        return PROFILES[kind](S, T, t)
    except KeyError:
        raise ValueError(f"unknown joint profile {kind!r}; known: {', '.join(JOINT_KINDS)}") from None
