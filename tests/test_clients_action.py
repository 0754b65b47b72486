"""``./minjerk call`` as a user runs it: one request, one wait; ``--execute --wait`` follows
its own ExecuteTrajectory goal by id, and the result's error code is the exit status.

Most tests here run against ``StandInController`` (tests/test_planner_node.py), a small
real rclpy ExecuteTrajectory server that follows protocol 1 of CONTRACTS.md, spun in a
thread of this process; it stands in for ct_pid_controller's action server. The last test
runs the real bringup and is skipped where the controller has no action server yet
(before the controller's supervisor lands).
"""
import json
import subprocess
import threading
import time

import numpy as np
import pytest
from conftest import CONFIG, ROOT
from test_planner_node import PAPER, StandInController

GOAL = ["--goal-p", "0.4,0.4,-0.2", "--goal-n", "0,0,-1", "--goal-o", "-1,0,0", "--goal-a", "0,1,0"]


@pytest.fixture
def start_joints():
    from minjerk_planner import kinematics
    from puma_description import load_table

    T = kinematics.pose_from_pnoa([0.0, 0.4, 0.2], PAPER["n"], PAPER["o"], PAPER["a"])
    return kinematics.ikine(T, load_table(), configuration="right up flip")[0]


class SpunStandIn(StandInController):
    """The stand-in on its own executor thread (the CLI runs in another process)."""

    def __init__(self, context, current, accept_delay=0.0):
        import rclpy

        super().__init__(context, current)
        self.accept_delay = accept_delay
        self.ex = rclpy.executors.MultiThreadedExecutor(context=context)
        self.ex.add_node(self.node)
        self._stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self._stop:
            self.ex.spin_once(timeout_sec=0.05)

    def _execute(self, handle):
        time.sleep(self.accept_delay)  # a controller slow to validate a long goal
        return super()._execute(handle)

    def close(self):
        self._stop = True
        self.thread.join(2)
        self.ex.shutdown(timeout_sec=0)
        super().close()


@pytest.fixture
def stand_in(rclpy_node, start_joints):
    made = []

    def _make(**kw):
        s = SpunStandIn(rclpy_node.context, start_joints, **kw)
        made.append(s)
        return s

    yield _make
    for s in made:
        s.close()


@pytest.fixture
def planner(launch):
    return launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")


def minjerk(*args, timeout=120):
    return subprocess.run([str(ROOT / "minjerk"), *args], capture_output=True, text=True, timeout=timeout)


def test_call_execute_wait_follows_its_goal_and_exits_0(planner, stand_in, start_joints):
    s = stand_in()
    r = minjerk("call", "--kind", "min_energy", "--duration", "1.8", "--start-joints",
                ",".join(map(str, start_joints)), *GOAL, "--configuration", "right up flip",
                "--execute", "--wait", "--json", "--timeout", "30")
    assert r.returncode == 0, r.stdout + r.stderr
    d = json.loads(r.stdout)
    assert len(s.goals) == 1, "one goal, sent once"
    assert d["goal_id"] == s.goals[0][0] and d["error_code"] == 0 and d["error_code_name"] == "SUCCESSFUL"
    assert d["outcome"] == "succeeded" and d["kind"] == "min_energy" and d["feedback_messages"] >= 1
    assert s.goals[0][1].kind == "min_energy" and len(s.goals[0][1].trajectory.points) == 181


def test_call_execute_wait_refused_exits_1_with_the_reason(planner, stand_in, start_joints):
    s = stand_in()
    away = start_joints + np.array([0.0, 0.3, 0.0, 0.0, 0.0, 0.0])
    r = minjerk("call", "--kind", "minmax_jerk", "--start-joints", ",".join(map(str, away)),
                "--goal-joints", ",".join(map(str, start_joints)), "--execute", "--wait", "--timeout", "30")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "INVALID_GOAL" in r.stdout and "0.300 rad away from the current state" in r.stdout, r.stdout
    assert len(s.goals) == 1


def test_call_execute_waits_once_for_a_slow_answer_and_never_resends(launch, stand_in, start_joints):
    """Issue 9 §5: the old client dropped a request after 5 s and sent it again."""
    launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")
    s = stand_in(accept_delay=6.5)
    t0 = time.monotonic()
    r = minjerk("call", "--kind", "min_energy", "--start-joints", ",".join(map(str, start_joints)),
                "--goal-joints", ",".join(map(str, start_joints * 0.95)), "--execute", "--json", "--timeout", "30")
    assert r.returncode == 0, r.stdout + r.stderr
    d = json.loads(r.stdout)
    assert time.monotonic() - t0 > 6.5  # the answer came after the controller's delay...
    assert len(s.goals) == 1 and d["goal_id"] == s.goals[0][0]  # ...to the one request sent


def test_call_execute_wait_without_a_controller_exits_3(planner, start_joints):
    r = minjerk("call", "--start-joints", ",".join(map(str, start_joints)), "--goal-joints",
                ",".join(map(str, start_joints * 0.95)), "--execute", "--wait", "--timeout", "3")
    assert r.returncode == 3, r.stdout + r.stderr
    assert "no action server" in r.stderr and "Traceback" not in r.stderr


def test_call_execute_wait_on_the_real_bringup(ros_domain, tmp_path, start_joints):
    pytest.importorskip("ct_pid_controller.supervisor", reason="the controller has no action server yet")
    from minjerk_bringup.bringup import Bringup
    from minjerk_bringup.reproduce import Session

    b = Bringup(plant="ideal", mode="lockstep", log_dir=str(tmp_path), echo=None)
    b.start()
    s = Session(recorder=None)
    try:
        s.wait_ready(b)
        r = s.call(s.reset_cli, s.Reset.Request(positions=start_joints.tolist()), 20, b)
        assert r.success, r.message
        s.spin_until(lambda: s.last_stamp > 0.2, 30, "a few ticks", b)
        ok = minjerk("call", "--kind", "min_energy", *GOAL, "--configuration", "right up flip", "--duration", "1.8",
                     "--execute", "--wait", "--json", "--timeout", "60")
        assert ok.returncode == 0, ok.stdout + ok.stderr
        d = json.loads(ok.stdout)
        assert d["error_code_name"] == "SUCCESSFUL" and d["outcome"] == "succeeded" and max(d["max_abs_error"]) < 1e-3
        away = start_joints + np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
        bad = minjerk("call", "--start-joints", ",".join(map(str, away)), "--goal-joints",
                      ",".join(map(str, away * 0.99)), "--execute", "--json", "--timeout", "30")
        assert bad.returncode == 1, bad.stdout + bad.stderr
        d = json.loads(bad.stdout)
        assert not d["success"] and "INVALID_GOAL" in d["message"] and len(d["goal_id"]) == 32
    finally:
        s.close()
        b.stop()


@pytest.mark.parametrize("executor", ["events", "single"])
def test_planner_execute_in_the_single_process_bringup_does_not_deadlock(ros_domain, executor):
    """The planner waits for the controller's acceptance while the controller's action server
    runs on the same executor of the same process: its service has its own thread."""
    pytest.importorskip("ct_pid_controller.supervisor", reason="the controller has no action server yet")
    import signal

    p = subprocess.Popen([str(ROOT / "minjerk"), "bringup", "--single-process", "--plant", "ideal",
                          "--executor", executor], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        for line in p.stdout:
            if "Ctrl-C stops" in line:
                break
        r = minjerk("call", "--kind", "minmax_jerk", "--goal-joints", "0.2,-0.3,0.1,0.2,-0.1,0.3", "--execute",
                    "--json", "--timeout", "30")
        assert r.returncode == 0, r.stdout + r.stderr
        d = json.loads(r.stdout)
        assert d["success"] and len(d["goal_id"]) == 32 and "accepted by the controller" in d["message"], d
    finally:
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=30)
