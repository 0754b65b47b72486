"""What the planner returns, the controller accepts with every check on: the Section 5
kinds and a waypoint path, whose knots fall anywhere between the 1 ms samples, through
the controller's own goal check (its quintic interpolation and its limits, jerk
included, on its fine resampling). Both packages' cores, no ROS.

The failure this guards against: a knot inserted a few microseconds from a sample made
the controller's interpolant read the round-off of two positions as a jerk of thousands
of rad/s^3, and the goal was refused."""
import numpy as np
import pytest

from ct_pid_controller.feasibility import Limits, check_trajectory, resample_times
from minjerk_planner import kinematics as kin, planning
from puma_description import load_table

TABLE = load_table()
PAPER_GOAL = ((0.4, 0.4, -0.2), (0, 0, -1), (-1, 0, 0), (0, 1, 0))
NAMES = list(TABLE.joint_names)


def start():
    T0 = kin.pose_from_pnoa((0.0, 0.4, 0.2), (0, 0, -1), (-1, 0, 0), (0, 1, 0))
    return kin.ikine(T0, TABLE, "right up flip")[0]


def accepted(p):
    traj = check_trajectory(NAMES, NAMES, p.time, p.q, p.qd, p.qdd, limits=Limits.from_table(TABLE))
    seg, tau = resample_times(traj.times)
    jerk = traj.derivatives_at(seg, tau)[3]
    return np.abs(jerk).max(axis=0) / TABLE.j_max


@pytest.mark.parametrize("kind", planning.SECTION5_KINDS)
@pytest.mark.parametrize("duration", [0.0, 1.2, 1.8])
def test_section5_plans_pass_the_controllers_checks(kind, duration):
    req = planning.MotionRequest(start_joints=start(), goal_pose=PAPER_GOAL, kind=kind, sample_period=0.001,
                                 duration=duration)
    p = planning.plan(req, TABLE)
    ratio = accepted(p)  # raises GoalRefused on a violation
    # the interpolant's jerk is the plan's (within the interpolation's own error), not round-off
    assert np.all(ratio <= np.asarray(p.peak_jerk) / TABLE.j_max * 1.01 + 1e-9), (ratio, p.peak_jerk)


def test_a_waypoint_path_passes_the_controllers_checks():
    rng = np.random.default_rng(3)
    P = np.cumsum(np.vstack([np.zeros(6), rng.uniform(-0.08, 0.08, (19, 6))]), axis=0)
    p = planning.plan_waypoints(P, TABLE, "min_energy", sample_period=0.001)
    ratio = accepted(p)
    assert np.all(ratio <= np.asarray(p.peak_jerk) / TABLE.j_max * 1.01 + 1e-9), (ratio, p.peak_jerk)


@pytest.fixture(scope="module", params=["ur5", "panda"])
def robot(request):
    from puma_description.robot import load_robot

    return load_robot(request.param)


@pytest.mark.parametrize("kind", planning.KINDS)
def test_every_kind_on_another_arm_passes_the_controllers_checks(robot, kind):
    """ur5 and panda: every kind's plan of the demo move, at its T_min (the hardest case) and at
    the demo's duration, through the controller's checks on the robot's own limits (the
    constant-velocity line with position checks only, as reproduce runs it: its velocity steps
    are acceleration impulses by design)."""
    from minjerk_planner.ik import demo_move

    d = demo_move(robot)
    names = list(robot.joint_names)
    limits = Limits.from_robot(robot)
    if kind == "cartesian_constant_velocity":
        big = np.full(robot.n, np.inf)
        limits = Limits(robot.q_min, robot.q_max, big, big, robot.tau_max, None)
    for duration in (0.0, d.duration):
        req = planning.MotionRequest(start_joints=d.start_joints, goal_pose=d.goal_pose, kind=kind,
                                     sample_period=0.001, duration=duration)
        p = planning.plan(req, robot)
        traj = check_trajectory(names, names, p.time, p.q, p.qd, p.qdd, limits=limits)  # raises GoalRefused
        if kind == "cartesian_constant_velocity":
            continue
        seg, tau = resample_times(traj.times)
        jerk = np.abs(traj.derivatives_at(seg, tau)[3]).max(axis=0)
        assert np.all(jerk <= robot.j_max * (1 + 1e-6)), (duration, jerk / robot.j_max)
        if duration:  # on the 1 ms grid (every break a sample): the interpolant's jerk is the plan's
            peak = np.asarray(p.peak_jerk)
            moving = peak > 1e-3 * robot.j_max
            assert np.all(jerk[moving] <= peak[moving] * 1.01 + 1e-5 * robot.j_max[moving]), (jerk, peak)
            # a joint the line barely moves (ur5's wrist 2) has samples at round-off level, whose
            # quintic interpolation reads ~1e-4 of j_max: still far below its limit
            assert np.all(jerk[~moving] <= 1e-3 * robot.j_max[~moving]), (jerk, peak)
