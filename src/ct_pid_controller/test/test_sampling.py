"""Quintic Hermite sampling of trajectory knots: exact at knots, C2, vectorised."""
import numpy as np
import pytest

from ct_pid_controller.sampling import Trajectory
from minjerk_planner import profiles, timing
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

Q0 = np.array([0.1, 0.4, -0.3, 0.2, -0.1, 0.0])
S = np.array([1.0, -0.6, 0.8, 1.2, -0.9, 1.5])
DT = 1e-3


def planned(kind, robot, dt=DT):
    T = float(timing.t_min(kind, S, robot.v_max, robot.a_max))
    t = np.arange(int(np.floor(T / dt)) + 1) * dt
    if t[-1] < T - 1e-12:
        t = np.append(t, T)
    r = profiles.evaluate(kind, S, T, t)
    return T, Trajectory(t, Q0 + r.q, r.qd, r.qdd)


@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_exact_at_knots(kind, robot):
    T, traj = planned(kind, robot)
    d = traj.sample(traj.times)
    np.testing.assert_allclose(d.q, traj.positions, rtol=0, atol=1e-13)
    np.testing.assert_allclose(d.qd, traj.velocities[:-1].tolist() + [np.zeros(6)], rtol=0, atol=1e-11)
    np.testing.assert_allclose(d.qdd[:-1], traj.accelerations[:-1], rtol=0, atol=1e-8)


@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_mid_knot_error_tiny(kind, robot):
    # 1 kHz knots of the paper's profiles. The quintic is reproduced exactly, the
    # piecewise cubic too except in the two segments that hold a jerk switch (T/4,
    # 3T/4), where the acceleration has a kink no C2 interpolant follows: there the
    # error is a small fraction of (jerk jump) x (knot spacing).
    T, traj = planned(kind, robot)
    tm = (traj.times[:-1] + traj.times[1:]) / 2
    exact = profiles.evaluate(kind, S, T, tm)
    d = traj.sample(tm)
    err = [np.abs(got - want) for got, want in zip((d.q, d.qd, d.qdd), (Q0 + exact.q, exact.qd, exact.qdd))]
    switch = np.zeros(len(tm), bool)
    if kind == MINMAX_JERK:
        for frac in (0.25, 0.75):
            switch |= (traj.times[:-1] <= frac * T) & (traj.times[1:] > frac * T)
        assert switch.sum() == 2
        jump = 64.0 * np.abs(S) / T**3
        h = DT
        assert np.all(err[0][switch] < 0.1 * jump * h**3)
        assert np.all(err[1][switch] < 0.1 * jump * h**2)
        assert np.all(err[2][switch] < 0.1 * jump * h)
    for e, tol in zip(err, (1e-13, 1e-10, 1e-7)):
        assert e[~switch].max() < tol


def test_min_energy_reproduced_from_few_knots(robot):
    # The quintic is a quintic Hermite on every sub-interval: 4 irregular knots suffice.
    T = 1.7
    tk = np.array([0.0, 0.3, 1.1, T])
    r = profiles.min_energy(S, T, tk)
    traj = Trajectory(tk, r.q, r.qd, r.qdd)
    t = np.linspace(0.0, T - 1e-9, 777)
    d = traj.sample(t)
    e = profiles.min_energy(S, T, t)
    np.testing.assert_allclose(d.q, e.q, atol=1e-12)
    np.testing.assert_allclose(d.qd, e.qd, atol=1e-11)
    np.testing.assert_allclose(d.qdd, e.qdd, atol=1e-10)


def test_c2_across_knots_for_arbitrary_data():
    rng = np.random.default_rng(3)
    tk = np.cumsum(rng.uniform(0.05, 0.3, 12))
    tk -= tk[0]
    pos, vel, acc = (rng.normal(size=(12, 6)) for _ in range(3))
    traj = Trajectory(tk, pos, vel, acc)
    eps = 1e-8
    inner = tk[1:-1]
    lo, hi = traj.sample(inner - eps), traj.sample(inner + eps)
    at = traj.sample(inner)
    for a, b, c, want, tol in zip(lo, hi, at, (pos[1:-1], vel[1:-1], acc[1:-1]), (1e-6, 1e-4, 1e-2)):
        np.testing.assert_allclose(a, b, atol=tol)
        np.testing.assert_allclose(c, want, atol=1e-9)
    # Between knots the derivatives are the derivatives (central differences).
    t = np.linspace(tk[0] + 0.01, tk[-1] - 0.01, 301)
    h = 1e-5
    p, m = traj.sample(t + h), traj.sample(t - h)
    d = traj.sample(t)
    np.testing.assert_allclose((p.q - m.q) / (2 * h), d.qd, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose((p.qd - m.qd) / (2 * h), d.qdd, rtol=1e-5, atol=1e-4)


def test_outside_the_knots_and_scalar_queries():
    tk = np.array([0.2, 0.5, 1.0])
    pos = np.arange(18.0).reshape(3, 6)
    vel = np.ones((3, 6))
    acc = np.full((3, 6), 2.0)
    traj = Trajectory(tk, pos, vel, acc)
    before = traj.sample(np.array([-1.0, 0.0, 0.2]))
    np.testing.assert_array_equal(before.q, np.tile(pos[0], (3, 1)))
    np.testing.assert_array_equal(before.qd, np.tile(vel[0], (3, 1)))
    np.testing.assert_array_equal(before.qdd, np.tile(acc[0], (3, 1)))
    after = traj.sample(np.array([1.0, 3.0]))
    np.testing.assert_array_equal(after.q, np.tile(pos[-1], (2, 1)))
    np.testing.assert_array_equal(after.qd, 0.0)
    np.testing.assert_array_equal(after.qdd, 0.0)
    one = traj.sample(0.77)
    many = traj.sample(np.array([0.1, 0.77, 2.0]))
    assert one.q.shape == (6,)
    for a, b in zip(one, many):
        np.testing.assert_allclose(a, b[1], rtol=1e-12, atol=1e-12)
    # The scalar path (one query per control tick) agrees with the vectorised one.
    for tq in np.concatenate([np.linspace(-0.5, 1.5, 41), tk]):
        for a, b in zip(traj.sample(float(tq)), traj.sample(np.array([tq]))):
            np.testing.assert_allclose(a, b[0], rtol=1e-12, atol=1e-12)
    single = Trajectory([0.0], pos[:1], vel[:1], acc[:1]).sample(np.array([-1.0, 0.0, 5.0]))
    np.testing.assert_array_equal(single.q, np.tile(pos[0], (3, 1)))


def test_constructor_refuses_bad_shapes():
    with pytest.raises(ValueError, match="strictly increasing"):
        Trajectory([0.0, 0.0], np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="shape"):
        Trajectory([0.0, 1.0], np.zeros((3, 6)), np.zeros((2, 6)), np.zeros((2, 6)))
