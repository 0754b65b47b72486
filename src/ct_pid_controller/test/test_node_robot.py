"""The node's ``robot`` parameter, on the real executable (a process, as ``ros2 run`` starts it).

A bad robot file is one FATAL line naming the fault; the 3-joint arm of test_robots.py (a
robot file the suite does not ship) starts, says so in its banner, and answers a
/joint_states of its three joints with one /effort_command for them (the gravity torque
of its model at rest). Run with the project env (scripts/env.sh: loopback discovery), in
a private network namespace like every ROS test."""
import os
import pathlib
import signal
import subprocess
import time
import uuid

import numpy as np
import pytest
from test_robots import TRI_ROBOT, TRI_URDF

ROOT = pathlib.Path(__file__).resolve().parents[3]
CONFIG = ROOT / "config" / "controller.yaml"


def executable():
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        path = pathlib.Path(get_package_prefix("ct_pid_controller")) / "lib" / "ct_pid_controller" / "ct_pid_controller"
    except PackageNotFoundError:
        pytest.skip("ct_pid_controller is not installed (colcon build; source scripts/env.sh)")
    if not path.exists():
        pytest.skip(f"{path} is missing (colcon build)")
    return path


@pytest.fixture
def domain():
    """A ROS domain of this test alone (the lock the integration tests take, tests/conftest.py)."""
    import fcntl

    for d in range(101, 160):
        f = open(f"/tmp/minjerk-ros-domain-{d}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        yield d
        f.close()
        return
    pytest.skip("no free ROS domain")


def start(robot, domain, tmp_path):
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        pytest.skip("run with the project env (source scripts/env.sh): discovery must stay on loopback")
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "RCUTILS_COLORIZED_OUTPUT": "0"}
    log = open(tmp_path / f"controller-{uuid.uuid4().hex[:6]}.log", "w+")
    p = subprocess.Popen([str(executable()), "--ros-args", "--params-file", str(CONFIG), "-p",
                          f"robot:={robot}"], env=env, stdout=log, stderr=subprocess.STDOUT,
                         start_new_session=True)

    def output():
        log.flush()
        log.seek(0)
        return log.read()

    return p, output


def stop(p):
    if p.poll() is None:
        p.send_signal(signal.SIGINT)
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)
    return p.returncode


def test_a_bad_robot_file_is_one_fatal_line_naming_the_fault(domain, tmp_path):
    (tmp_path / "tri.urdf").write_text(TRI_URDF)
    bad = TRI_ROBOT.replace("has_jerk_limits: true, max_jerk: 150.0, ", "")  # j3 without a jerk limit
    assert bad != TRI_ROBOT
    (tmp_path / "bad.yaml").write_text(bad)
    p, output = start(tmp_path / "bad.yaml", domain, tmp_path)
    try:
        p.wait(60)
    finally:
        stop(p)
    out = output()
    assert p.returncode == 2, out
    assert out.count("[FATAL]") == 1 and "Traceback" not in out, out
    fatal = next(line for line in out.splitlines() if "[FATAL]" in line)
    assert "cannot start: parameter robot" in fatal and "bad.yaml" in fatal, fatal
    assert "joint j3 has no jerk limit" in fatal and "max_jerk" in fatal, fatal


def test_a_three_joint_robot_file_runs_the_node(domain, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from ct_pid_controller.model import build_model, gravity
    from puma_description.robot import load_robot

    (tmp_path / "tri.urdf").write_text(TRI_URDF)
    (tmp_path / "tri.yaml").write_text(TRI_ROBOT)
    tri = load_robot(tmp_path / "tri.yaml")
    p, output = start(tmp_path / "tri.yaml", domain, tmp_path)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        deadline = time.monotonic() + 60
        while "ready as commander" not in output() and p.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        out = output()
        assert "ready as commander" in out, out
        assert f"robot {tri.describe()}" in out, out
        node = rclpy.create_node("tri_peer", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        got = []
        node.create_subscription(JointState, "/effort_command", got.append, 10)
        pub = node.create_publisher(JointState, "/joint_states", 10)
        q = np.array([0.3, -0.4, 0.8])
        state = JointState(name=list(tri.joint_names), position=q.tolist(), velocity=[0.0] * 3,
                           effort=[0.0] * 3)
        state.header.stamp.sec = 1
        deadline = time.monotonic() + 30
        while not got and time.monotonic() < deadline:  # the sim's lockstep: re-publish until answered
            pub.publish(state)
            ex.spin_once(timeout_sec=0.1)
        assert got, "no /effort_command for the 3-joint state: " + output()
        cmd = got[0]
        assert list(cmd.name) == ["j1", "j2", "j3"] and cmd.header.stamp.sec == 1
        model, data = build_model(tri)
        np.testing.assert_allclose(cmd.effort, gravity(model, data, q), rtol=0, atol=1e-9)  # at rest: g(q)
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
        rc = stop(p)
    out = output()
    assert rc == 0 and "Traceback" not in out and "[FATAL]" not in out, out
