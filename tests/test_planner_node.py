"""The planner node in its own process, called across processes."""
import math

import numpy as np
import pytest
from conftest import CONFIG, spin_until

PAPER = dict(n=[0.0, 0.0, -1.0], o=[-1.0, 0.0, 0.0], a=[0.0, 1.0, 0.0])
START_P, GOAL_P = [0.0, 0.4, 0.2], [0.4, 0.4, -0.2]
KINDS = ["minmax_jerk", "min_energy", "cartesian_triangular", "cartesian_constant_velocity"]


@pytest.fixture
def planner(launch):
    return launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")


@pytest.fixture
def start_joints():
    from minjerk_planner import kinematics
    from puma_description import load_table

    table = load_table()
    T = kinematics.pose_from_pnoa(START_P, PAPER["n"], PAPER["o"], PAPER["a"])
    # the one right-arm configuration whose whole Section 6 line is within limits
    q, _ = kinematics.ikine(T, table, configuration="right up flip")
    return q


def _client(node):
    from minjerk_interfaces.srv import PlanMotion

    cli = node.create_client(PlanMotion, "/minjerk_planner/plan_motion")
    assert spin_until(node, cli.service_is_ready, timeout=20), "planner service never appeared"
    return cli


def _call(node, cli, **fields):
    from minjerk_interfaces.srv import PlanMotion

    req = PlanMotion.Request()
    for k, v in fields.items():
        setattr(req, k, v)
    # A response can be lost while the server has not yet matched our reader
    # (DDS discovery race): planning is idempotent, so ask again.
    for _ in range(3):
        fut = cli.call_async(req)
        if spin_until(node, fut.done, timeout=7):
            return fut.result()
        cli.remove_pending_request(fut)
    raise AssertionError("no response to three requests")


def _paper_goal(**extra):
    return dict(goal_p=GOAL_P, goal_n=PAPER["n"], goal_o=PAPER["o"], goal_a=PAPER["a"], **extra)


@pytest.mark.parametrize("kind", KINDS)
def test_plan_paper_move_across_processes(planner, rclpy_node, start_joints, kind):
    from minjerk_planner import kinematics
    from puma_description import load_table

    cli = _client(rclpy_node)
    resp = _call(rclpy_node, cli, start_joints=start_joints.tolist(), kind=kind, duration=1.8,
                 sample_period=0.01, **_paper_goal())
    assert resp.success, resp.message
    traj = resp.trajectory
    assert list(traj.joint_names) == [f"joint_{i}" for i in range(1, 7)]
    assert len(traj.points) == 181
    assert resp.duration == pytest.approx(1.8)
    assert 0 < resp.t_min <= 1.8 and len(resp.t_min_per_joint) == 6
    first, last = traj.points[0], traj.points[-1]
    np.testing.assert_allclose(first.positions, start_joints, atol=1e-9)
    t_end = last.time_from_start.sec + last.time_from_start.nanosec * 1e-9
    assert t_end == pytest.approx(1.8, abs=1e-9)
    Tf = kinematics.fkine(np.array(last.positions), load_table())
    np.testing.assert_allclose(Tf[:3, 3], GOAL_P, atol=1e-9)
    np.testing.assert_allclose(Tf[:3, :3], np.column_stack([PAPER["n"], PAPER["o"], PAPER["a"]]), atol=1e-9)
    q = np.array([p.positions for p in traj.points])
    qd = np.array([p.velocities for p in traj.points])
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(qd))
    assert np.abs(qd).max(0) == pytest.approx(np.array(resp.peak_velocity), rel=0.05, abs=1e-6)


def test_execute_publishes_trajectory(planner, rclpy_node, start_joints):
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory

    got, kinds = [], []
    rclpy_node.create_subscription(JointTrajectory, "/minjerk_planner/joint_trajectory", got.append, 10)
    rclpy_node.create_subscription(String, "/minjerk_planner/trajectory_kind", kinds.append, 10)
    cli = _client(rclpy_node)
    fields = dict(start_joints=start_joints.tolist(), kind="min_energy", execute=True, **_paper_goal())
    resp = _call(rclpy_node, cli, **fields)
    # Until the planner has discovered our subscription it refuses to publish into the void.
    while not resp.success and "nothing subscribes" in resp.message:
        assert not got
        spin_until(rclpy_node, lambda: False, timeout=0.2)
        resp = _call(rclpy_node, cli, **fields)
    assert resp.success, resp.message
    assert spin_until(rclpy_node, lambda: got and kinds, timeout=10), "trajectory not received"
    assert kinds[-1].data == "min_energy"
    assert len(got[-1].points) == len(resp.trajectory.points)
    np.testing.assert_allclose(got[-1].points[-1].positions, resp.trajectory.points[-1].positions)


def test_start_from_joint_states(planner, rclpy_node, start_joints):
    from sensor_msgs.msg import JointState

    cli = _client(rclpy_node)
    resp = _call(rclpy_node, cli, **_paper_goal())
    assert not resp.success and "joint_states" in resp.message
    pub = rclpy_node.create_publisher(JointState, "/joint_states", 10)
    msg = JointState(name=[f"joint_{i}" for i in range(1, 7)], position=start_joints.tolist())

    def published_and_planned():
        pub.publish(msg)
        r = _call(rclpy_node, cli, **_paper_goal())
        return r.success and np.allclose(r.trajectory.points[0].positions, start_joints)

    assert spin_until(rclpy_node, published_and_planned, timeout=15)


BAD = [
    (dict(goal_p=[0.4, math.nan, -0.2]), "non-finite"),
    (dict(goal_p=[0.4, 0.4]), "3 values"),
    (dict(goal_n=[0.0, 0.0, -1.0], goal_o=[-1.0, 0.1, 0.0]), "orthonormal"),
    (dict(goal_p=[2.0, 0.4, 0.2]), "reach"),
    (dict(kind="fastest"), "unknown kind"),
    (dict(duration=0.01), "T_min"),
    (dict(sample_period=-0.01), "sample period"),
    (dict(duration=math.inf), "duration"),
    (dict(goal_a=[]), "missing"),
    (dict(configuration="sideways"), "configuration"),
]


def test_bad_requests_then_good(planner, rclpy_node, start_joints):
    cli = _client(rclpy_node)
    base = dict(start_joints=start_joints.tolist(), **_paper_goal())
    for fields, needle in BAD * 3:
        resp = _call(rclpy_node, cli, **{**base, **fields})
        assert not resp.success, fields
        assert needle.lower() in resp.message.lower(), (fields, resp.message)
    bad_goal = dict(start_joints=start_joints.tolist(), goal_joints=[0.0, 0.0, 0.0, 0.0, 2.0, 0.0])
    resp = _call(rclpy_node, cli, **bad_goal)
    assert not resp.success and "joint 5" in resp.message and "limit" in resp.message
    resp = _call(rclpy_node, cli, **base)
    assert resp.success, resp.message
    assert planner.alive()
