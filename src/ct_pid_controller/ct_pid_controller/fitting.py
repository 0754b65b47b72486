"""Knot velocities and accelerations for a trajectory that carries fewer derivatives.

A ``JointTrajectory`` may carry positions only, or positions and velocities (JTC
accepts both). The controller follows quintic Hermite segments (:mod:`.sampling`),
which need q, q', q'' at every knot; the missing ones are chosen so that the curve is
the minimum of the integral of jerk squared (the paper's ``min_energy`` criterion)
through what was given, at the given times:

* positions only: the minimum-jerk spline of :func:`minjerk_planner.vias.min_energy_spline`
  (a quintic per segment, continuous up to the 4th derivative at interior knots),
  starting from the arm's desired velocity and acceleration at the goal's start and
  ending at rest;
* positions and velocities: the same minimum with the velocities fixed at every knot
  and only the accelerations free. Stationarity in each interior acceleration leaves
  one condition, jerk continuous there (snap may jump: the velocity constraint's
  multiplier); with jerk at a segment's ends linear in its end accelerations this is a
  tridiagonal system, strictly diagonally dominant, one banded solve for all joints. The
  first acceleration is the arm's desired acceleration at the start (continuous
  acceleration at the splice), the last is zero (the arm holds after the end).

This is the same criterion the planner uses, extended to the data a JTC user sends;
a quintic Hermite with accelerations from a C2 cubic fit would be cheaper but is not a
minimum of anything the suite optimises, and would differ from the planner's spline
on the same positions.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from minjerk_planner import vias
from minjerk_planner.boundary import State


def _start(start, n):
    if start is None:
        return np.zeros(n), np.zeros(n)
    return np.asarray(start.qd, dtype=float).reshape(n), np.asarray(start.qdd, dtype=float).reshape(n)


def fit_positions(times, positions, start=None) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations (K, n) of the minimum-jerk spline through ``positions``
    (K, n) at ``times`` (K,), from ``start`` (its qd, qdd; None = rest) to rest."""
    t = np.asarray(times, dtype=float)
    P = np.asarray(positions, dtype=float)
    K, n = P.shape
    v0, a0 = _start(start, n)
    if K == 1:
        return np.zeros((1, n)), np.zeros((1, n))
    spline = vias.min_energy_spline(P, t, start=State(P[0], v0, a0), goal=None)
    c = spline.coeffs  # (n, K-1, 6), ascending in local time
    vel = np.zeros((K, n))
    acc = np.zeros((K, n))
    vel[:-1] = c[:, :, 1].T
    acc[:-1] = 2.0 * c[:, :, 2].T
    return vel, acc


def fit_accelerations(times, positions, velocities, start=None) -> np.ndarray:
    """Accelerations (K, n) minimising the integral of jerk^2 through ``positions`` and
    ``velocities`` at ``times``; the first is ``start.qdd`` (None = 0), the last 0."""
    t = np.asarray(times, dtype=float)
    P = np.asarray(positions, dtype=float)
    V = np.asarray(velocities, dtype=float)
    K, n = P.shape
    _, a0 = _start(start, n)
    acc = np.zeros((K, n))
    acc[0] = a0
    if K <= 2:
        return acc
    h = np.diff(t)[:, None]  # (K-1, 1)
    dp = np.diff(P, axis=0)
    # Jerk at the start and the end of segment k without its acceleration terms:
    #   j_start = (60 dp - (36 v0 + 24 v1) h)/h^3 - (9 a0 - 3 a1)/h
    #   j_end   = (60 dp - (24 v0 + 36 v1) h)/h^3 + (9 a1 - 3 a0)/h
    js = (60.0 * dp - (36.0 * V[:-1] + 24.0 * V[1:]) * h) / h**3
    je = (60.0 * dp - (24.0 * V[:-1] + 36.0 * V[1:]) * h) / h**3
    # interior knot k = 1..K-2: j_end(k-1) = j_start(k)
    #   -3/h_{k-1} a_{k-1} + 9 (1/h_{k-1} + 1/h_k) a_k - 3/h_k a_{k+1} = js_k - je_{k-1}
    inv = 1.0 / h[:, 0]
    rhs = js[1:] - je[:-1]  # (K-2, n)
    rhs[0] += 3.0 * inv[0] * a0
    m = K - 2
    ab = np.zeros((3, m))
    ab[0, 1:] = -3.0 * inv[1:m]  # super-diagonal: coefficient of a_{k+1} in row k-1
    ab[1] = 9.0 * (inv[:-1] + inv[1:])
    ab[2, :-1] = -3.0 * inv[1:m]  # sub-diagonal: coefficient of a_{k-1} in row k
    acc[1:-1] = scipy.linalg.solve_banded((1, 1), ab, rhs)
    return acc
