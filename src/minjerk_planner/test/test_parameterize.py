"""Timing a positions-only waypoint path (the core of ``~/time_parameterize``).

Peer: TOPP-RA, time-optimal along its own spline through the same waypoints
under the same velocity/acceleration limits, with no jerk limit.
"""
import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint

from minjerk_planner import boundary as b
from minjerk_planner import parameterize
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

V = np.array([8.0, 10.0, 10.0, 5.0, 5.0, 5.0])
A = np.array([10.0, 12.0, 12.0, 8.0, 8.0, 8.0])
J = np.array([50.0, 60.0, 60.0, 40.0, 40.0, 40.0])
LIM = b.limits(V, A, J, -np.full(6, 3.0), np.full(6, 3.0))


def path20(seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.uniform(-0.25, 0.25, (20, 6)), axis=0)


@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_twenty_waypoints_are_passed_within_the_limits(kind):
    P = path20()
    tp = parameterize.time_parameterize(P, LIM, kind)
    tr = tp.trajectory
    assert tp.waypoint_times.shape == (20,) and np.all(np.diff(tp.waypoint_times) > 0)
    assert tp.waypoint_times[0] == 0 and tp.waypoint_times[-1] == pytest.approx(tp.duration, rel=1e-15)
    np.testing.assert_allclose(tr.derivatives(tp.waypoint_times, 0)[0], P, atol=1e-10)
    t = np.union1d(np.linspace(0, tp.duration, 50_001), tr.knots)
    d = tr.derivatives(t, 3)
    for k, cap in ((1, V), (2, A), (3, J)):
        assert np.all(np.abs(d[k]).max(0) <= cap * (1 + 1e-9))
    # Rest to rest, and the shortest such timing: one limit is met exactly.
    end = tr.end_state()
    np.testing.assert_allclose(end.qd, 0, atol=1e-9)
    np.testing.assert_allclose(tr.derivatives([0.0], 1)[1, 0], 0, atol=1e-12)
    r = b._ratios(tp.peaks, LIM)[:, :3]
    assert -1e-9 <= r.max() <= b.LIMIT_RTOL


def toppra_trajectory(P):
    path = toppra.SplineInterpolator(np.linspace(0.0, 1.0, P.shape[0]), P)
    cons = [toppra.constraint.JointVelocityConstraint(np.vstack([-V, V]).T),
            toppra.constraint.JointAccelerationConstraint(np.vstack([-A, A]).T)]
    return toppra.algorithm.TOPPRA(cons, path).compute_trajectory()


def test_against_toppra_ours_is_slower_and_far_less_jerky():
    P = path20(1)
    ours = parameterize.time_parameterize(P, LIM, MIN_ENERGY)
    ref = toppra_trajectory(P)
    t = np.linspace(0, ref.duration, 100_001)
    ref_jerk = np.abs(np.diff(ref(t, 2), axis=0) / np.diff(t)[:, None]).max(0)  # its spline's jerk
    # Time-optimal under v/a alone (on its own path through the same waypoints) is faster ...
    assert ref.duration < ours.duration
    # ... and pays for it in jerk, far beyond the limit we keep.
    assert ref_jerk.max() > 5 * J.max()
    assert np.all(ours.peaks.jerk <= J * (1 + 1e-9))


def test_repeated_waypoints_share_a_time_and_bad_paths_are_refused():
    P = path20(2)[:6]
    P = np.insert(P, 3, P[2], axis=0)  # a repeat, as planners emit
    tp = parameterize.time_parameterize(P, LIM)
    assert tp.waypoint_times.shape == (7,) and tp.waypoint_times[3] == tp.waypoint_times[2]
    np.testing.assert_allclose(tp.trajectory.derivatives(tp.waypoint_times, 0)[0], P, atol=1e-12)
    with pytest.raises(ValueError, match="at least 2 waypoints"):
        parameterize.time_parameterize(P[:1], LIM)
    with pytest.raises(ValueError, match="duration"):
        parameterize.time_parameterize(P, LIM, duration=-1.0)
    with pytest.raises(b.Infeasible, match="exceeds joint"):
        parameterize.time_parameterize(P, LIM, duration=0.01)
    longer = parameterize.time_parameterize(P, LIM, duration=2 * tp.duration)
    assert longer.duration == pytest.approx(2 * tp.duration)
