"""Huge requests neither stall the control loop nor keep memory (issue 21, items 2 and 3).

Against a real bringup (puma_sim, ct_pid_controller, minjerk_planner and the two front doors
the loop nodes start, five processes), while the arm holds: a 250,000-point ExecuteTrajectory
goal (refused: above the point cap), a 199,999-point goal (a 200 s hold, accepted, then
canceled), a Reset with 10^7 positions (refused by puma_sim's front door) and a PlanMotion with
10^7 goal joints (refused by the planner). Measured:

* the worst wall-time gap between consecutive /joint_states, as received by a subscriber in a
  process of its own (``MONITOR``: receipt times on CLOCK_MONOTONIC, which every process
  shares), over each request's window, from just before it is sent to 5 s after its answer.
  In lockstep every tick is one /joint_states, so a stalled sim or controller shows as a gap;
* each node process's peak resident memory over the window (VmHWM, reset before each request
  through /proc/<pid>/clear_refs) and its VmRSS 5 s after the answer, against its VmRSS before.

Bounds (README, "Huge requests"): worst gap <= 20 ms; peak growth <= 250 MB and held growth <=
100 MB per process per request. The tick-gap bound is a wall-time bound on a shared 2-core
machine, where other jobs alone can stall the loop: so a window of the same length with no
request is measured first, and a request's worst gap must stay within max(20 ms, 3x that
window's worst gap). Before the front doors a 250,000-point goal held the controller ~6 s and
the four requests stalled the loop 3.3 s, which this fails at any load seen on this machine
(baseline worst gaps 3-340 ms); the README gives the measured numbers.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

MONITOR = r"""
import signal, sys, time
import numpy as np
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from minjerk_common.spin import install_stop, make_executor
rclpy.init(signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
stop = install_stop()
node = rclpy.create_node("_tick_monitor", start_parameter_services=False)
times = []
node.create_subscription(JointState, "/joint_states", lambda m: times.append(time.monotonic()),
                         QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
ex = make_executor("events")
ex.add_node(node)
while not stop.is_set():
    ex.spin_once(timeout_sec=0.05)
np.save(sys.argv[1], np.asarray(times))
"""

MB = 1 << 20
GAP_BOUND = 0.020
PEAK_BOUND = 250 * MB
HELD_BOUND = 100 * MB
HOLD_AFTER = 5.0


def _status(pid: int) -> dict[str, int]:
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            k, _, v = line.partition(":")
            if k in ("VmRSS", "VmHWM"):
                out[k] = int(v.split()[0]) * 1024
    return out


def _children(pid: int) -> list[int]:
    kids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                        kids.append(int(d))
            except (OSError, ValueError, IndexError):
                pass
    return kids


def _reset_peak(pid: int) -> None:
    with open(f"/proc/{pid}/clear_refs", "w") as f:
        f.write("5")  # resets VmHWM to the current RSS (Linux >= 4.0)


class Graph:
    def __init__(self, node):
        from minjerk_interfaces.action import ExecuteTrajectory
        from minjerk_interfaces.srv import DesiredState, PlanMotion, Reset
        from rclpy.action import ActionClient

        from minjerk_common import names as N

        self.node = node
        self.ET = ExecuteTrajectory
        self.Reset, self.PlanMotion, self.DesiredState = Reset, PlanMotion, DesiredState
        self.action = ActionClient(node, ExecuteTrajectory, N.EXECUTE_TRAJECTORY)
        self.reset_cli = node.create_client(Reset, N.SIM_RESET)
        self.plan_cli = node.create_client(PlanMotion, N.PLAN_MOTION)
        self.desired_cli = node.create_client(DesiredState, N.DESIRED_STATE)
        import rclpy

        self.ex = rclpy.executors.SingleThreadedExecutor(context=node.context)
        self.ex.add_node(node)

    def wait(self, pred, timeout, what):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not pred():
            self.ex.spin_once(timeout_sec=0.02)
        assert pred(), f"timed out waiting for {what}"

    def call(self, cli, req, timeout=60.0):
        fut = cli.call_async(req)
        self.wait(fut.done, timeout, f"an answer from {cli.srv_name}")
        return fut.result()

    def hold_position(self) -> np.ndarray:
        r = self.call(self.desired_cli, self.DesiredState.Request())
        assert r.success, r.message
        return np.asarray(r.position)

    def goal(self, points: int, q: np.ndarray):
        """A goal of ``points`` points 1 ms apart holding ``q`` (6 joints, pos/vel/acc)."""
        from builtin_interfaces.msg import Duration
        from trajectory_msgs.msg import JointTrajectoryPoint

        g = self.ET.Goal()
        g.kind = "huge"
        g.trajectory.joint_names = [f"joint_{i + 1}" for i in range(len(q))]
        pos = list(map(float, q))
        zeros = [0.0] * len(q)
        g.trajectory.points = [JointTrajectoryPoint(positions=pos, velocities=zeros, accelerations=zeros,
                                                    time_from_start=Duration(sec=k // 1000,
                                                                             nanosec=(k % 1000) * 1_000_000))
                               for k in range(points)]
        return g


@pytest.fixture
def suite(ros_domain, tmp_path):
    from minjerk_bringup.bringup import Bringup, wait_until_controlled

    b = Bringup(log_dir=str(tmp_path / "logs"), echo=None)
    mon = None
    try:
        b.start()
        assert wait_until_controlled(b, {"flag": False}, timeout=60.0), "the controller never held the arm"
        ticks = tmp_path / "ticks.npy"
        mon = subprocess.Popen([sys.executable, "-c", MONITOR, str(ticks)], start_new_session=True)
        yield b, ticks, mon
    finally:
        if mon is not None and mon.poll() is None:
            mon.send_signal(signal.SIGTERM)
            mon.wait(10)
        b.stop()


def _processes(b) -> dict[str, int]:
    """Every node process of the bringup by node name: the three it starts and the front doors."""
    procs = {}
    fronts = {"puma_sim": "puma_sim_intake", "ct_pid_controller": "ct_pid_controller_intake"}
    for c in b.children:
        procs[c.name] = c.popen.pid
        if c.name in fronts:
            kids = [k for k in _children(c.popen.pid)
                    if "intake" in open(f"/proc/{k}/cmdline").read()]
            assert len(kids) == 1, f"{c.name} runs {len(kids)} front doors"
            procs[fronts[c.name]] = kids[0]
    return procs


def test_huge_requests_neither_stall_the_loop_nor_keep_memory(suite, rclpy_node):
    b, ticks_path, mon = suite
    g = Graph(rclpy_node)
    g.wait(lambda: g.action.server_is_ready() and g.reset_cli.service_is_ready() and g.plan_cli.service_is_ready()
           and g.desired_cli.service_is_ready(), 60, "the action server and the services")
    procs = _processes(b)
    time.sleep(2.0)  # the monitor matched and counting
    q = g.hold_position()
    windows, memory, answers = {}, {}, {}

    def measure(label, send):
        before = {n: _status(p)["VmRSS"] for n, p in procs.items()}
        for p in procs.values():
            _reset_peak(p)
        t0 = time.monotonic()
        answers[label] = send()
        peak_until = time.monotonic() + HOLD_AFTER
        while time.monotonic() < peak_until:
            g.ex.spin_once(timeout_sec=0.05)
        after = {n: _status(p) for n, p in procs.items()}
        windows[label] = (t0, time.monotonic())
        memory[label] = {n: (before[n], after[n]["VmHWM"], after[n]["VmRSS"]) for n in procs}

    def send_goal(goal, cancel=False):
        fut = g.action.send_goal_async(goal, feedback_callback=lambda fb: feedback.append(fb))
        g.wait(fut.done, 120, "the goal's acceptance")
        gh = fut.result()
        assert gh.accepted  # every goal is accepted; refusals are results
        res = gh.get_result_async()
        if cancel:
            g.wait(lambda: feedback or res.done(), 120, "the first feedback")
            assert not res.done(), f"the 199,999-point hold was refused: {res.result().result.error_string}"
            gh.cancel_goal_async()
        g.wait(res.done, 120, "the goal's result")
        return res.result().result

    feedback: list = []
    measure("no request (the machine's own gaps)", lambda: time.sleep(HOLD_AFTER))
    measure("ExecuteTrajectory, 250,000 points", lambda: send_goal(g.goal(250_000, q)))
    measure("ExecuteTrajectory, 199,999 points", lambda: send_goal(g.goal(199_999, q), cancel=True))
    measure("Reset, 10^7 positions",
            lambda: g.call(g.reset_cli, g.Reset.Request(positions=np.zeros(10_000_000).tolist())))
    measure("PlanMotion, 10^7 goal joints",
            lambda: g.call(g.plan_cli, g.PlanMotion.Request(goal_joints=np.zeros(10_000_000).tolist(),
                                                            omit_trajectory=True)))
    mon.send_signal(signal.SIGTERM)
    mon.wait(10)
    ticks = np.load(ticks_path)
    gaps = {}
    for label, (t0, t1) in windows.items():
        t = ticks[(ticks >= t0) & (ticks <= t1)]
        assert len(t) > 1000, f"{label}: only {len(t)} ticks in {t1 - t0:.1f} s: the loop stood still"
        gaps[label] = (float(np.max(np.diff(t))), len(t), t1 - t0)

    report = []
    for label in windows:
        gap, n, span = gaps[label]
        report.append(f"{label}: worst tick gap {gap * 1e3:.1f} ms ({n} ticks in {span:.1f} s)")
        for name, (before, peak, held) in memory[label].items():
            report.append(f"    {name:<26} before {before / MB:7.1f} MB  peak +{(peak - before) / MB:6.1f} MB  "
                          f"held +{(held - before) / MB:6.1f} MB")
    for label, a in answers.items():
        if a is not None:
            report.append(f"{label}: {getattr(a, 'error_string', None) or getattr(a, 'message', '')}"[:300])
    text = "\n".join(report)
    print(text)

    r = answers["ExecuteTrajectory, 250,000 points"]
    assert r.error_code == g.ET.Result.INVALID_GOAL and "250000 points" in r.error_string \
        and "at most 200000" in r.error_string, r.error_string
    r = answers["ExecuteTrajectory, 199,999 points"]
    assert r.error_code == g.ET.Result.CANCELED, r.error_string
    r = answers["Reset, 10^7 positions"]
    assert not r.success and "10000000 positions" in r.message, r.message
    r = answers["PlanMotion, 10^7 goal joints"]
    assert not r.success and "goal" in r.message, r.message
    quiet = gaps["no request (the machine's own gaps)"][0]
    bound = max(GAP_BOUND, 3.0 * quiet)
    for label, (gap, _, _) in gaps.items():
        assert gap <= bound, f"{label}: a tick waited {gap * 1e3:.1f} ms (bound {bound * 1e3:.1f} ms)\n{text}"
    for label, per in memory.items():
        for name, (before, peak, held) in per.items():
            assert peak - before <= PEAK_BOUND, f"{label}: {name} grew {(peak - before) / MB:.0f} MB\n{text}"
            assert held - before <= HELD_BOUND, f"{label}: {name} kept {(held - before) / MB:.0f} MB\n{text}"
