"""The paper's Section 6 Cartesian baselines: a straight line in task space.

The tool point moves on the segment from the start pose's position to the
goal's; the orientation follows the slerp between the two rotations
(constant in the paper's move). A path parameter ``sigma(t)`` in [0, 1]
drives both:

- ``cartesian_triangular``: ``sigma`` is the bang-bang jerk profile of
  Section 3 with S = 1 (``profiles.minmax_jerk``): rest to rest, the path
  acceleration a triangle wave;
- ``cartesian_constant_velocity``: ``sigma = t / T``, constant speed ``L / T``;
  the velocity jumps at both ends.

Joints follow by closed-form IK in one configuration (the start's),
``q = g(sigma(t))``: the geometric path ``g`` (``path.CartesianPath``) is
solved and checked once per request, the time law
(``trajectory.TriangularLaw``, ``trajectory.ConstantVelocityLaw``) only
times it, and ``trajectory.chain_rule`` gives the joint derivatives. T_min
comes from the path's cached derivatives and the law's closed form, so a
request solves the path once whatever T it asks for.
"""
from __future__ import annotations

import numpy as np

from .path import CartesianPath
from .profiles import Samples
from .trajectory import ConstantVelocityLaw, PathTrajectory, TriangularLaw, path_unit_peaks

CARTESIAN_TRIANGULAR = "cartesian_triangular"
CARTESIAN_CONSTANT_VELOCITY = "cartesian_constant_velocity"
CARTESIAN_KINDS = (CARTESIAN_TRIANGULAR, CARTESIAN_CONSTANT_VELOCITY)
# The Section 5 kinds on the same line (solved in section5.py; named here so that
# planning need not import CasADi until one is asked for).
CARTESIAN_MINMAX_JERK = "cartesian_minmax_jerk"
CARTESIAN_MIN_ENERGY = "cartesian_min_energy"
SECTION5_KINDS = (CARTESIAN_MINMAX_JERK, CARTESIAN_MIN_ENERGY)
LAWS = {CARTESIAN_TRIANGULAR: TriangularLaw, CARTESIAN_CONSTANT_VELOCITY: ConstantVelocityLaw}


def _check_kind(kind):
    if kind not in CARTESIAN_KINDS:
        raise ValueError(f"unknown Cartesian kind {kind!r}; known: {', '.join(CARTESIAN_KINDS)}")


def path_parameter(kind, T, t):
    """``(sigma, sigma', sigma'', sigma''')`` at times ``t`` ``(m,)`` for duration ``T``.

    ``cartesian_triangular``: exact, ``profiles.minmax_jerk(1, T, t)``.
    ``cartesian_constant_velocity``: see ``trajectory.ConstantVelocityLaw`` (at
    rest on the end samples; the velocity steps appear as one-sample impulses;
    ``t`` must be strictly increasing).
    """
    _check_kind(kind)
    return LAWS[kind](T)(t)


def unit_peaks(kind, path: CartesianPath):
    """Peaks of ``path`` timed by ``kind``'s law at T = 1 (they scale as 1/T^k); cached on the path."""
    _check_kind(kind)
    cache = path.__dict__.setdefault("_unit_peaks", {})
    if kind not in cache:
        cache[kind] = path_unit_peaks(path, LAWS[kind](1.0))
    return cache[kind]


def cartesian_trajectory(kind, path: CartesianPath, T) -> PathTrajectory:
    """``kind``'s time law of duration ``T`` driving ``path``."""
    return PathTrajectory(kind, path, LAWS[kind](T), unit_peaks(kind, path))


def t_min_of_path(kind, path: CartesianPath, table):
    """``(t_min, t_min_per_joint (6,))`` of ``path`` timed by ``kind``'s law (see cartesian_t_min)."""
    pk = unit_peaks(kind, path)
    per_joint = pk.velocity / table.v_max
    if kind == CARTESIAN_TRIANGULAR:
        per_joint = np.maximum(per_joint, np.sqrt(pk.acceleration / table.a_max))
        per_joint = np.maximum(per_joint, np.cbrt(pk.jerk / table.j_max))
    return float(per_joint.max()), per_joint


def check_samples(path: CartesianPath, q, t):
    """Raise IKError if sampled joint angles ``q`` ``(m, 6)`` at times ``t`` leave the limits or
    come near a singularity (the check grid's test, for the samples between its points)."""
    path.check_joints(q, where=lambda k: f"the sample at t = {t[k]:.6g} s")


def cartesian_samples(kind, T_start, T_goal, q_start, T, t, table, configuration=None) -> Samples:
    """Joint samples of the Cartesian baseline ``kind``, duration ``T``, at times ``t`` ``(m,)``.

    ``q_start`` are the start's joint angles (they fix the configuration
    unless ``configuration`` is given, and the 2 pi branch). Returns
    ``Samples`` with ABSOLUTE joint angles ``q`` ``(m, 6)`` and ``qd, qdd, qddd``:
    ``trajectory.chain_rule`` of the path's derivatives and ``path_parameter``
    (for constant velocity the end impulses appear as described there).

    Raises IKError if any sample, or any point of the path's check grid, is
    out of reach, outside the joint limits or near a singularity
    (``kinematics.SINGULAR_TOL``), or if the IK jumps (a singularity crossed
    between points).
    """
    _check_kind(kind)
    law = LAWS[kind](T)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    law(t)  # bad T or t are refused before any IK
    path = CartesianPath(T_start, T_goal, q_start, table, configuration)
    s = PathTrajectory(kind, path, law).at_time(t)
    check_samples(path, s.q, t)
    return s


def cartesian_t_min(kind, T_start, T_goal, q_start, table, configuration=None):
    """Minimum duration ``(t_min, t_min_per_joint (6,))`` from the table's v_max, a_max.

    Exact time scaling: the law is fixed in u = t / T, so peak |qd_i| = V_i / T
    and peak |qdd_i| = A_i / T^2, with V_i, A_i the peaks at T = 1
    (``trajectory.path_unit_peaks``: from the path's cached derivatives,
    refined to the maxima between grid points). Per joint
    ``t_i = max(V_i / v_max_i, sqrt(A_i / a_max_i))``; ``t_min = max_i t_i``.
    ``cartesian_constant_velocity``: its acceleration is an impulse at both
    ends for every T, so no duration meets an acceleration limit; only the
    velocity limits count (``t_i = V_i / v_max_i``).
    """
    _check_kind(kind)
    return t_min_of_path(kind, CartesianPath(T_start, T_goal, q_start, table, configuration), table)
