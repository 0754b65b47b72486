"""Other arms end to end: each robot's demo move through the real bringup (three processes),
and through the in-process engine with the same numbers; a robot the suite does not ship."""
import json
import subprocess

import numpy as np
import pytest
from conftest import ROOT

from puma_description.sample_arm import write_sample_arm

KINDS = "min_energy,cartesian_triangular"


def reproduce(out, *args, timeout=400):
    r = subprocess.run([str(ROOT / "minjerk"), "reproduce", "--out", str(out), "--hold", "0.1", *args],
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return r.stdout, json.loads((out / "results.json").read_text())


@pytest.mark.parametrize("robot,joints", [("ur5", 6), ("panda", 7)])
def test_the_demo_move_of_another_arm_succeeds_across_processes_and_in_process_alike(ros_domain, tmp_path, robot,
                                                                                      joints):
    stdout, graph = reproduce(tmp_path / "graph", "--robot", robot, "--kinds", KINDS)
    assert f"robot {robot} ({joints} joints" in stdout
    assert graph["settings"]["robot"]["name"] == robot
    assert len(graph["settings"]["robot"]["joints"]) == joints
    # every node ran the robot it was given
    for node in ("puma_sim", "ct_pid_controller", "minjerk_planner"):
        assert graph["settings"]["parameters"][node]["robot"] == robot, node
    _, inproc = reproduce(tmp_path / "inproc", "--robot", robot, "--kinds", KINDS, "--in-process")
    for kind in KINDS.split(","):
        g, i = graph["kinds"][kind], inproc["kinds"][kind]
        assert g["summary"]["outcome"] == "succeeded" and g["summary"]["error_code"] == 0, kind
        assert len(g["max_abs_error"]) == joints
        # tracked to a fraction of a milliradian on every joint
        assert max(g["max_abs_error"]) < 1e-3, (kind, g["max_abs_error"])
        # The same cores: the same tracking to within the encoder's resolution (the PUMA's runs agree
        # to 1e-9, test_inprocess_vs_graph; on these arms a joint's error, a few 1e-5 rad, can differ by
        # one quantisation step of their assumed gear ratio between the two engines: not yet explained).
        resolution = 2 * np.pi / (1000 * 4 * 100)  # config/sim.yaml: lines, quadrature, default_gear_ratio
        np.testing.assert_allclose(g["max_abs_error"], i["max_abs_error"], rtol=0.0, atol=resolution)
        np.testing.assert_allclose(g["peak_torque"], i["peak_torque"], rtol=0.02, atol=1e-3)  # N m
    from mcap.reader import make_reader
    from mcap_ros2.reader import read_ros2_messages

    with open(tmp_path / "graph" / "recording.mcap", "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert meta["minjerk"]["robot"] == robot and len(meta["minjerk"]["joints"].split(",")) == joints
    for m in read_ros2_messages(str(tmp_path / "graph" / "recording.mcap"), topics=["/joint_states"]):
        assert len(m.ros_msg.position) == joints
        break


def test_a_robot_the_suite_does_not_ship_plans_and_executes_across_processes(ros_domain, tmp_path):
    path = write_sample_arm(tmp_path / "arm")
    text = path.read_text() + ("demo:\n  start_joints: [0.0, 0.3, 0.5]\n  goal_joints: [1.0, -0.2, 0.8]\n"
                               "  duration: 1.5\n")
    path.write_text(text)
    stdout, res = reproduce(tmp_path / "out", "--robot", str(path), "--kinds", "minmax_jerk,min_energy")
    assert "robot sample_arm (3 joints" in stdout
    for kind in ("minmax_jerk", "min_energy"):
        r = res["kinds"][kind]
        assert r["summary"]["outcome"] == "succeeded", r["summary"]
        assert len(r["max_abs_error"]) == 3 and max(r["max_abs_error"]) < 2e-3
    assert res["settings"]["goal_joints"] == [1.0, -0.2, 0.8]


def test_a_bad_robot_file_is_one_line_and_exit_code_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("urdf: missing.urdf\nbase_link: a\ntip_link: b\n")
    for verb in (["plan", "--start-joints", "0", "--goal-joints", "0"], ["reproduce", "--in-process"],
                 ["bringup"]):
        r = subprocess.run([str(ROOT / "minjerk"), *verb, "--robot", str(bad)], capture_output=True, text=True,
                           timeout=60)
        assert r.returncode == 2, (verb, r.stdout, r.stderr)
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        assert len(lines) == 1 and "missing.urdf" in lines[0] and "no such file" in lines[0], (verb, r.stderr)
