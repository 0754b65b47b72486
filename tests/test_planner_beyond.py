"""The planner node beyond the paper's four kinds, through its real services across processes:
the Section 5 kinds and dynamic timing via plan_motion, a moving start and vias, a
20-waypoint path via time_parameterize, and bad inputs refused with reasons."""
import time

import numpy as np
import pytest
from conftest import CONFIG, spin_until

PAPER = dict(goal_p=[0.4, 0.4, -0.2], goal_n=[0.0, 0.0, -1.0], goal_o=[-1.0, 0.0, 0.0], goal_a=[0.0, 1.0, 0.0])
Q_PAPER = [1.955, 1.557, -3.647, 0.685, 0.635, -0.581]
Q0 = [0.0] * 6
QF = [0.5, 0.3, -0.2, 0.1, 0.2, 0.3]
NAMES = [f"joint_{i}" for i in range(1, 7)]


@pytest.fixture(scope="module")
def table():
    from puma_description import load_table

    return load_table()


@pytest.fixture
def planner(launch):
    return launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")


def _client(node, srv_type, name):
    cli = node.create_client(srv_type, name)
    assert spin_until(node, cli.service_is_ready, timeout=20), f"{name} never appeared"
    return cli


def _call(node, cli, req, timeout=60.0):
    # A response can be lost while the server has not yet matched our reader (DDS
    # discovery race): planning is idempotent, so ask again.
    for _ in range(3):
        fut = cli.call_async(req)
        if spin_until(node, fut.done, timeout=timeout):
            return fut.result()
        cli.remove_pending_request(fut)
    raise AssertionError("no response to three requests")


def _request(node, srv_type, name, fields):
    cli = _client(node, srv_type, name)
    req = srv_type.Request()
    for k, v in fields.items():
        setattr(req, k, v)
    return _call(node, cli, req)


def plan_motion(node, **fields):
    from minjerk_interfaces.srv import PlanMotion

    return _request(node, PlanMotion, "/minjerk_planner/plan_motion", fields)


def arrays(traj):
    q = np.array([p.positions for p in traj.points])
    qd = np.array([p.velocities for p in traj.points])
    qdd = np.array([p.accelerations for p in traj.points])
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in traj.points])
    return t, q, qd, qdd


def test_new_kinds_and_timing_via_plan_motion(launch, rclpy_node, table):
    from minjerk_planner import kinematics as kin

    # With the solvers built at start-up (in the background; requests wait for what they need).
    planner = launch("minjerk_planner", "minjerk_planner",
                     ros_args=["--params-file", str(CONFIG / "planner.yaml"), "-p", "prebuild_section5:=true"])

    for kind in ("cartesian_minmax_jerk", "cartesian_min_energy"):
        r = plan_motion(rclpy_node, kind=kind, start_joints=Q_PAPER, sample_period=0.01, **PAPER)
        assert r.success, r.message
        assert r.duration == pytest.approx(r.t_min) and r.binding_limit
        t, q, qd, qdd = arrays(r.trajectory)
        assert t[-1] == pytest.approx(r.duration, abs=1e-9)
        np.testing.assert_allclose(kin.fkine(q[-1], table)[:3, 3], PAPER["goal_p"], atol=1e-9)
        assert np.all(np.abs(qd) <= table.v_max * (1 + 1e-6))
        assert np.all(np.array(r.peak_effort) <= np.array(r.effort_limits) * (1 + 1e-6))
        np.testing.assert_array_equal(r.jerk_limits, table.j_max)
        assert np.all(np.array(r.peak_jerk) <= table.j_max * (1 + 1e-6))
    kinematic = plan_motion(rclpy_node, kind="min_energy", start_joints=Q0, goal_joints=QF, timing="kinematic")
    dynamic = plan_motion(rclpy_node, kind="min_energy", start_joints=Q0, goal_joints=QF, timing="dynamic")
    assert kinematic.success and dynamic.success, (kinematic.message, dynamic.message)
    assert len(kinematic.peak_effort) == 0 and len(dynamic.peak_effort) == 6
    assert dynamic.duration >= kinematic.duration * (1 - 1e-12)
    assert dynamic.binding_limit.startswith("joint_")
    deadline = time.monotonic() + 120
    while "Section 5 solvers built" not in planner.output() and time.monotonic() < deadline:
        time.sleep(0.5)
    assert "Section 5 solvers built" in planner.output(), planner.output()[-2000:]


def test_moving_start_and_vias_via_plan_motion(planner, rclpy_node, table):
    v0 = [0.5, 0.0, 0.0, 0.0, 0.0, -0.3]
    r = plan_motion(rclpy_node, kind="min_energy", start_joints=Q0, goal_joints=QF, start_velocities=v0)
    assert r.success, r.message
    _, _, qd, _ = arrays(r.trajectory)
    np.testing.assert_allclose(qd[0], v0, atol=1e-12)
    vias = [0.2, 0.5, 0.0, 0.0, 0.0, 0.0, 0.4, 0.1, -0.1, 0.0, 0.1, 0.2]
    r = plan_motion(rclpy_node, kind="minmax_jerk", start_joints=Q0, goal_joints=QF, via_joints=vias)
    assert r.success, r.message
    t, q, qd, _ = arrays(r.trajectory)
    assert len(r.via_times) == 2
    k = np.searchsorted(t, np.array(r.via_times) - 1e-9)
    np.testing.assert_allclose(t[k], r.via_times, atol=1e-9)
    np.testing.assert_allclose(q[k], np.reshape(vias, (2, 6)), atol=1e-7)
    assert np.all(np.abs(qd) <= table.v_max * (1 + 1e-9))


@pytest.mark.parametrize("fields,needle", [
    (dict(kind="cartesian_minmax_jerk", start_joints=Q_PAPER, duration=0.5, **PAPER), "below T_min"),
    (dict(kind="min_energy", start_joints=Q0, goal_joints=QF, timing="fastest"), "unknown timing"),
    (dict(kind="min_energy", start_joints=Q0, goal_joints=QF, start_velocities=[9.0, 0, 0, 0, 0, 0]),
     "beyond its limit"),
    (dict(kind="cartesian_constant_velocity", start_joints=Q_PAPER, timing="dynamic", **PAPER), "impulsive"),
    (dict(kind="min_energy", start_joints=Q0, goal_joints=QF, via_joints=[0.1, 0.2, 0.3]), "6 values per via"),
])
def test_bad_requests_refused_with_reasons(planner, rclpy_node, fields, needle):
    r = plan_motion(rclpy_node, **fields)
    assert not r.success
    assert needle in r.message


def waypoint_msg(P, names=NAMES):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=list(names))
    msg.points = [JointTrajectoryPoint(positions=list(map(float, p))) for p in P]
    return msg


def time_parameterize(node, **fields):
    from minjerk_interfaces.srv import TimeParameterize

    return _request(node, TimeParameterize, "/minjerk_planner/time_parameterize", fields)


def test_a_20_waypoint_path_via_time_parameterize(planner, rclpy_node, table):
    rng = np.random.default_rng(3)
    P = np.cumsum(rng.uniform(-0.1, 0.1, (20, 6)), axis=0)
    # Joint order of the request differs from the planner's: it maps by name.
    order = [5, 4, 3, 2, 1, 0]
    r = time_parameterize(rclpy_node, path=waypoint_msg(P[:, order], [NAMES[i] for i in order]),
                          sample_period=0.01)
    assert r.success, r.message
    assert len(r.waypoint_times) == 20 and r.waypoint_times[0] == 0.0
    assert r.waypoint_times[-1] == pytest.approx(r.duration)
    t, q, qd, qdd = arrays(r.trajectory)
    assert list(r.trajectory.joint_names) == NAMES
    k = np.searchsorted(t, np.array(r.waypoint_times) - 1e-9)
    np.testing.assert_allclose(t[k], r.waypoint_times, atol=1e-9)
    np.testing.assert_allclose(q[k], P, atol=1e-7)
    for x, cap, peak in ((qd, table.v_max, r.peak_velocity), (qdd, table.a_max, r.peak_acceleration)):
        assert np.all(np.abs(x) <= cap * (1 + 1e-9))
        assert np.all(np.array(peak) <= cap * (1 + 1e-9))
    assert np.all(np.array(r.peak_jerk) <= table.j_max * (1 + 1e-9))
    # minmax_jerk on the same path: a smaller peak jerk sum is not promised, but it is timed too.
    m = time_parameterize(rclpy_node, path=waypoint_msg(P), kind="minmax_jerk", omit_trajectory=True)
    assert m.success, m.message
    assert len(m.trajectory.points) == 0 and m.duration > 0


@pytest.mark.parametrize("make,needle", [
    (lambda: waypoint_msg(np.zeros((1, 6))), "at least 2"),
    (lambda: waypoint_msg(np.zeros((3, 6)), NAMES[:5]), "joint"),
    (lambda: waypoint_msg(np.zeros((500, 6))), "waypoints"),
    (lambda: waypoint_msg([[0.0] * 6, [0.0, 5.0, 0, 0, 0, 0]]), "outside its limits"),
])
def test_bad_waypoint_paths_refused(planner, rclpy_node, make, needle):
    r = time_parameterize(rclpy_node, path=make())
    assert not r.success
    assert needle in r.message


# ------------------------------------------------------------------ replanning mid-motion


@pytest.fixture
def bringup(launch, rclpy_node):
    """The real sim, controller and planner as processes (ideal plant, as test_controller_beyond)."""
    from test_action import Client

    sim = launch("puma_sim", "puma_sim", ros_args=["--params-file", str(CONFIG / "puma_sim.yaml"),
                                                   "-p", "profile:=ideal"])
    ctl = launch("ct_pid_controller", "ct_pid_controller",
                 ros_args=["--params-file", str(CONFIG / "controller.yaml"),
                           "-p", "armature_compensation:=false", "-p", "friction_compensation:=false",
                           "-p", "state_timeout:=5.0"])
    # A lead long enough for planning from a moving state on a loaded machine (sim time runs
    # faster than real time in lockstep).
    planner = launch("minjerk_planner", "minjerk_planner",
                     ros_args=["--params-file", str(CONFIG / "planner.yaml"), "-p", "replan_lead:=2.0"])
    c = Client(rclpy_node, [sim, ctl, planner], all_states=False)
    c.ready()
    c.reset()
    return c


def test_a_second_execute_mid_motion_is_planned_from_the_desired_state(bringup, rclpy_node):
    from minjerk_common.stamps import to_ns
    from test_action import Q0 as HOME

    c = bringup
    q1, q2 = HOME + 0.5, HOME - 0.1
    # The first from the hold (no start joints: the controller's hold position, at rest).
    # Long in sim time: the lockstep sim runs faster than real time, and the splice must fall inside it.
    r1 = plan_motion(rclpy_node, kind="min_energy", goal_joints=q1.tolist(), duration=12.0, sample_period=0.001,
                     execute=True)
    assert r1.success, r1.message
    assert to_ns(r1.trajectory.header.stamp) == 0  # from rest: sent to start at the first tick after acceptance
    t1, Q1, QD1, QDD1 = arrays(r1.trajectory)
    np.testing.assert_allclose(Q1[0], HOME, atol=1e-6)
    c.wait(lambda: c.errors and c.errors[-1].trajectory_time > 3.0, 60, "the first motion at t = 3 s")
    m = c.errors[-1]
    start1 = to_ns(m.header.stamp) - int(round(m.trajectory_time * 1e9))  # the first goal's t = 0
    assert to_ns(r1.start_stamp) == start1  # the answer names that first tick
    r2 = plan_motion(rclpy_node, kind="min_energy", goal_joints=q2.tolist(), sample_period=0.001, execute=True)
    assert r2.success, r2.message
    ts = to_ns(r2.start_stamp)
    assert ts > start1
    _, Q2, QD2, QDD2 = arrays(r2.trajectory)
    # The splice: the new trajectory starts in the first one's state at ts (a 1 ms knot of both).
    k = (ts - start1) // 1_000_000
    assert 0 < k < len(t1) - 1
    for new, old in ((Q2[0], Q1[k]), (QD2[0], QD1[k]), (QDD2[0], QDD1[k])):
        np.testing.assert_allclose(new, old, rtol=0, atol=1e-9)
    c.wait(lambda: c.errors and to_ns(c.errors[-1].header.stamp) > ts + 100_000_000, 60, "the splice")
    by = {to_ns(e.header.stamp): e for e in c.errors}
    ms = 1_000_000
    for s in (ts - ms, ts, ts + ms):
        assert s in by, "no tracking message at the splice"
    np.testing.assert_allclose(by[ts - ms].desired_position, Q1[k - 1], rtol=0, atol=1e-9)
    np.testing.assert_allclose(by[ts].desired_position, Q2[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(by[ts].desired_velocity, QD2[0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(by[ts + ms].desired_position, Q2[1], rtol=0, atol=1e-9)


def test_call_sends_vias_and_start_velocities_and_reports_them(launch, ros_domain):
    """./minjerk call passes the new request fields through the real service."""
    import json
    import subprocess

    launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")
    base = ["./minjerk", "call", "--kind", "min_energy", "--start-joints", "0.1,0.6,-0.9,0.2,0.5,-0.3",
            "--goal-joints", "0.5,0.4,-0.7,0.3,0.4,-0.2", "--timeout", "30"]
    root = str(CONFIG.parent)
    r = subprocess.run(base + ["--via", "0.3,0.5,-0.8,0.2,0.5,-0.3", "--json"], capture_output=True, text=True,
                       timeout=120, cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr
    d = json.loads(r.stdout)
    assert d["success"] and len(d["via_times"]) == 1 and 0 < d["via_times"][0] < d["duration"]
    assert len(d["jerk_limits"]) == 6
    r = subprocess.run(base + ["--start-velocities", "9,0,0,0,0,0"], capture_output=True, text=True, timeout=120,
                       cwd=root)
    assert r.returncode != 0 and "start velocity of joint 1" in r.stderr, r.stdout + r.stderr
