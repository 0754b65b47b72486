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
