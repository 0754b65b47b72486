"""No orphans: SIGKILL of ``./minjerk bringup`` or ``./minjerk reproduce`` leaves no node
running (they die with their parent), and the killed reproduce's recording is readable."""
from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import time

from conftest import ROOT
from test_recording import wait_readable

MINJERK = str(ROOT / "minjerk")
NODES = {"puma_sim", "ct_pid_controller", "minjerk_planner"}


def alive(pid: int) -> bool:
    """Running (a zombie waiting for a reaper counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def wait_line(proc, predicate, timeout=60.0):
    out = ""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        out += line
        if predicate(line):
            return out
    raise AssertionError(f"not seen in {timeout} s:\n{out}")


def node_pids(text: str) -> dict[str, int]:
    pids = {}
    for line in text.splitlines():
        w = line.split()
        if len(w) > 2 and w[0] in NODES and w[1] == "pid":
            pids[w[0]] = int(w[2])
    return pids


def none_left_after(pids, seconds=5.0) -> list:
    """The nodes still running after ``seconds``, each with its kernel status (why it lives on)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and any(alive(p) for p in pids.values()):
        time.sleep(0.1)
    left = []
    for name, pid in pids.items():
        if alive(pid):
            try:
                status = [x for x in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines()
                          if x.startswith(("State", "PPid", "SigPnd", "ShdPnd", "SigBlk", "SigIgn", "SigCgt"))]
                status.append("wchan " + pathlib.Path(f"/proc/{pid}/wchan").read_text())
            except OSError:
                status = []
            left.append((name, status))
    return left


def sigkill_leaves_no_node(p, pids) -> None:
    """SIGKILL the launcher ``p``; none of its nodes ``pids`` may outlive it by 5 s."""
    os.kill(p.pid, signal.SIGKILL)
    p.wait(5)
    left = none_left_after(pids)
    assert not left, f"orphans after 5 s: {left}"


def reap(p, out: str) -> None:
    """Whatever the test's outcome: no node of ``out``'s pids and not ``p`` left running."""
    for pid in node_pids(out).values():
        if alive(pid):
            os.kill(pid, signal.SIGKILL)
    p.kill()


def test_sigkill_of_bringup_leaves_no_node(ros_domain):
    p = subprocess.Popen([MINJERK, "bringup", "--plant", "ideal"], stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out = wait_line(p, lambda line: line.startswith("running"))
        assert "plant ideal (command line), mode lockstep (config/puma_sim.yaml)" in out, out
        pids = node_pids(out)
        assert set(pids) == NODES, out
        time.sleep(3)   # the nodes are up and spinning
        assert all(alive(x) for x in pids.values()), out
        sigkill_leaves_no_node(p, pids)
    finally:
        reap(p, locals().get("out", ""))


def test_sigkill_of_reproduce_leaves_no_node_and_a_readable_recording(ros_domain, tmp_path):
    p = subprocess.Popen([MINJERK, "reproduce", "--kinds", "minmax_jerk,min_energy", "--out", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out = wait_line(p, lambda line: line.split()[:2] == ["minjerk_planner", "pid"], timeout=60)
        pids = node_pids(out)
        assert set(pids) == NODES, out
        time.sleep(6.0)   # the graph comes up, then resets, plans, moves: the recording grows
        assert p.poll() is None, out + p.stdout.read()
        sigkill_leaves_no_node(p, pids)
    finally:
        reap(p, locals().get("out", ""))
    summary, msgs = wait_readable(tmp_path / "recording.mcap")
    topics = {t for t, _, _ in msgs}
    assert {"/joint_states", "/robot_description", "/diagnostics"} <= topics, topics
    states = [m for t, _, m in msgs if t == "/joint_states"]
    assert len(states) >= 1 and summary.statistics.message_count == len(msgs)
    assert len(states[-1].position) == 6
    times = [log_time for _, log_time, _ in msgs]
    assert times[-1] - times[0] > 1e9, "messages up to the kill, not only the first ones"


def test_the_guard_kills_a_node_that_ignores_the_parent_death_signal(tmp_path):
    """A child that ignores SIGTERM (as a node stuck outside Python would) still ends."""
    import sys
    import textwrap

    parent = textwrap.dedent("""
        import subprocess, sys, time
        from minjerk_bringup.bringup import Guard, die_with_parent
        guard = Guard()
        child = subprocess.Popen([sys.executable, "-c",
                                  "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); "
                                  "print('ready', flush=True); time.sleep(600)"],
                                 preexec_fn=die_with_parent(), start_new_session=True, stdout=sys.stdout)
        guard.watch(child.pid)
        print(child.pid, flush=True)
        time.sleep(600)
    """)
    p = subprocess.Popen([sys.executable, "-c", parent], stdout=subprocess.PIPE, text=True)
    pid = None
    try:
        lines = [p.stdout.readline().strip(), p.stdout.readline().strip()]
        pid = int([x for x in lines if x != "ready"][0])
        time.sleep(0.5)
        assert alive(pid)
        os.kill(p.pid, signal.SIGKILL)
        p.wait(5)
        assert not none_left_after({"child": pid}), "killed by the guard"
    finally:
        if pid is not None and alive(pid):
            os.kill(pid, signal.SIGKILL)
        p.kill()
