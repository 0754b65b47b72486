"""``./minjerk reproduce``: the main job, run as a user runs it.

These run the real bringup and need ct_pid_controller's ExecuteTrajectory server
(protocol 1 and 2 of CONTRACTS.md): on a branch without it they fail at the first goal.
"""
import json
import math
import os
import pathlib
import signal
import subprocess
import time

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
        assert r["summary"]["outcome"] == "succeeded" and r["summary"]["error_code"] == 0
        assert len(r["summary"]["goal_id"]) == 32
        # the per-joint statistics are the controller's (the goal's result), not recomputed
        assert r["max_abs_error"] == r["summary"]["max_abs_error"]
        assert r["saturations"] == sum(r["summary"]["saturation_count"])
    for fig, meta in res["figures"].items():
        assert meta["curves"] == [LABELS[k] for k in kinds], fig
    assert res["settings"]["plant"]["profile"] == "realistic"
    # The constant-velocity line's velocity steps against a smooth optimum: the claim must hold.
    assert res["held"] is True and res["complete"] is True
    assert any(line.startswith("HELD: ") for line in stdout.splitlines()), stdout[-2000:]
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
            "/ct_pid_controller/motion_summary", "/minjerk_reproduce/goal_trajectory", "/clock"} <= seen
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
    assert res["held"] is True
    assert any(line.startswith("HELD: ") for line in stdout.splitlines())


@pytest.mark.parametrize("plant, compensated", [("ideal", False), ("realistic", True)])
def test_results_record_the_parameters_the_nodes_run_with(ros_domain, tmp_path, plant, compensated):
    _, res = reproduce(tmp_path, "--kinds", "min_energy", "--duration", "1.0", "--hold", "0.05", "--plant", plant)
    p = res["settings"]["parameters"]
    assert set(p) == {"puma_sim", "ct_pid_controller", "minjerk_planner"}
    assert p["puma_sim"]["profile"] == plant and res["settings"]["plant"]["profile"] == plant
    # bringup overrides both for the ideal plant: the nodes must say so, not the YAML
    assert p["ct_pid_controller"]["armature_compensation"] is compensated
    assert p["ct_pid_controller"]["friction_compensation"] is compensated
    assert p["minjerk_planner"]["default_kind"] == "minmax_jerk" and p["minjerk_planner"]["sample_period"] == 0.01


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_run_writes_the_motions_already_done(ros_domain, tmp_path, sig):
    p = subprocess.Popen([str(ROOT / "minjerk"), "reproduce", "--out", str(tmp_path), "--hold", "0.1"],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    lines = []
    deadline = time.monotonic() + 240
    for line in p.stdout:  # until the first motion is done
        lines.append(line)
        if line.strip().startswith("minmax_jerk") and "SUCCESSFUL" in line:
            break
        assert time.monotonic() < deadline and p.poll() is None, "".join(lines)
    p.send_signal(sig)
    rest, _ = p.communicate(timeout=120)
    out = "".join(lines) + rest
    assert p.returncode == 128 + sig, out[-3000:]
    assert "Traceback" not in out and "FATAL" not in out, out[-3000:]
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["complete"] is False and res["interrupted_by"] == signal.Signals(sig).name
    done = list(res["kinds"])
    assert done[0] == "minmax_jerk" and len(done) < 4
    assert res["kinds"]["minmax_jerk"]["summary"]["outcome"] == "succeeded"
