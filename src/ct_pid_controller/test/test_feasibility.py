"""Goal checks and the smooth stop: refusals with their reasons, limits between knots."""

import numpy as np
import pytest

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import GoalRefused, Limits, check_trajectory, model_dynamics
from ct_pid_controller.law import Friction
from ct_pid_controller.model import build_model
from ct_pid_controller.stopping import peaks, plan_stop
from minjerk_planner.planning import MotionRequest, plan
from puma_description import load_table

TABLE = load_table()
NAMES = list(TABLE.joint_names)
LIM = Limits.from_table(TABLE)
Q0 = np.array([0.1, 0.6, -0.9, 0.2, 0.5, -0.3])


def refused(*args, **kw):
    with pytest.raises(GoalRefused) as e:
        check_trajectory(*args, **kw)
    return e.value


def two_points(dq=0.1, T=1.0, v=None):
    times = np.array([0.0, T])
    pos = np.vstack([Q0, Q0 + dq])
    vel = np.zeros((2, 6)) if v is None else v
    return times, pos, vel, np.zeros((2, 6))


def test_planned_motion_passes_and_is_reordered_by_name():
    p = plan(MotionRequest(start_joints=Q0, goal_joints=Q0 + 0.4, kind="minmax_jerk", sample_period=0.001), TABLE)
    perm = [3, 1, 0, 5, 2, 4]
    traj = check_trajectory([NAMES[i] for i in perm], NAMES, p.time, p.q[:, perm], p.qd[:, perm], p.qdd[:, perm], LIM)
    np.testing.assert_allclose(traj.positions, p.q)
    assert traj.joint_names == tuple(NAMES)


@pytest.mark.parametrize("names, words", [
    (NAMES[:5], "missing"), (NAMES[:5] + ["joint_1"], "repeat"), (NAMES[:5] + ["elbow"], "unknown")])
def test_names_are_invalid_joints(names, words):
    t, p, v, a = two_points()
    e = refused(names, NAMES, t, p, v, a, LIM)
    assert e.code == codes.INVALID_JOINTS and words in e.reason


def test_one_rad_step_in_one_ms_is_refused_between_the_knots():
    t, p, v, a = two_points(dq=np.array([1.0, 0, 0, 0, 0, 0]), T=0.001)
    e = refused(NAMES, NAMES, t, p, v, a, LIM)
    # zero velocity at both knots: only the interpolated curve shows the violation
    assert e.code == codes.INVALID_GOAL and "velocity of joint_1" in e.reason and "limit 8 rad/s" in e.reason
    t_bad = float(e.reason.split("at t = ")[1].split(" s")[0])
    assert 0.0 < t_bad < 0.001  # the first resampled point beyond the limit, inside the segment


def test_huge_knot_velocity_is_refused_at_that_knot():
    v = np.zeros((2, 6))
    v[1, 2] = 1e300
    t, p, _, a = two_points(v=v)
    e = refused(NAMES, NAMES, t, p, v, a, LIM)
    assert "velocity of joint_3 is 1e+300 rad/s at t = 1 s" in e.reason


def test_position_limit_between_knots_and_acceleration_limit():
    t, p, v, a = two_points()
    v[0, 0] = 6.0  # overshoot past the first point's position for joint 1 ... within v, a too high
    e = refused(NAMES, NAMES, t, p, v, a, LIM)
    assert e.code == codes.INVALID_GOAL and "acceleration of joint_1" in e.reason
    # both knots inside the range, the curve between them outside it
    t, p, v, a = two_points(dq=0.0, T=0.5)
    p[:, 1] = TABLE.q_max[1] - 0.001
    v[0, 1] = 0.5
    e = refused(NAMES, NAMES, t, p, v, a, LIM)
    assert "position of joint_2" in e.reason and "limit 3.92699 rad" in e.reason, e.reason


@pytest.mark.parametrize("mutate, words", [
    (lambda t, p, v, a: (t[::-1].copy(), p, v, a), "increase strictly"),
    (lambda t, p, v, a: (t, p * np.nan, v, a), "non-finite position"),
    (lambda t, p, v, a: (t - 1.0, p, v, a), ">= 0"),
    (lambda t, p, v, a: (t, p, v[:, :3], a), "velocities must have"),
])
def test_malformed_goals_say_what_is_wrong(mutate, words):
    e = refused(NAMES, NAMES, *mutate(*two_points()), LIM)
    assert e.code == codes.INVALID_GOAL and words in e.reason, e.reason


def test_empty_velocities_and_accelerations_mean_rest_at_every_knot():
    t, p, _, _ = two_points()
    traj = check_trajectory(NAMES, NAMES, t, p, [], [], LIM)
    assert np.all(traj.velocities == 0.0)


def test_point_cap():
    K = codes.MAX_POINTS + 1
    e = refused(NAMES, NAMES, np.arange(K) * 1e-3, np.tile(Q0, (K, 1)), None, None, LIM)
    assert str(codes.MAX_POINTS) in e.reason


def test_torque_limit_with_the_controllers_model():
    model, data = build_model(None, TABLE)
    dyn = model_dynamics(model, data, Friction.from_table(TABLE))
    # joint 2 at full acceleration within v/a limits: the model needs more than 186 N m?
    p = plan(MotionRequest(start_joints=Q0, goal_joints=Q0 + 0.3, kind="min_energy", sample_period=0.001), TABLE)
    check_trajectory(NAMES, NAMES, p.time, p.q, p.qd, p.qdd, LIM, dyn)  # a planned move is fine
    low = LIM._replace(tau_max=TABLE.tau_max * 0.05)
    e = refused(NAMES, NAMES, p.time, p.q, p.qd, p.qdd, low, dyn)
    assert "torque of" in e.reason and "controller's model" in e.reason


def test_result_codes_match_the_action():
    from minjerk_interfaces.action import ExecuteTrajectory

    R = ExecuteTrajectory.Result
    for name in ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP", "PATH_TOLERANCE_VIOLATED",
                 "GOAL_TOLERANCE_VIOLATED", "PREEMPTED", "CANCELED", "ABORTED_STATE_TIMEOUT",
                 "ABORTED_STATE_JUMP", "ABORTED_BAD_STATE", "ABORTED_LOST_ARM"):
        assert getattr(codes, name) == getattr(R, name), name


# ------------------------------------------------------------------ the stop
@pytest.mark.parametrize("seed", range(30))
def test_stop_peaks_are_exact_and_T_is_the_shortest_within_limits(seed):
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(-1, 1, 6) * TABLE.v_max * rng.uniform(0.05, 0.95)
    a0 = rng.uniform(-1, 1, 6) * TABLE.a_max * rng.uniform(0.0, 0.9)
    stop = plan_stop(Q0, v0, a0, TABLE.v_max, TABLE.a_max)
    t = np.linspace(0.0, stop.T, 20001)
    s = [stop.sample(x) for x in t[::50]]
    dense_v, dense_a, _ = peaks(v0, a0, np.array([[stop.T]]))
    qd = np.array([x.qd for x in s])
    qdd = np.array([x.qdd for x in s])
    # the closed-form peaks bound the sampled curve and are reached
    assert np.all(np.abs(qd).max(0) <= dense_v[0] + 1e-9) and np.all(np.abs(qdd).max(0) <= dense_a[0] + 1e-9)
    if stop.within_limits:
        assert np.all(dense_v[0] <= TABLE.v_max * (1 + 1e-9)) and np.all(dense_a[0] <= TABLE.a_max * (1 + 1e-9))
        # shortest: a slightly shorter stop breaks a limit
        v2, a2, _ = peaks(v0, a0, np.array([[stop.T * (1 - 1e-6)]]))
        assert np.any(v2[0] > TABLE.v_max) or np.any(a2[0] > TABLE.a_max)
    np.testing.assert_allclose(stop.sample(0.0).qdd, a0)  # continuous acceleration
    np.testing.assert_allclose(stop.sample(stop.T).qd, 0.0, atol=1e-12)


def test_stop_from_rest_is_immediate():
    stop = plan_stop(Q0, np.zeros(6), np.zeros(6), TABLE.v_max, TABLE.a_max)
    assert stop.T == 0.0 and np.array_equal(stop.sample(0.1).q, Q0)



def test_knots_microseconds_apart_with_nanosecond_times_overshoot_between_them():
    """A message carries times in ns. Two knots a few us apart whose states were computed at
    the unrounded times no longer agree with each other: the interpolant between them
    swings far past the limit (the check sees it and refuses)."""
    h = 7e-6
    t = np.array([0.0, 0.05, 0.05 + h])
    a_max = TABLE.a_max[0]
    v = np.array([0.0, a_max * 0.05, a_max * (0.05 + h)])  # constant acceleration a_max on joint 1
    pos = np.tile(Q0, (3, 1))
    pos[:, 0] += 0.5 * a_max * t**2
    vel = np.zeros((3, 6))
    vel[:, 0] = v
    acc = np.zeros((3, 6))
    acc[:, 0] = a_max
    check_trajectory(NAMES, NAMES, t, pos, vel, acc, LIM)  # consistent: fine
    t_ns = t + np.array([0.0, 0.0, 0.5e-9])  # half a ns off: what rounding to ns can do
    e = refused(NAMES, NAMES, t_ns, pos, vel, acc, LIM)
    assert "acceleration of joint_1" in e.reason
