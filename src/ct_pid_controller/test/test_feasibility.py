"""Goal checks and the smooth stop: refusals with their reasons, limits between knots."""

import numpy as np
import pytest

from ct_pid_controller import feasibility as codes
from ct_pid_controller.feasibility import GoalRefused, Limits, check_trajectory, model_dynamics
from ct_pid_controller.law import Friction
from ct_pid_controller.model import build_model
from ct_pid_controller.stopping import plan_stop
from minjerk_planner import boundary
from minjerk_planner.planning import MotionRequest, plan
from puma_description.robot import load_robot

ROBOT = load_robot("puma560")
NAMES = list(ROBOT.joint_names)
LIM = Limits.from_robot(ROBOT)
LIM_VA = LIM._replace(j_max=None)  # for the tests of v/a/position checks (a jerk violation would come first)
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
    p = plan(MotionRequest(start_joints=Q0, goal_joints=Q0 + 0.4, kind="minmax_jerk", sample_period=0.001), ROBOT)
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
    e = refused(NAMES, NAMES, t, p, v, a, LIM_VA)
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
    e = refused(NAMES, NAMES, t, p, v, a, LIM_VA)
    assert e.code == codes.INVALID_GOAL and "acceleration of joint_1" in e.reason
    # both knots inside the range, the curve between them outside it
    t, p, v, a = two_points(dq=0.0, T=0.5)
    p[:, 1] = ROBOT.q_max[1] - 0.001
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


def test_two_points_without_velocities_fit_the_rest_to_rest_quintic():
    t, p, _, _ = two_points()
    traj = check_trajectory(NAMES, NAMES, t, p, [], [], LIM)
    assert np.all(traj.velocities == 0.0)


def test_point_cap():
    K = codes.MAX_POINTS + 1
    e = refused(NAMES, NAMES, np.arange(K) * 1e-3, np.tile(Q0, (K, 1)), None, None, LIM)
    assert str(codes.MAX_POINTS) in e.reason


def test_torque_limit_with_the_controllers_model():
    model, data = build_model(ROBOT)
    dyn = model_dynamics(model, data, Friction.from_robot(ROBOT))
    # joint 2 at full acceleration within v/a limits: the model needs more than 186 N m?
    p = plan(MotionRequest(start_joints=Q0, goal_joints=Q0 + 0.3, kind="min_energy", sample_period=0.001), ROBOT)
    check_trajectory(NAMES, NAMES, p.time, p.q, p.qd, p.qdd, LIM, dyn)  # a planned move is fine
    low = LIM._replace(tau_max=ROBOT.tau_max * 0.05)
    e = refused(NAMES, NAMES, p.time, p.q, p.qd, p.qdd, low, dyn)
    assert "torque of" in e.reason and "controller's model" in e.reason


@pytest.mark.parametrize("m", [1, 127, 128, 129, 1000])
def test_model_dynamics_is_rnea_per_point_plus_friction(m):
    """The batched rnea gives the bits of one pin.rnea call per point (then the friction law)."""
    import pinocchio as pin

    from puma_description import friction_torque

    model, data = build_model(ROBOT)
    fr = Friction.from_robot(ROBOT)
    rng = np.random.default_rng(m)
    Q, QD, QDD = rng.uniform(-2, 2, (m, 6)), rng.normal(size=(m, 6)), rng.normal(scale=5, size=(m, 6))
    want = np.array([pin.rnea(model, data, Q[i], QD[i], QDD[i]) for i in range(m)])
    assert model_dynamics(model, data)(Q, QD, QDD).tobytes() == want.tobytes()
    want += friction_torque(QD, fr.viscous, fr.coulomb_pos, fr.coulomb_neg, fr.velocity_epsilon)
    assert model_dynamics(model, data, fr)(Q, QD, QDD).tobytes() == want.tobytes()


def test_result_codes_match_the_action():
    from minjerk_interfaces.action import ExecuteTrajectory

    R = ExecuteTrajectory.Result
    for name in ("SUCCESSFUL", "INVALID_GOAL", "INVALID_JOINTS", "OLD_HEADER_TIMESTAMP", "PATH_TOLERANCE_VIOLATED",
                 "GOAL_TOLERANCE_VIOLATED", "PREEMPTED", "CANCELED", "ABORTED_STATE_TIMEOUT",
                 "ABORTED_STATE_JUMP", "ABORTED_BAD_STATE", "ABORTED_LOST_ARM"):
        assert getattr(codes, name) == getattr(R, name), name


# ------------------------------------------------------------------ the stop
@pytest.mark.parametrize("seed", range(30))
def test_stop_is_boundary_stop_within_v_a_j_with_continuous_acceleration(seed):
    rng = np.random.default_rng(seed)
    v0 = rng.uniform(-1, 1, 6) * ROBOT.v_max * rng.uniform(0.05, 0.95)
    a0 = rng.uniform(-1, 1, 6) * ROBOT.a_max * rng.uniform(0.0, 0.9)
    stop = plan_stop(Q0, v0, a0, ROBOT.v_max, ROBOT.a_max, ROBOT.j_max)
    ref = boundary.stop(boundary.State(Q0, v0, a0), boundary.Limits(ROBOT.v_max, ROBOT.a_max, ROBOT.j_max))
    assert stop.within_limits and stop.T == ref.duration
    t = np.union1d(np.linspace(0.0, stop.T, 20001), stop.trajectory.knots)
    d = stop.sample(t)
    jerk = stop.trajectory.derivatives(t, 3)[3]
    for x, lim in ((d.qd, ROBOT.v_max), (d.qdd, ROBOT.a_max), (jerk, ROBOT.j_max)):
        assert np.all(np.abs(x) <= lim * (1 + 1e-9))
    # the per-tick (scalar) evaluation is the planner's exact one
    for x in np.r_[t[::997], stop.trajectory.knots]:
        one, ref_one = stop.sample(float(x)), ref.derivatives([x], 2)[:, 0]
        for got, want in zip(one, ref_one):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(stop.sample(0.0).qdd, a0)  # continuous acceleration
    np.testing.assert_allclose(stop.sample(0.0).qd, v0)
    assert np.all(stop.sample(stop.T).qd == 0.0) and np.all(stop.sample(stop.T + 1).qdd == 0.0)


def test_stop_beyond_the_limits_still_brakes_with_widened_limits_only_where_forced():
    v0 = ROBOT.v_max * np.r_[1.01, 0.5, 0, 0, 0, 0]  # accepted within limit_slack
    a0 = ROBOT.a_max * np.r_[0.0, 1.005, 0, 0, 0, 0]
    stop = plan_stop(Q0, v0, a0, ROBOT.v_max, ROBOT.a_max, ROBOT.j_max)
    assert not stop.within_limits and stop.T > 0
    d = stop.sample(np.linspace(0, stop.T, 5001))
    assert np.abs(d.qd[:, 0]).max() <= 1.01 * ROBOT.v_max[0] * (1 + 1e-9)
    assert np.abs(d.qdd[:, 0]).max() <= ROBOT.a_max[0] * (1 + 1e-9)  # joint 1 brakes within a_max
    np.testing.assert_allclose(stop.sample(stop.T).qd, 0.0)


def test_stop_from_rest_is_immediate():
    stop = plan_stop(Q0, np.zeros(6), np.zeros(6), ROBOT.v_max, ROBOT.a_max, ROBOT.j_max)
    assert stop.T == 0.0 and np.array_equal(stop.sample(0.1).q, Q0)


def test_knots_microseconds_apart_with_nanosecond_times_overshoot_between_them():
    """A message carries times in ns. Two knots a few us apart whose states were computed at
    the unrounded times no longer agree with each other: the interpolant between them
    swings far past the limit (the check sees it and refuses)."""
    h = 7e-6
    t = np.array([0.0, 0.05, 0.05 + h])
    a_max = ROBOT.a_max[0]
    v = np.array([0.0, a_max * 0.05, a_max * (0.05 + h)])  # constant acceleration a_max on joint 1
    pos = np.tile(Q0, (3, 1))
    pos[:, 0] += 0.5 * a_max * t**2
    vel = np.zeros((3, 6))
    vel[:, 0] = v
    acc = np.zeros((3, 6))
    acc[:, 0] = a_max
    check_trajectory(NAMES, NAMES, t, pos, vel, acc, LIM)  # consistent: fine
    t_ns = t + np.array([0.0, 0.0, 0.5e-9])  # half a ns off: what rounding to ns can do
    e = refused(NAMES, NAMES, t_ns, pos, vel, acc, LIM_VA)
    assert "acceleration of joint_1" in e.reason


def _message(names, points):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    return JointTrajectory(joint_names=names, points=[
        JointTrajectoryPoint(positions=p, time_from_start=Duration(sec=k)) for k, p in enumerate(points)])


def _check_message(msg):
    from ct_pid_controller.node import trajectory_arrays

    times, pos, vel, acc = trajectory_arrays(msg)
    return check_trajectory(msg.joint_names, NAMES, times, pos, vel, acc, LIM)


@pytest.mark.parametrize("names", [NAMES, []])
def test_an_empty_goal_is_refused_as_having_no_points(names):
    with pytest.raises(GoalRefused) as e:
        _check_message(_message(names, []))
    assert e.value.code == codes.INVALID_GOAL and e.value.reason == "the trajectory has no points"


def test_refusals_quote_a_client_s_strings_and_lists_short():
    huge = "x" * 10**6
    cases = [(_message([huge] + NAMES[1:], [Q0]), "(1000000 characters)"),
             (_message(NAMES + [f"extra_{k}" for k in range(10**5)], [Q0]), "in all"),
             (_message([NAMES[0]] * 10**5, [Q0]), "repeat"),
             # every point a different number of positions: the counts are not listed one by one
             (_message(NAMES, [[0.0] * k for k in range(1, 3000)]), "from 1 to 2999")]
    for msg, words in cases:
        with pytest.raises(GoalRefused) as e:
            _check_message(msg)
        assert words in e.value.reason and len(e.value.reason) < 300, e.value.reason[:300]


def test_a_tolerance_for_a_huge_unknown_joint_is_quoted_short():
    from ct_pid_controller.supervisor import Tolerances, resolve_tolerances

    with pytest.raises(GoalRefused) as e:
        resolve_tolerances(Tolerances(*[np.zeros(6)] * 4, 0.5), NAMES, [("y" * 10**6, 0.1, 0.1)])
    assert e.value.code == codes.INVALID_JOINTS and len(e.value.reason) < 300
