"""A waiting ``./minjerk call --execute --wait`` against a real bringup (issue 21 item 5):
it exits 3 (no answer) soon after puma_sim is killed mid-motion (the bringup then stops
every node, so the goal never gets a result), and Ctrl-C ends it with 130 and no traceback
(the goal canceled)."""
import os
import signal
import subprocess
import time

from conftest import ROOT
from test_bringup import _logs, _pids, _start, _wait_for

MINJERK = str(ROOT / "minjerk")
#: a motion long enough to be killed in the middle of (s of sim time)
MOTION = ["--kind", "min_energy", "--goal-joints", "0.6,-0.4,0.5,0.6,-0.5,0.6", "--duration", "20"]
#: wall-time bound on the exit after the kill. The rule (actions.SERVER_GONE_GRACE = 1 s
#: after the controller leaves the graph, or actions.FEEDBACK_SILENCE = 5 s without
#: feedback) gives at most ~6 s; 30 s is the margin of a machine shared by several test runs.
EXIT_BOUND = 30.0


def _call(*extra):
    return subprocess.Popen([MINJERK, "call", *MOTION, "--execute", "--wait", "--timeout", "60", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)


def _wait_until_running(log_path, call, timeout=90.0):
    """Until the controller's log says the goal is accepted (it runs now)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert call.poll() is None, call.communicate()
        with open(log_path) as f:
            if "accepted:" in f.read():
                return
        time.sleep(0.2)
    raise AssertionError("the goal never started")


def test_call_wait_exits_3_soon_after_the_sim_is_killed_mid_motion(ros_domain):
    bringup = _start("--plant", "ideal")
    call = None
    try:
        out = _wait_for(bringup, "running", timeout=90)
        pids, logs = _pids(out), _logs(out)
        call = _call("--json")
        _wait_until_running(logs["ct_pid_controller"], call)
        time.sleep(1.0)  # mid-motion
        os.kill(pids["puma_sim"], signal.SIGKILL)
        t_kill = time.monotonic()
        stdout, stderr = call.communicate(timeout=EXIT_BOUND + 30)
        waited = time.monotonic() - t_kill
        assert call.returncode == 3, (call.returncode, stdout, stderr)
        assert waited < EXIT_BOUND, (waited, stderr)
        assert "Traceback" not in stderr and ("left the graph" in stderr or "no feedback" in stderr), stderr
        print(f"call --wait exited {call.returncode} {waited:.1f} s after SIGKILL of puma_sim: {stderr.strip()}")
    finally:
        if call is not None and call.poll() is None:
            call.kill()
        if bringup.poll() is None:
            bringup.send_signal(signal.SIGINT)
        bringup.communicate(timeout=30)


def test_ctrl_c_of_a_waiting_call_cancels_the_goal_without_a_traceback(ros_domain):
    bringup = _start("--plant", "ideal")
    call = None
    try:
        out = _wait_for(bringup, "running", timeout=90)
        logs = _logs(out)
        call = _call()
        _wait_until_running(logs["ct_pid_controller"], call)
        call.send_signal(signal.SIGINT)
        stdout, stderr = call.communicate(timeout=30)
        assert call.returncode == 130, (call.returncode, stdout, stderr)
        assert "Traceback" not in stderr and "Exception" not in stderr, stderr
        assert "interrupted" in stderr, stderr
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:  # the goal is ours: canceled, not left running
            if "canceled" in open(logs["ct_pid_controller"]).read():
                break
            time.sleep(0.2)
        else:
            raise AssertionError("the controller never logged the cancel")
        # and `errors`, waiting on its topic, the same
        errors = subprocess.Popen([MINJERK, "errors", "--rate", "5"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True, start_new_session=True)
        time.sleep(3.0)
        errors.send_signal(signal.SIGINT)
        _, err = errors.communicate(timeout=30)
        assert errors.returncode == 0 and "Traceback" not in err, (errors.returncode, err)
    finally:
        if call is not None and call.poll() is None:
            call.kill()
        bringup.send_signal(signal.SIGINT)
        bringup.communicate(timeout=30)
