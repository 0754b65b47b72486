"""Position-only and position+velocity goals: the fitted minimum-jerk spline.

Oracles: the integral of jerk^2 of the fit is compared with a generic optimiser
(scipy L-BFGS over the free knot derivatives, the energy integrated exactly from the
Hermite coefficients), and the limits with a dense resampling."""
import numpy as np
import pytest
import scipy.optimize

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import GoalRefused, Limits, check_trajectory
from ct_pid_controller.sampling import DesiredState, Trajectory, quintic_hermite_coefficients
from puma_description.robot import load_robot

ROBOT = load_robot("puma560")
NAMES = list(ROBOT.joint_names)
LIM = Limits.from_robot(ROBOT)
Q0 = np.array([0.1, 0.6, -0.9, 0.2, 0.5, -0.3])


def path(K=20, seed=0, step=0.05):
    rng = np.random.default_rng(seed)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.25, 0.45, K - 1)])
    P = Q0 + np.cumsum(np.vstack([np.zeros(6), rng.uniform(-step, step, (K - 1, 6))]), axis=0)
    return t, P


def energy(t, P, V, A):
    """Exact integral of jerk^2 per joint of the quintic Hermite through the knots."""
    c = quintic_hermite_coefficients(t, P, V, A)  # (K-1, 6, n)
    h = np.diff(t)[:, None]
    c3, c4, c5 = c[:, 3], c[:, 4], c[:, 5]
    e = (36 * c3**2 * h + 144 * c3 * c4 * h**2 + (192 * c4**2 + 240 * c3 * c5) * h**3
         + 720 * c4 * c5 * h**4 + 720 * c5**2 * h**5)
    return e.sum(axis=0)


def one_sided(traj, k):
    """Derivatives 0..3 at interior knots k from the left and from the right, and snap."""
    t = traj.times
    left = traj.derivatives_at(k - 1, t[k] - t[k - 1])
    right = traj.derivatives_at(k, np.zeros(len(k)))
    c = traj._coef
    snap_l = 24 * c[k - 1, 4] + 120 * c[k - 1, 5] * (t[k] - t[k - 1])[:, None]
    snap_r = 24 * c[k, 4]
    return left, right, snap_l, snap_r


@pytest.mark.parametrize("seed", range(5))
def test_positions_only_fit_passes_every_point_and_is_c4_at_the_knots(seed):
    t, P = path(seed=seed)
    tr = check_trajectory(NAMES, NAMES, t, P, None, None, LIM)
    assert tr.fitted == "positions"
    s = tr.sample(t)
    assert np.abs(s.q - P).max() <= 1e-12
    np.testing.assert_array_equal(tr.velocities[[0, -1]], 0.0)  # from rest (holding) to rest
    np.testing.assert_array_equal(tr.accelerations[[0, -1]], 0.0)
    k = np.arange(1, len(t) - 1)
    left, right, sl, sr = one_sided(tr, k)
    for i, scale in enumerate((1.0, 1.0, 1.0, 100.0)):  # q, q', q'', q''' continuous
        assert np.abs(left[i] - right[i]).max() <= 1e-9 * scale, i
    assert np.abs(sl - sr).max() <= 1e-6  # snap too (min_energy_spline is C4 inside)


def test_positions_only_fit_is_the_minimum_of_the_jerk_energy():
    t, P = path(K=8, seed=3)
    tr = check_trajectory(NAMES, NAMES, t, P, None, None, LIM)
    ours = energy(t, P, tr.velocities, tr.accelerations)
    j = 0  # the joints are independent; one is enough for the optimiser

    def cost(x):
        V = np.zeros((8, 1))
        A = np.zeros((8, 1))
        V[1:-1, 0], A[1:-1, 0] = x[:6], x[6:]
        return energy(t, P[:, [j]], V, A)[0]

    res = scipy.optimize.minimize(cost, np.zeros(12), method="L-BFGS-B", options={"maxiter": 5000, "gtol": 1e-12})
    assert ours[j] <= res.fun * (1 + 1e-9)
    np.testing.assert_allclose(ours[j], res.fun, rtol=1e-6)


def test_position_velocity_fit_honours_the_velocities_with_continuous_jerk_and_least_energy():
    t, P = path(K=10, seed=4)
    V = check_trajectory(NAMES, NAMES, t, P, None, None, LIM).velocities * 0.8  # some plausible velocities
    V[-1] = 0.0
    tr = check_trajectory(NAMES, NAMES, t, P, V, None, LIM)
    assert tr.fitted == "velocities"
    s = tr.sample(t[:-1])
    assert np.abs(s.q - P[:-1]).max() <= 1e-12 and np.abs(s.qd - V[:-1]).max() <= 1e-12
    k = np.arange(1, len(t) - 1)
    left, right, _, _ = one_sided(tr, k)
    assert np.abs(left[2] - right[2]).max() <= 1e-9  # acceleration continuous
    assert np.abs(left[3] - right[3]).max() <= 1e-7  # jerk continuous (the stationarity condition)
    ours = energy(t, P, V, tr.accelerations)

    def cost(x):
        A = np.zeros((10, 6))
        A[1:-1] = x.reshape(8, 6)
        return energy(t, P, V, A).sum()

    res = scipy.optimize.minimize(cost, np.zeros(48), method="L-BFGS-B", options={"maxiter": 5000, "gtol": 1e-12})
    assert ours.sum() <= res.fun * (1 + 1e-9)
    np.testing.assert_allclose(ours.sum(), res.fun, rtol=1e-6)


def test_fit_from_a_moving_start_begins_with_its_velocity_and_acceleration():
    t, P = path(K=6, seed=5)
    start = DesiredState(P[0], np.r_[0.3, -0.2, 0.1, 0.0, 0.2, -0.1], np.r_[1.0, 0.5, -0.5, 0.0, 0.0, 0.2])
    tr = check_trajectory(NAMES, NAMES, t, P, None, None, LIM, start=start)
    np.testing.assert_array_equal(tr.velocities[0], start.qd)
    np.testing.assert_array_equal(tr.accelerations[0], start.qdd)
    assert tr.fit_start is start
    np.testing.assert_array_equal(tr.velocities[-1], 0.0)
    V = tr.velocities.copy()
    tr2 = check_trajectory(NAMES, NAMES, t, P, V, None, LIM, start=start)
    np.testing.assert_array_equal(tr2.accelerations[0], start.qdd)


def test_a_too_fast_position_only_path_is_refused_with_the_first_violation():
    t, P = path(seed=1)
    e = pytest.raises(GoalRefused, check_trajectory, NAMES, NAMES, t * 0.1, P, None, None, LIM).value
    assert e.code == codes.INVALID_GOAL
    assert "beyond its limit" in e.reason and "minimum-jerk spline fitted through the points' positions" in e.reason
    what = e.reason.split(" of ")[0]
    joint = e.reason.split(" of ")[1].split(" ")[0]
    value = float(e.reason.split(" is ")[1].split(" ")[0])
    t_bad = float(e.reason.split("at t = ")[1].split(" s")[0])
    # the violation is real: the fitted curve has that value there, beyond the limit
    tr = check_trajectory(NAMES, NAMES, t * 0.1, P, None, None, None)
    order = {"velocity": 1, "acceleration": 2, "jerk": 3}[what]
    lim = {"velocity": ROBOT.v_max, "acceleration": ROBOT.a_max, "jerk": ROBOT.j_max}[what]
    j = NAMES.index(joint)
    k = min(int(np.searchsorted(tr.times, t_bad, side="right")) - 1, len(tr.times) - 2)
    x = tr.derivatives_at(np.array([k]), np.array([t_bad - tr.times[k]]))[order][0, j]
    np.testing.assert_allclose(x, value, rtol=1e-5)
    assert abs(value) > lim[j] * 1.01
    # the same points at their own (slower) times pass
    check_trajectory(NAMES, NAMES, t, P, None, None, LIM)


@pytest.mark.parametrize("vel, acc, words", [
    (None, "acc", "accelerations but no velocities"),
    ("short", None, "velocities must have one value per joint name"),
])
def test_malformed_partial_points_are_refused(vel, acc, words):
    t, P = path(K=4)
    v = np.zeros((3, 6)) if vel == "short" else None
    a = np.zeros((4, 6)) if acc else None
    e = pytest.raises(GoalRefused, check_trajectory, NAMES, NAMES, t, P, v, a, LIM).value
    assert e.code == codes.INVALID_GOAL and words in e.reason, e.reason


def test_a_later_first_point_is_fitted_from_the_moving_state_at_zero():
    t, P = path(K=4)
    start = DesiredState(P[0] - 0.01, np.full(6, 0.1), np.zeros(6))
    tr = check_trajectory(NAMES, NAMES, t + 0.5, P, None, None, LIM, start=start)  # test_single_point.py: more
    assert tr.from_start and tr.start_time == 0.0 and len(tr.times) == 5
    np.testing.assert_array_equal(tr.velocities[0], start.qd)
    tr = check_trajectory(NAMES, NAMES, t + 0.5, P, None, None, LIM)  # no known start: as given
    assert isinstance(tr, Trajectory) and tr.start_time == 0.5


def test_single_point_holds_it():
    tr = check_trajectory(NAMES, NAMES, [0.0], Q0[None], None, None, LIM)
    assert tr.fitted == "positions" and np.all(tr.velocities == 0) and np.all(tr.accelerations == 0)
