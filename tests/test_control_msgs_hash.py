"""control_msgs as a stock MoveIt expects it: the type hashes of FollowJointTrajectory.

src/control_msgs builds control_msgs' FollowJointTrajectory (and the messages it uses)
from control_msgs 5.8.0's definition (Jazzy), with comments of our own: a client built
against the real package must find the same types on the wire. The expected hashes are
those of control_msgs 5.8.0 as this workspace's rosidl computes them (the action and its
three wire types from the issue; the two messages from a build of the upstream files).

Three ways to see them: the type description rosidl generated (share/control_msgs/...json),
what a real action server announces on the graph (the feedback topic's endpoint hash, the
node's ~/get_type_description service for the send_goal and get_result services), and
scripts/skip_installed.sh, which keeps a control_msgs installed elsewhere the only one.
"""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import threading
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

EXPECTED = {
    "control_msgs/action/FollowJointTrajectory":
        "RIHS01_738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    "control_msgs/action/FollowJointTrajectory_SendGoal":
        "RIHS01_b13789dddc325a7a962825c45e28c77d37237ec129dd0c34dc5994562938c57f",
    "control_msgs/action/FollowJointTrajectory_GetResult":
        "RIHS01_e3ceb38e3e1867c8dc0f46014df26e90eb93422f27e9e97f936e07f94be4bc8b",
    "control_msgs/action/FollowJointTrajectory_FeedbackMessage":
        "RIHS01_80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71",
    # the sub-types, from a build of control_msgs 5.8.0's own .msg/.action files
    "control_msgs/msg/JointTolerance":
        "RIHS01_c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "control_msgs/msg/JointComponentTolerance":
        "RIHS01_739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4",
}


def generated_hashes() -> dict:
    from ament_index_python.packages import get_package_share_directory

    share = pathlib.Path(get_package_share_directory("control_msgs"))
    d = json.loads((share / "action" / "FollowJointTrajectory.json").read_text())
    return {h["type_name"]: h["hash_string"] for h in d["type_hashes"]}


def test_the_generated_type_description_has_control_msgs_hashes():
    got = generated_hashes()
    for name, want in EXPECTED.items():
        assert got.get(name) == want, f"{name}: {got.get(name)} != {want}"
    # the constants and names a JTC client uses
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointComponentTolerance, JointTolerance

    R = FollowJointTrajectory.Result
    assert (R.SUCCESSFUL, R.INVALID_GOAL, R.INVALID_JOINTS, R.OLD_HEADER_TIMESTAMP, R.PATH_TOLERANCE_VIOLATED,
            R.GOAL_TOLERANCE_VIOLATED) == (0, -1, -2, -3, -4, -5)
    assert list(JointTolerance.get_fields_and_field_types()) == ["name", "position", "velocity", "acceleration"]
    assert JointComponentTolerance.ROTATION == 5


def test_an_action_server_announces_those_hashes_on_the_graph():
    import rclpy
    from rclpy.action import ActionServer
    from rclpy.executors import MultiThreadedExecutor
    from type_description_interfaces.srv import GetTypeDescription

    from control_msgs.action import FollowJointTrajectory

    rclpy.init()
    try:
        server = rclpy.create_node("fjt_hash_server")
        probe = rclpy.create_node("fjt_hash_probe")
        ActionServer(server, FollowJointTrajectory, "/fjt_hash/follow_joint_trajectory",
                     execute_callback=lambda gh: FollowJointTrajectory.Result())
        ex = MultiThreadedExecutor()
        ex.add_node(server)
        ex.add_node(probe)
        threading.Thread(target=ex.spin, daemon=True).start()
        topic = "/fjt_hash/follow_joint_trajectory/_action/feedback"
        deadline = time.monotonic() + 20
        infos = []
        while not infos and time.monotonic() < deadline:
            infos = probe.get_publishers_info_by_topic(topic)
            time.sleep(0.05)
        assert [str(i.topic_type_hash) for i in infos] == [
            EXPECTED["control_msgs/action/FollowJointTrajectory_FeedbackMessage"]]
        cli = probe.create_client(GetTypeDescription, "/fjt_hash_server/get_type_description")
        assert cli.wait_for_service(timeout_sec=20)
        for name in ("control_msgs/action/FollowJointTrajectory_SendGoal",
                     "control_msgs/action/FollowJointTrajectory_GetResult"):
            ok = cli.call(GetTypeDescription.Request(type_name=name, type_hash=EXPECTED[name]), timeout_sec=20)
            assert ok.successful, (name, ok.failure_reason)
            # the service compares the hash: another one is not in use
            wrong = cli.call(GetTypeDescription.Request(type_name=name, type_hash="RIHS01_" + "0" * 64),
                             timeout_sec=20)
            assert not wrong.successful and "not currently in use" in wrong.failure_reason
        ex.shutdown()
    finally:
        rclpy.try_shutdown()


def _skip(root, prefixes):
    env = dict(os.environ, AMENT_PREFIX_PATH=":".join(str(p) for p in prefixes))
    return subprocess.run(["bash", str(ROOT / "scripts" / "skip_installed.sh"), str(root)], env=env,
                          capture_output=True, text=True, timeout=60)


@pytest.fixture
def workspace(tmp_path):
    """A workspace with this src/control_msgs, a colcon install of it from an earlier build,
    and a prefix elsewhere (a user's ROS install) that may have control_msgs."""
    root = tmp_path / "ws"
    (root / "src").mkdir(parents=True)
    subprocess.run(["cp", "-r", str(ROOT / "src" / "control_msgs"), str(root / "src")], check=True)
    for d in ("install/control_msgs/share/ament_index/resource_index/packages", "build/control_msgs"):
        (root / d).mkdir(parents=True)
    (root / "install/control_msgs/share/ament_index/resource_index/packages/control_msgs").touch()
    (root / "src" / "control_msgs" / "COLCON_IGNORE").unlink(missing_ok=True)
    ros = tmp_path / "opt_ros_jazzy"
    (ros / "share/ament_index/resource_index/packages").mkdir(parents=True)
    return root, ros


def colcon_names(root):
    r = subprocess.run(["colcon", "list", "--names-only", "--base-paths", str(root / "src")], capture_output=True,
                       text=True, timeout=120, cwd=root)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


def test_a_control_msgs_installed_elsewhere_is_the_only_one(workspace):
    root, ros = workspace
    ours = root / "install" / "control_msgs"
    # none elsewhere (our own earlier build does not count): ours is built
    r = _skip(root, [ours, ros])
    assert r.returncode == 0 and not (root / "src/control_msgs/COLCON_IGNORE").exists() and r.stderr == ""
    assert colcon_names(root) == ["control_msgs"]
    # a ROS install with control_msgs: colcon skips ours and our earlier copy is gone
    (ros / "share/ament_index/resource_index/packages/control_msgs").touch()
    r = _skip(root, [ours, ros])
    assert r.returncode == 0
    assert (root / "src/control_msgs/COLCON_IGNORE").exists()
    assert not ours.exists() and not (root / "build/control_msgs").exists()
    assert f"found in {ros}" in r.stderr
    assert colcon_names(root) == []
    assert _skip(root, [ros]).stderr == ""  # nothing changes the second time
    # the install goes away: ours is built again
    (ros / "share/ament_index/resource_index/packages/control_msgs").unlink()
    r = _skip(root, [ros])
    assert not (root / "src/control_msgs/COLCON_IGNORE").exists() and "builds src/control_msgs" in r.stderr
    assert colcon_names(root) == ["control_msgs"]


def test_a_plain_cmake_build_beside_an_installed_control_msgs_installs_nothing(tmp_path):
    """`colcon build` without scripts/env.sh (a full ROS install's habit): the package's own
    CMake check finds the installed one and installs nothing."""
    ros = tmp_path / "opt_ros_jazzy"
    (ros / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (ros / "share/ament_index/resource_index/packages/control_msgs").touch()
    ours = tmp_path / "install" / "control_msgs"
    env = dict(os.environ, AMENT_PREFIX_PATH=f"{ours}:{ros}")
    build = tmp_path / "build"
    r = subprocess.run(["cmake", "-S", str(ROOT / "src" / "control_msgs"), "-B", str(build),
                        f"-DCMAKE_INSTALL_PREFIX={ours}"], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"control_msgs is installed in {ros}: that one is used, nothing is built here" in r.stdout
    r = subprocess.run(["cmake", "--install", str(build)], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert not ours.exists() or not any(p.is_file() for p in ours.rglob("*"))


def test_this_workspace_builds_its_own_where_none_is_installed():
    from ament_index_python.packages import get_package_prefix

    prefix = pathlib.Path(get_package_prefix("control_msgs")).resolve()
    outside = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(":")
               if p and (pathlib.Path(p) / "share/ament_index/resource_index/packages/control_msgs").exists()
               and not pathlib.Path(p).resolve().is_relative_to(ROOT / "install")]
    if outside:  # a user's ROS install: theirs is the one found, ours is skipped
        assert prefix == pathlib.Path(outside[0]).resolve()
        assert (ROOT / "src/control_msgs/COLCON_IGNORE").exists()
    else:
        assert prefix == (ROOT / "install" / "control_msgs").resolve()
