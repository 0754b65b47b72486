"""``./minjerk plan``: offline planning from the command line, as a user runs it."""
import json
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
MINJERK = ROOT / "minjerk"
KEYS = {"kind", "duration", "t_min", "t_min_per_joint", "velocity_limits", "acceleration_limits",
        "joint_names", "time", "positions", "velocities", "accelerations", "jerks"}
PAPER_GOAL = ["--goal-p", "0.4,0.4,-0.2", "--goal-n", "0,0,-1", "--goal-o", "-1,0,0", "--goal-a", "0,1,0"]


def run(*args):
    return subprocess.run([str(MINJERK), "plan", *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_json_joint_goal(kind):
    r = run("--kind", kind, "--start-joints", "0,0,0,0,0,0", "--goal-joints", "0.5,0.3,-0.2,0.1,0.2,0.3",
            "--dt", "0.001", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert KEYS <= d.keys()
    assert d["kind"] == kind and d["duration"] == pytest.approx(d["t_min"])
    q = np.array(d["positions"])
    assert q.shape == (len(d["time"]), 6)
    np.testing.assert_allclose(q[-1], [0.5, 0.3, -0.2, 0.1, 0.2, 0.3], atol=1e-12)
    qd = np.array(d["velocities"])
    assert np.all(np.abs(qd) <= np.array(d["velocity_limits"]) * (1 + 1e-9))
    assert np.all(np.abs(np.array(d["accelerations"])) <= np.array(d["acceleration_limits"]) * (1 + 1e-9))


def test_json_pose_goal_and_negative_numbers():
    r = run("--start-joints", "1.955,1.557,-3.647,0.685,0.635,-0.581", *PAPER_GOAL,
            "--kind", "cartesian_triangular", "--duration", "1.8", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["duration"] == pytest.approx(1.8) and len(d["jerks"]) == len(d["time"])


def test_csv():
    r = run("--start-joints", "0,0,0,0,0,0", "--goal-joints", "0.5,0,0,0,0,0", "--csv")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0].startswith("time,q_joint_1") and lines[0].count(",") == 24
    assert float(lines[-1].split(",")[1]) == pytest.approx(0.5)


@pytest.mark.parametrize("args,needle", [
    (("--start-joints", "0,0,0", "--goal-joints", "1,0,0,0,0,0"), "6 values"),
    (("--start-joints", "0,0,0,0,0,0", "--goal-joints", "nan,0,0,0,0,0"), "non-finite"),
    (("--start-joints", "0,0,0,0,0,0", "--goal-joints", "1,0,0,0,0,0", "--kind", "warp"), "unknown kind"),
    (("--start-joints", "0,0,0,0,0,0", "--goal-joints", "1,0,0,0,0,0", "--duration", "0.01"), "T_min"),
    (("--start-joints", "0,0,0,0,0,0", "--goal-joints", "1,0,0,0,0,0", "--dt", "-1"), "sample period"),
    (("--start-joints", "0,0,0,0,0,0", "--goal-p", "0.4,0.4,-0.2"), "missing"),
    (("--start-joints", "0,0,0,0,0,0"), "--goal-joints"),
])
def test_bad_input_exits_non_zero_with_message(args, needle):
    r = run(*args)
    assert r.returncode != 0
    assert needle.lower() in r.stderr.lower(), r.stderr
    assert r.stdout == ""


# ------------------------------------------------------------------ beyond the paper's four kinds
PAPER_START = ["--start-joints", "1.955,1.557,-3.647,0.685,0.635,-0.581"]
JOINT_MOVE = ["--start-joints", "0,0,0,0,0,0", "--goal-joints", "0.5,0.3,-0.2,0.1,0.2,0.3"]
NEW_KEYS = {"jerk_limits", "effort_limits", "via_times", "binding_limit", "timing"}


def plan_json(*args):
    r = run(*args, "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert (KEYS | NEW_KEYS) <= d.keys()
    return d


def assert_within_limits(d, rtol=1e-9):
    for key, lim in (("velocities", "velocity_limits"), ("accelerations", "acceleration_limits"),
                     ("jerks", "jerk_limits")):
        assert np.all(np.abs(np.array(d[key])) <= np.array(d[lim]) * (1 + rtol)), key


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_timing_dynamic_reports_efforts(kind):
    k = plan_json("--kind", kind, *JOINT_MOVE, "--timing", "kinematic")
    assert "peak_effort" not in k and k["timing"] == "kinematic" and k["binding_limit"].startswith("joint_")
    d = plan_json("--kind", kind, *JOINT_MOVE, "--timing", "dynamic")
    assert d["timing"] == "dynamic" and d["duration"] >= k["duration"] * (1 - 1e-12)
    assert len(d["peak_effort"]) == 6
    assert np.all(np.array(d["peak_effort"]) <= np.array(d["effort_limits"]) * (1 + 1e-6))
    assert len(d["jerk_limits"]) == 6 and d["via_times"] == []
    assert_within_limits(d)


@pytest.mark.parametrize("kind", ["cartesian_minmax_jerk", "cartesian_min_energy"])
def test_section5_kinds(kind):
    d = plan_json("--kind", kind, *PAPER_START, *PAPER_GOAL)
    assert d["kind"] == kind and d["duration"] == pytest.approx(d["t_min"])
    tri = plan_json("--kind", "cartesian_triangular", *PAPER_START, *PAPER_GOAL, "--timing", "dynamic")
    assert d["t_min"] <= tri["t_min"]
    assert np.all(np.array(d["peak_effort"]) <= np.array(d["effort_limits"]) * (1 + 1e-6))
    assert_within_limits(d, rtol=1e-6)
    assert d["binding_limit"]


def test_moving_start_and_vias():
    v0 = [0.5, 0.0, 0.0, 0.0, 0.0, -0.3]
    d = plan_json("--kind", "min_energy", *JOINT_MOVE, "--start-velocities", ",".join(map(str, v0)))
    np.testing.assert_allclose(d["velocities"][0], v0, atol=1e-12)
    np.testing.assert_allclose(d["velocities"][-1], 0.0, atol=1e-9)
    assert_within_limits(d)
    vias = [[-0.2, 0.5, 0.0, 0.0, 0.0, 0.0], [0.4, 0.1, -0.1, 0.0, 0.1, 0.2]]
    for kind in ("min_energy", "minmax_jerk"):
        d = plan_json("--kind", kind, *JOINT_MOVE, "--via", ",".join(map(str, vias[0])),
                      "--via", ",".join(map(str, vias[1])))
        t = np.array(d["time"])
        assert len(d["via_times"]) == 2 and d["via_times"][0] < d["via_times"][1]
        k = np.searchsorted(t, np.array(d["via_times"]) - 1e-9)
        np.testing.assert_allclose(t[k], d["via_times"], atol=1e-9)
        np.testing.assert_allclose(np.array(d["positions"])[k], vias, atol=1e-7)
        assert_within_limits(d)


@pytest.mark.parametrize("args,needle", [
    ((*JOINT_MOVE, "--timing", "warp"), "unknown timing"),
    ((*JOINT_MOVE, "--start-velocities", "9,0,0,0,0,0"), "beyond its limit"),
    ((*JOINT_MOVE, "--via", "0.1,0.2"), "6 values"),
    ((*PAPER_START, *PAPER_GOAL, "--kind", "cartesian_minmax_jerk", "--duration", "0.5"), "below T_min"),
    ((*PAPER_START, *PAPER_GOAL, "--kind", "cartesian_constant_velocity", "--timing", "dynamic"), "impulsive"),
])
def test_bad_new_options_refused_with_reasons(args, needle):
    r = run(*args)
    assert r.returncode == 2
    assert needle.lower() in r.stderr.lower(), r.stderr
    assert r.stdout == ""


def test_the_summary_of_an_answer_without_its_trajectory_numbers_the_joints():
    """``call --omit-trajectory``: the answer has peaks but no joint names (it crashed)."""
    import io

    from minjerk_bringup.offline import print_summary

    out = io.StringIO()
    print_summary("min_energy", 1.0, 0.4, [0.3, 0.4], [1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [], "", "", out=out)
    lines = out.getvalue().splitlines()
    assert lines[2].split()[:2] == ["joint", "1"] and lines[3].split()[:2] == ["joint", "2"], lines
    assert "6.00" in lines[3]
