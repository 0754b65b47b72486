"""The planner node in its own process, called across processes.

The execute tests run against ``StandInController``, a small real rclpy
ExecuteTrajectory server written here that follows protocol 1 of CONTRACTS.md
(accept every goal; a start away from its state ends at once with INVALID_GOAL and
the reason; otherwise one feedback at once, then the result). It stands in for
ct_pid_controller's action server until that lands; after the merge these tests
should also run against the real controller (test_execute_* in tests/test_clients_action.py).
"""
import math
import time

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


# --------------------------------------------------------------------------- execute via the action
class StandInController:
    """A stand-in for ct_pid_controller's ExecuteTrajectory server (protocol 1), not the controller."""

    def __init__(self, context, current, tolerance=1e-3):
        import rclpy
        from rclpy.action import ActionServer

        from minjerk_common.names import EXECUTE_TRAJECTORY
        from minjerk_interfaces.action import ExecuteTrajectory

        self.current, self.tolerance = np.asarray(current, float), tolerance
        self.goals = []  # (goal id hex, goal)
        self.node = rclpy.create_node("stand_in_ct_pid_controller", context=context)
        self.server = ActionServer(self.node, ExecuteTrajectory, EXECUTE_TRAJECTORY, self._execute)
        self.Action = ExecuteTrajectory

    def _execute(self, handle):
        from minjerk_interfaces.msg import MotionSummary

        R = self.Action.Result
        goal = handle.request
        gid = bytes(handle.goal_id.uuid).hex()
        self.goals.append((gid, goal))
        pts = goal.trajectory.points
        away = np.abs(np.array(pts[0].positions) - self.current).max() if pts else np.inf
        if not away <= self.tolerance:
            handle.abort()
            return R(error_code=R.INVALID_GOAL,
                     error_string=f"the trajectory starts {away:.3f} rad away from the current state")
        handle.publish_feedback(self.Action.Feedback(joint_names=list(goal.trajectory.joint_names),
                                                     trajectory_time=0.0))
        handle.succeed()
        return R(error_code=R.SUCCESSFUL, summary=MotionSummary(goal_id=gid, kind=goal.kind, outcome="succeeded"))

    def close(self):
        self.server.destroy()
        self.node.destroy_node()


def _execute_once(node, cli, others=(), timeout=20.0, **fields):
    """One execute request (after an idempotent probe proved the response path): never resent."""
    import rclpy

    from minjerk_interfaces.srv import PlanMotion

    from minjerk_bringup import actions

    ex = rclpy.executors.SingleThreadedExecutor(context=node.context)  # one executor: it owns the server's tasks
    for n in (node, *others):
        ex.add_node(n)
    spin = lambda t: ex.spin_once(timeout_sec=t)  # noqa: E731
    try:
        actions.await_service(spin, cli, 20, probe=actions.plan_probe())
        req = PlanMotion.Request()
        for k, v in fields.items():
            setattr(req, k, v)
        return actions.call_once(spin, cli, req, timeout)
    finally:
        ex.shutdown(timeout_sec=0)


@pytest.fixture
def stand_in(rclpy_node, start_joints):
    s = StandInController(rclpy_node.context, start_joints)
    yield s
    s.close()


def test_execute_accepted_answers_with_the_goal_id(planner, rclpy_node, stand_in, start_joints):
    from minjerk_planner.node import error_code_name  # noqa: F401 (the node's names for codes)

    cli = _client(rclpy_node)
    resp = _execute_once(rclpy_node, cli, [stand_in.node], start_joints=start_joints.tolist(), kind="min_energy",
                         execute=True, **_paper_goal())
    assert resp.success, resp.message
    assert len(stand_in.goals) == 1, "the goal was sent once"
    gid, goal = stand_in.goals[0]
    assert resp.goal_id == gid and len(gid) == 32
    assert goal.kind == "min_energy"
    assert goal.trajectory.header.stamp.sec == 0 and goal.trajectory.header.stamp.nanosec == 0
    np.testing.assert_array_equal([p.positions for p in goal.trajectory.points],
                                  [p.positions for p in resp.trajectory.points])


def test_execute_refused_answers_false_with_the_controllers_reason(planner, rclpy_node, stand_in, start_joints):
    cli = _client(rclpy_node)
    away = (start_joints + np.array([0.5, 0, 0, 0, 0, 0])).tolist()
    resp = _execute_once(rclpy_node, cli, [stand_in.node], start_joints=away, kind="minmax_jerk", execute=True,
                         goal_joints=start_joints.tolist())
    assert not resp.success
    assert "INVALID_GOAL" in resp.message and "0.500 rad away from the current state" in resp.message, resp.message
    assert len(stand_in.goals) == 1 and resp.goal_id == stand_in.goals[0][0]


def test_execute_with_omitted_trajectory_still_executes_all_of_it(planner, rclpy_node, stand_in, start_joints):
    cli = _client(rclpy_node)
    resp = _execute_once(rclpy_node, cli, [stand_in.node], start_joints=start_joints.tolist(), execute=True,
                         omit_trajectory=True, duration=1.8, **_paper_goal())
    assert resp.success, resp.message
    assert len(resp.trajectory.points) == 0 and resp.duration == pytest.approx(1.8) and len(resp.peak_jerk) == 6
    assert len(stand_in.goals[0][1].trajectory.points) == 181


def test_execute_without_an_action_server_says_so(launch, rclpy_node, start_joints):
    launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml",
           ros_args=["-p", "execute_timeout:=1.0"])
    cli = _client(rclpy_node)
    resp = _execute_once(rclpy_node, cli, start_joints=start_joints.tolist(), execute=True, **_paper_goal())
    assert not resp.success and "no action server /ct_pid_controller/execute_trajectory" in resp.message
    assert resp.goal_id == ""


def test_omit_trajectory(planner, rclpy_node, start_joints):
    cli = _client(rclpy_node)
    full = _call(rclpy_node, cli, start_joints=start_joints.tolist(), **_paper_goal())
    lean = _call(rclpy_node, cli, start_joints=start_joints.tolist(), omit_trajectory=True, **_paper_goal())
    assert full.success and lean.success
    assert len(full.trajectory.points) > 0 and len(lean.trajectory.points) == 0
    assert lean.duration == full.duration and list(lean.peak_jerk) == list(full.peak_jerk)


# --------------------------------------------------------------------------- parameters
def _set(node, **values):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    cli = node.create_client(SetParameters, "/minjerk_planner/set_parameters")
    assert spin_until(node, cli.service_is_ready, timeout=20)
    fut = cli.call_async(SetParameters.Request(
        parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]))
    assert spin_until(node, fut.done, timeout=10)
    return fut.result().results


def _get(node, *names):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    cli = node.create_client(GetParameters, "/minjerk_planner/get_parameters")
    assert spin_until(node, cli.service_is_ready, timeout=20)
    fut = cli.call_async(GetParameters.Request(names=list(names)))
    assert spin_until(node, fut.done, timeout=10)
    return [parameter_value_to_python(v) for v in fut.result().values]


def test_run_time_parameters_take_effect_and_bad_values_are_refused(planner, rclpy_node, start_joints):
    cli = _client(rclpy_node)
    base = dict(start_joints=start_joints.tolist(), goal_joints=(start_joints * 0.9).tolist(), duration=1.8)
    assert _call(rclpy_node, cli, **base).kind == "minmax_jerk"
    for name, value, words in [("default_kind", "bogus", "one of minmax_jerk"),
                               ("sample_period", -0.01, "sample_period"),
                               ("sample_period", 0.0, "sample_period"),
                               ("sample_period", float("nan"), "sample_period"),
                               ("robot", "ur5", "read-only")]:
        (r,) = _set(rclpy_node, **{name: value})
        assert not r.successful and words in r.reason, (name, value, r.reason)
        assert name != "sample_period" or "range" in r.reason or "must be" in r.reason or "finite" in r.reason
    assert _get(rclpy_node, "default_kind", "sample_period") == ["minmax_jerk", 0.01]
    assert all(r.successful for r in _set(rclpy_node, default_kind="min_energy", sample_period=0.05))
    resp = _call(rclpy_node, cli, **base)
    assert resp.success and resp.kind == "min_energy" and len(resp.trajectory.points) == 37
    assert _get(rclpy_node, "default_kind", "sample_period") == ["min_energy", 0.05]


@pytest.mark.parametrize("line, words", [
    ("default_kind: bogus", "default_kind must be one of"),
    ("sample_period: -0.01", "sample_period"),
    ("sample_period: .nan", "sample_period"),
    ("robot: /nonexistent/arm.yaml", "robot file /nonexistent/arm.yaml: no such file"),
    ("robot: no_such_robot", "known robots: panda, puma560, ur5"),
])
def test_bad_start_up_values_end_in_one_fatal_line(launch, tmp_path, line, words):
    params = tmp_path / "planner.yaml"
    key = line.split(":")[0]
    text = "".join(x for x in CONFIG.joinpath("planner.yaml").read_text().splitlines(keepends=True)
                   if x.split(":")[0].strip() != key)  # the line replaces the file's own value
    params.write_text(text + f"    {line}\n")
    p = launch("minjerk_planner", "minjerk_planner", params_file=params)
    p.popen.wait(30)
    out = p.output()
    assert p.popen.returncode not in (0, None), out
    fatal = [line for line in out.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and "cannot start" in fatal[0] and words in fatal[0], out
    assert "Traceback" not in out
