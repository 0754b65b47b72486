"""``./minjerk reproduce``: the main job, run as a user runs it."""
import json
import math
import pathlib
import subprocess

import pytest
from conftest import ROOT

from minjerk_bringup.reproduce import LABELS

FILES = ["fig1_position.png", "fig2_velocity.png", "fig3_acceleration.png", "fig4_jerk.png", "fig5_error.png",
         "results.json", "results.csv", "recording.mcap"]
KEYS = ["t_min", "duration", "peak_jerk_joint2", "jerk_energy_joint2", "max_abs_error_joint2", "rms_error_joint2",
        "max_abs_error", "peak_torque", "saturations"]


def reproduce(out: pathlib.Path, *args, timeout=300):
    r = subprocess.run([str(ROOT / "minjerk"), "reproduce", "--out", str(out), *args],
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return r.stdout, json.loads((out / "results.json").read_text())


def _finite(x):
    if isinstance(x, (list, tuple)):
        return all(_finite(v) for v in x)
    if isinstance(x, dict):
        return all(_finite(v) for v in x.values())
    return not isinstance(x, float) or math.isfinite(x)


def test_smoke_run_produces_every_file(ros_domain, tmp_path):
    kinds = ["minmax_jerk", "cartesian_constant_velocity"]
    stdout, res = reproduce(tmp_path, "--kinds", ",".join(kinds), "--duration", "1.5", "--hold", "0.1")
    for f in FILES:
        assert (tmp_path / f).stat().st_size > 200, f
    assert list(res["kinds"]) == kinds
    for k in kinds:
        r = res["kinds"][k]
        for key in KEYS:
            assert key in r and _finite(r[key]), (k, key, r.get(key))
        assert r["duration"] == pytest.approx(1.5)
        assert r["summary"]["outcome"] == "completed"
    for fig, meta in res["figures"].items():
        assert meta["curves"] == [LABELS[k] for k in kinds], fig
    assert res["settings"]["plant"]["profile"] == "realistic"
    assert "HELD" in stdout or "DID NOT HOLD" in stdout
    lines = (tmp_path / "results.csv").read_text().strip().splitlines()
    assert len(lines) == 1 + len(kinds)
    # The recording decodes with the ROS 2 MCAP reader (what Foxglove and rosbag2 read).
    from mcap_ros2.reader import read_ros2_messages

    seen, n_err = set(), 0
    for m in read_ros2_messages(str(tmp_path / "recording.mcap")):
        seen.add(m.channel.topic)
        if m.channel.topic == "/ct_pid_controller/tracking_error":
            n_err += 1
            assert len(m.ros_msg.position_error) == 6
    assert {"/joint_states", "/effort_command", "/ct_pid_controller/tracking_error",
            "/ct_pid_controller/motion_summary", "/minjerk_planner/joint_trajectory", "/clock"} <= seen
    assert n_err >= 2 * 1500  # every tick of both 1.5 s motions


@pytest.mark.slow
def test_full_default_run_ordering(ros_domain, tmp_path):
    """The paper's claim, asserted on the default run (realistic plant, T = 1.8 s)."""
    stdout, res = reproduce(tmp_path, timeout=600)
    k = res["kinds"]
    assert list(k) == list(LABELS)
    cv = k["cartesian_constant_velocity"]
    for opt in ("minmax_jerk", "min_energy"):
        assert k[opt]["max_abs_error_joint2"] < cv["max_abs_error_joint2"]
        assert k[opt]["max_abs_error_joint2_start"] < cv["max_abs_error_joint2_start"]
        assert k[opt]["max_abs_error_joint2_end"] < cv["max_abs_error_joint2_end"]
        assert k[opt]["peak_jerk_joint2"] < cv["peak_jerk_joint2"]
    assert "HELD" in stdout
