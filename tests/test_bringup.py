"""``./minjerk bringup``, ``call --execute --wait`` and ``errors`` as a user runs them."""
import json
import os
import signal
import subprocess
import time

import pytest
from conftest import ROOT

MINJERK = str(ROOT / "minjerk")


def _start(*args):
    return subprocess.Popen([MINJERK, "bringup", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)


def _pids(text):
    return {line.split()[0]: int(line.split()[2]) for line in text.splitlines()
            if len(line.split()) > 2 and line.split()[1] == "pid"}


def _wait_for(proc, needle, timeout=30):
    out = ""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and needle not in out:
        line = proc.stdout.readline()
        if not line:
            break
        out += line
    return out


def _alive(pid):
    try:
        os.kill(pid, 0)
        return True
    except ProcessLookupError:
        return False


def _logs(text):
    """node name -> its log file, from the banner's "log <path>" lines (they follow each pid line)."""
    logs, name = {}, None
    for line in text.splitlines():
        w = line.split()
        if len(w) > 2 and w[1] == "pid":
            name = w[0]
        elif len(w) == 2 and w[0] == "log" and name:
            logs[name] = w[1]
    return logs


def test_ctrl_c_stops_everything(ros_domain):
    p = _start("--plant", "ideal")
    out = _wait_for(p, "running")
    pids = _pids(out)
    assert set(pids) == {"puma_sim", "ct_pid_controller", "minjerk_planner"}, out
    assert "plant ideal (command line), mode lockstep (config/puma_sim.yaml)" in out, out
    time.sleep(2)
    p.send_signal(signal.SIGINT)
    rest, _ = p.communicate(timeout=20)
    assert p.returncode == 0, out + rest
    assert "all stopped" in rest
    time.sleep(0.5)
    assert not any(_alive(pid) for pid in pids.values())
    # Ctrl-C leaves no traceback and no FATAL line (the simulator's log; the controller's and
    # the planner's are their owners' tests)
    sim_log = open(_logs(out)["puma_sim"]).read()
    assert "Traceback" not in sim_log and "FATAL" not in sim_log, sim_log


def test_a_dying_node_is_named_and_stops_the_rest(ros_domain):
    p = _start()
    out = _wait_for(p, "running")
    pids = _pids(out)
    time.sleep(2)
    os.kill(pids["ct_pid_controller"], signal.SIGKILL)
    rest, _ = p.communicate(timeout=30)
    assert p.returncode != 0
    assert "ct_pid_controller killed by signal SIGKILL" in rest, rest
    time.sleep(0.5)
    assert not any(_alive(pid) for pid in pids.values())


def test_call_execute_wait_and_errors(ros_domain):
    p = _start("--plant", "realistic")
    try:
        _wait_for(p, "running")
        # No --start-joints: the planner starts from the latest /joint_states.
        r = subprocess.run([MINJERK, "call", "--kind", "min_energy", "--goal-joints", "0.3,-0.2,0.2,0.1,-0.2,0.3",
                            "--execute", "--wait", "--json", "--timeout", "30"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        d = json.loads(r.stdout)
        assert d["outcome"] == "succeeded" and d["kind"] == "min_energy"
        assert len(d["max_abs_error"]) == 6 and max(d["max_abs_error"]) < 5e-3
        e = subprocess.run([MINJERK, "errors", "--rate", "20", "--count", "5", "--json"],
                           capture_output=True, text=True, timeout=60)
        assert e.returncode == 0, e.stderr
        lines = [json.loads(x) for x in e.stdout.strip().splitlines()]
        assert len(lines) == 5 and all(len(x["position_error"]) == 6 for x in lines)
    finally:
        p.send_signal(signal.SIGINT)
        p.communicate(timeout=20)


@pytest.mark.parametrize("executor", ["events", "single"])
def test_single_process_runs_a_motion(ros_domain, executor):
    p = _start("--single-process", "--plant", "ideal", "--executor", executor)
    try:
        out = _wait_for(p, "Ctrl-C stops")
        assert "one " + ("EventsExecutor" if executor == "events" else "SingleThreadedExecutor") in out, out
        r = subprocess.run([MINJERK, "call", "--kind", "minmax_jerk", "--goal-joints", "0.2,-0.3,0.1,0.2,-0.1,0.3",
                            "--execute", "--wait", "--json", "--timeout", "30"],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stdout + r.stderr
        d = json.loads(r.stdout)
        assert d["outcome"] == "succeeded" and max(d["max_abs_error"]) < 1e-3
    finally:
        p.send_signal(signal.SIGINT)
        rest, _ = p.communicate(timeout=20)
    assert "stopped" in rest
