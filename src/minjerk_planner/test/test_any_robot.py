"""The planner on robots other than the PUMA: ur5 (6 joints), panda (7, redundant) and a
3-joint arm written by the test (nothing tied to the shipped robots)."""
import numpy as np
import pytest

from puma_description.chain import pose_error
from puma_description.robot import load_robot
from puma_description.sample_arm import write_sample_arm

from minjerk_planner import continuation, ik
from minjerk_planner.kinematics import IKError, pose_to_pnoa
from minjerk_planner.path import CartesianPath
from minjerk_planner.planning import KINDS, MotionRequest, PlanningError, plan
from minjerk_planner.profiles import JOINT_KINDS

ROBOTS = ("ur5", "panda")


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


def demo(robot):
    d = robot.demo
    g = d["goal_pose"]
    return np.array(d["start_joints"], float), (g["p"], g["n"], g["o"], g["a"]), float(d["duration"])


def _random_case(r, rng):
    lo, hi = np.maximum(r.q_min, -np.pi) + 0.1, np.minimum(r.q_max, np.pi) - 0.1
    q_goal = rng.uniform(lo, hi)
    q_start = np.clip(q_goal + rng.uniform(-0.3, 0.3, r.n), r.q_min, r.q_max)
    return q_start, q_goal


@pytest.mark.parametrize("name", ROBOTS)
def test_ik_round_trip_on_a_thousand_random_reachable_poses(name):
    r = load_robot(name)
    k = r.kinematics
    rng = np.random.default_rng(16)
    continued = fallback = 0
    for i in range(1000):
        q_start, q_goal = _random_case(r, rng)  # noqa: B007
        T = k.fkine(q_goal)
        q, conf, note = continuation.ikine(r, T, q_start)
        e = np.abs(pose_error(T, k.fkine(q)))
        assert e.max() <= 1e-9, (i, e.max())
        assert r.within_limits(q, tol=0.0), i
        if note:
            fallback += 1
            assert conf == "nearest" and "blocked" in note
            continue
        continued += 1
        if i % 25 == 0:  # continuity with the start: the same goal as the whole line's joint image
            path = CartesianPath(k.fkine(q_start), T, q_start, r)
            assert np.abs(path.grid[0, -1] - q).max() < 1e-9
            assert np.abs(path.grid[0, 0] - q_start).max() < 1e-12
            assert np.abs(np.diff(path.grid[0], axis=0)).max() < 0.05
    # most short lines are open; the rest fall back to the solution nearest the start
    assert continued > 900, (continued, fallback)


def test_a_six_joint_arm_on_the_goals_branch_gets_the_goals_joints_back():
    r = load_robot("ur5")
    rng = np.random.default_rng(3)
    same = 0
    for _ in range(100):
        q_goal = rng.uniform(-2.5, 2.5, 6)
        q_start = q_goal + rng.uniform(-0.05, 0.05, 6)
        try:
            q, _, note = continuation.ikine(r, r.kinematics.fkine(q_goal), q_start)
        except IKError:
            continue
        same += not note and np.abs(q - q_goal).max() < 1e-8
    assert same > 90


def test_the_paths_derivatives_agree_with_its_positions(robot):
    q0, pose, _ = demo(robot)
    k = robot.kinematics
    T0 = k.fkine(q0)
    T1 = ik.for_robot(robot).fkine(q0).copy()
    T1[:3, :3] = np.column_stack(pose[1:])
    T1[:3, 3] = pose[0]
    path = CartesianPath(T0, T1, q0, robot)
    s = np.linspace(0.01, 0.99, 197)
    h = 1e-5
    D, Dp, Dm = (path.derivatives(x, 3) for x in (s, s + h, s - h))
    # one C3 curve: each derivative is the derivative of the one below it
    for order, tol in ((0, 1e-8), (1, 1e-6), (2, 1e-3)):
        fd = (Dp[order] - Dm[order]) / (2 * h)
        scale = max(1.0, np.abs(D[order + 1]).max())
        assert np.abs(fd - D[order + 1]).max() < tol * scale, order
    # and it is the resolved-rate solution's: the derivatives from J, J', J'' at its points
    A = path._derivatives_at(D[0], 3)
    # (the interpolant between the continuation's nodes: g' to ~1e-8, g'' ~1e-7, g''' ~1e-5 relative)
    for order, tol in ((1, 1e-7), (2, 1e-5), (3, 1e-3)):
        scale = max(1.0, np.abs(A[order]).max())
        assert np.abs(A[order] - D[order]).max() < tol * scale, order
    # on the line, to round-off; continuous from the start
    assert np.abs(k.fkine(D[0])[:, :3, 3] - path.pose(s)[:, :3, 3]).max() < 1e-10
    assert np.abs(path(0.0) - q0).max() < 1e-12


def test_the_redundancy_resolution_is_a_function_of_the_request():
    r = load_robot("panda")
    q0, pose, _ = demo(r)
    T0 = r.kinematics.fkine(q0)
    T1 = T0.copy()
    T1[:3, 3] = pose[0]
    a = CartesianPath(T0, T1, q0, r)
    b = CartesianPath(T0, T1, q0, r)
    assert np.array_equal(a.grid, b.grid)
    # the null-space motion is the least-norm one: g' is orthogonal to the Jacobian's null space
    s = np.linspace(0, 1, 51)
    g = a.derivatives(s, 1)
    J = r.kinematics.jacobian(g[0])
    for Jk, g1 in zip(J, g[1]):
        null = np.linalg.svd(Jk)[2][-1]
        assert abs(null @ g1) < 1e-7 * max(1.0, np.linalg.norm(g1))


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_plans_the_demo_move_within_the_robots_limits(robot, kind):
    q0, pose, T = demo(robot)
    p = plan(MotionRequest(q0, kind, 0.002, goal_pose=pose, duration=T), robot)
    assert p.joint_names == robot.joint_names
    assert p.q.shape[1] == robot.n
    fk = ik.for_robot(robot).fkine(p.q[-1])
    assert np.abs(fk[:3, 3] - pose[0]).max() < 1e-6
    assert np.all(p.peak_velocity <= robot.v_max * (1 + 1e-6))
    if kind != "cartesian_constant_velocity":
        assert np.all(p.peak_acceleration <= robot.a_max * (1 + 1e-6))
        assert np.all(p.peak_jerk <= robot.j_max * (1 + 1e-6))
    assert np.all(p.q >= robot.q_min - 1e-9) and np.all(p.q <= robot.q_max + 1e-9)


@pytest.mark.parametrize("kind", ("minmax_jerk", "min_energy", "cartesian_triangular"))
def test_dynamic_timing_on_each_robot(robot, kind):
    q0, pose, _ = demo(robot)
    p = plan(MotionRequest(q0, kind, 0.002, goal_pose=pose, timing="dynamic"), robot)
    assert p.peak_effort is not None
    assert np.all(p.peak_effort <= robot.tau_max * (1 + 1e-6))


@pytest.mark.parametrize("kind", ("cartesian_minmax_jerk", "cartesian_min_energy"))
def test_section5_at_its_minimum_time_on_each_robot(robot, kind):
    q0, pose, _ = demo(robot)
    p = plan(MotionRequest(q0, kind, 0.002, goal_pose=pose), robot)
    assert p.duration == pytest.approx(p.t_min)
    assert np.all(p.peak_effort <= robot.tau_max * (1 + 1e-5))


def test_moving_starts_and_vias_on_the_redundant_arm():
    r = load_robot("panda")
    q0, _, _ = demo(r)
    qf = q0 + np.linspace(0.3, -0.3, r.n)
    via = 0.5 * (q0 + qf) + 0.1
    p = plan(MotionRequest(q0, "min_energy", 0.002, goal_joints=qf, start_velocities=np.full(r.n, 0.2),
                           via_joints=via[None]), r)
    assert np.allclose(p.q[-1], qf) and np.allclose(p.qd[0], 0.2)
    p = plan(MotionRequest(q0, "minmax_jerk", 0.002, goal_joints=qf, via_joints=via[None]), r)
    assert np.allclose(p.q[-1], qf) and p.via_times.size == 1


def test_a_line_into_the_joint_limits_is_refused_with_where_and_which_joint():
    r = load_robot("panda")
    q0, _, _ = demo(r)
    T0 = r.kinematics.fkine(q0)
    T1 = T0.copy()
    T1[:3, 3] += [0.0, 0.0, 0.6]  # straight up: joint 4 straightens past its -0.07 rad stop
    with pytest.raises(IKError, match=r"sigma = .* (joint limits: panda_joint\d|singularity|out of reach)"):
        CartesianPath(T0, T1, q0, r)


def test_numeric_ik_refuses_a_puma_configuration_with_the_reason():
    r = load_robot("ur5")
    q0, pose, _ = demo(r)
    with pytest.raises(PlanningError, match="numeric IK.*the known ones are '' and 'nearest'"):
        plan(MotionRequest(q0, "min_energy", 0.01, goal_pose=pose, configuration="right up flip"), r)
    p = plan(MotionRequest(q0, "min_energy", 0.01, goal_pose=pose, configuration="nearest"), r)
    assert p.configuration == ""


@pytest.fixture(scope="module")
def sample_arm(tmp_path_factory):
    return load_robot(write_sample_arm(tmp_path_factory.mktemp("arm")))


def test_a_robot_the_suite_does_not_ship_plans_every_joint_kind(sample_arm):
    r = sample_arm
    assert r.n == 3
    q0, qf = np.zeros(3), np.array([1.0, -0.5, 0.8])
    for kind in JOINT_KINDS:
        for timing in ("kinematic", "dynamic"):
            p = plan(MotionRequest(q0, kind, 0.002, goal_joints=qf, timing=timing), r)
            assert np.allclose(p.q[-1], qf)
            assert np.all(p.peak_jerk <= r.j_max * (1 + 1e-9))


def test_a_pose_goal_for_an_arm_with_fewer_than_six_joints_is_refused(sample_arm):
    with pytest.raises(PlanningError, match="6 coordinates.*3 joints"):
        plan(MotionRequest(np.zeros(3), "min_energy", 0.01, goal_pose=((0.3, 0, 0.5), (1, 0, 0), (0, 1, 0),
                                                                       (0, 0, 1))), sample_arm)
    with pytest.raises(PlanningError, match="6-D line.*3 joints"):
        plan(MotionRequest(np.zeros(3), "cartesian_triangular", 0.01, goal_joints=np.full(3, 0.2)), sample_arm)


def test_pose_to_pnoa_round_trip_is_what_the_demo_uses(robot):
    q0, pose, _ = demo(robot)
    p, n, o, a = pose_to_pnoa(robot.kinematics.fkine(q0))
    assert np.allclose(np.column_stack([n, o, a]), np.column_stack(pose[1:]), atol=1e-8)
