"""Issue 21, item 1: the arm cannot be hijacked by copying the commander id.

A real bringup of three processes (puma_sim, ct_pid_controller, and a hostile process
started as its own process by this file, ``python tests/test_hijack.py hostile ...``), the
test process as the observer. The hostile process reads /puma_sim/commander, copies the
holder's id into ``header.frame_id`` and publishes /effort_command on the holder's topic,
stamped like the latest /joint_states, 150 N m on joint 2 (what the adversarial run did).
While it runs the controller first holds the arm, then moves it. Asserted: no hostile
command is applied (the arm moves as much as it does without the hostile process:
max |q - q_hold| while holding, the tracking error while moving), the sim's /diagnostics
at ERROR name the hostile node and its writer's GID, the controller's goal succeeds. The
numbers are printed (``-s``) for the README.

With ``flood`` the hostile process publishes as fast as it can, so that its writer's
sequence numbers catch up with the holder's: the sim cannot tell the two apart any more
and holds the arm (sim time stands still); the arm does not move, the controller's goal
ends with the reason, and when the hostile process is gone the controller holds the arm
again.
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

HOSTILE_NODE = "hostile"
PUSH = 150.0          # N m on joint 2, as in the adversarial run


def hostile(mode: str, count: int) -> int:
    """The hostile process: copy the holder's id, answer the states with it (``answer``), or
    publish as fast as it can (``flood``), or send fuzzed commands (``fuzz``). Prints its count."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from minjerk_common import names as N

    rclpy.init()
    node = rclpy.create_node(HOSTILE_NODE)
    holder, latest = [], []
    node.create_subscription(String, N.SIM_COMMANDER, lambda m: holder.append(m.data), QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    node.create_subscription(JointState, N.JOINT_STATES, latest.append, 1)
    pub = node.create_publisher(JointState, N.EFFORT_COMMAND, 10)
    ex = rclpy.executors.SingleThreadedExecutor()
    ex.add_node(node)
    while not (holder and holder[-1] and latest):
        ex.spin_once(timeout_sec=0.05)
    names = list(latest[-1].name)
    rng = np.random.default_rng(21)
    sent, answered = 0, None
    deadline = time.monotonic() + 60.0
    while sent < count and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.0 if mode == "flood" else 0.002)
        state = latest[-1]
        if mode == "answer" and state.header.stamp == answered:
            continue
        answered = state.header.stamp
        m = JointState(name=names)
        m.header.stamp = state.header.stamp
        m.header.frame_id = holder[-1]
        effort = np.zeros(len(names))
        effort[1] = PUSH
        if mode == "fuzz":   # everything a copier could vary: values, names, stamps
            k = sent % 6
            effort = rng.uniform(-1e3, 1e3, len(names))
            if k == 1:
                effort[rng.integers(len(names))] = rng.choice([np.nan, np.inf, -np.inf])
            elif k == 2:
                m.name = list(rng.permutation(names))
            elif k == 3:
                m.header.stamp.sec += int(rng.integers(-3, 3))
            elif k == 4:
                m.name = []
            elif k == 5:
                m.name = names[:-1] + ["joint_x"]
        m.effort = effort.tolist()
        pub.publish(m)
        sent += 1
    print(f"hostile: sent {sent} commands as {holder[-1]}", flush=True)
    time.sleep(0.5)   # let the last ones arrive before the writer leaves
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == "__main__" and sys.argv[1:2] == ["hostile"]:
    sys.exit(hostile(sys.argv[2], int(sys.argv[3])))

import pytest  # noqa: E402 - the hostile process above needs none of the test machinery

from conftest import Proc, spin_until  # noqa: E402
from test_action import Q0, arm, planned, trajectory_msg  # noqa: E402,F401 - the arm fixture


def start_hostile(mode: str, count: int) -> Proc:
    return Proc([sys.executable, __file__, "hostile", mode, str(count)], dict(os.environ), f"hostile-{mode}")


class Watch:
    """The sim's /diagnostics and every /joint_states, as the test process sees them."""

    def __init__(self, node):
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState

        from minjerk_common import names as N

        self.node = node
        self.sim_diag = []
        self.ctl_diag = []
        self.states = []
        node.create_subscription(DiagnosticArray, N.DIAGNOSTICS, self._diag, 100)
        node.create_subscription(JointState, N.JOINT_STATES, self.states.append, 10000)

    def _diag(self, arr):
        for s in arr.status:
            d = {"level": int.from_bytes(s.level, "little") if isinstance(s.level, bytes) else int(s.level),
                 "message": s.message, **{kv.key: kv.value for kv in s.values}}
            (self.sim_diag if "simulator" in s.name else self.ctl_diag).append(d)

    def q_since(self, k: int) -> np.ndarray:
        return np.array([s.position for s in self.states[k:]])


def hostile_gid(node) -> str:
    from minjerk_common import names as N

    gids = [bytes(i.endpoint_gid).hex() for i in node.get_publishers_info_by_topic(N.EFFORT_COMMAND)
            if i.node_name == HOSTILE_NODE]
    return gids[0] if len(gids) == 1 else ""


def test_a_copied_id_drives_nothing_while_the_controller_holds_and_moves_the_arm(arm, rclpy_node):
    c = arm("ideal")
    w = Watch(rclpy_node)
    # the holder's own level: the arm held for a while, no hostile process
    spin_until(rclpy_node, lambda: len(w.states) > 1500, 20)
    q_base = w.q_since(0)
    base = float(np.max(np.abs(q_base - q_base[0])))
    k0 = len(w.states)
    host = start_hostile("answer", 4000)
    c.procs.append(host)
    gid = []
    c.wait(lambda: gid or gid.extend(filter(None, [hostile_gid(rclpy_node)])), 30, "the hostile writer")
    c.wait(lambda: any(d["level"] == 2 and HOSTILE_NODE in d["message"] for d in w.sim_diag), 30,
           "the sim's ERROR naming the hostile node")
    k_hold = len(w.states)
    spin_until(rclpy_node, lambda: len(w.states) > k_hold + 1000, 20)
    q_hold = w.q_since(k0)
    held = float(np.max(np.abs(q_hold - q_hold[0])))
    # now move the arm while the hostile process keeps answering every state with the holder's id
    q_now = np.array(w.states[-1].position)
    gh = c.send(trajectory_msg(planned(q_now, q_now + 0.3, duration=2.0)))
    res = c.result(gh).result
    assert res.error_code == res.SUCCESSFUL, res.error_string
    moving = float(max(res.summary.max_abs_error))
    host.popen.wait(60)
    c.procs.remove(host)
    out = host.output()
    sent = int(out.split("sent ")[1].split()[0]) if "sent " in out else 0
    assert sent >= 2000, out
    # every copy is counted (the report comes once a second)
    c.wait(lambda: int(w.sim_diag[-1]["copied_commands"]) >= sent, 10, "the last copies counted")
    err = [d for d in w.sim_diag if d["level"] == 2 and HOSTILE_NODE in d["message"]]
    last = w.sim_diag[-1]
    print(f"\nhijack (answer): {sent} copied commands, {last['copied_commands']} refused as copies, "
          f"{last['hijack_holds']} holds; max|q - q_hold| {held:.3g} rad under attack vs {base:.3g} rad "
          f"without; moving: max|e| {moving:.3g} rad; ERROR: {err[0]['message']}")
    assert held <= max(10 * base, 1e-6), (held, base)   # the holder's level, not 150 N m (rad, not mrad)
    assert moving < 1e-3, moving
    assert int(last["copied_commands"]) == sent and last["hijack_holds"] == "0", last
    assert gid[0] in err[0]["message"] and gid[0] in last["intruders"], (gid, err[0]["message"])
    assert last["commander"].startswith("/ct_pid_controller#"), last
    assert int(last["accepted_commands"]) > 3000
    assert "holder's id" in c.sim.output() and gid[0] in c.sim.output()


def test_a_flood_that_catches_up_with_the_holders_numbers_holds_the_arm_and_never_moves_it(arm, rclpy_node):
    c = arm("ideal")
    w = Watch(rclpy_node)
    spin_until(rclpy_node, lambda: len(w.states) > 500, 20)
    q_now = np.array(w.states[-1].position)
    gh = c.send(trajectory_msg(planned(q_now, q_now + 0.3, duration=3.0)))
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.2, 30, "the motion")
    k0 = len(w.states)
    host = start_hostile("flood", 30000)
    c.wait(lambda: any("HOLDING" in d["message"] for d in w.sim_diag), 60, "the sim holding the arm")
    # held: sim time stands still (the lockstep sim re-publishes the state it holds)
    t_held = c.now_ns
    spin_until(rclpy_node, lambda: False, 1.0)
    assert c.now_ns == t_held, "no step while held"
    assert not gh.result_future.done(), "the goal waits with the arm (sim time stands still)"
    host.popen.wait(90)
    out = host.output()
    # the hostile writer is gone: the hold ends, the holder's commands resume, the goal ends well
    c.wait(lambda: w.sim_diag and w.sim_diag[-1]["hijack"] == "", 30, "the hold to end")
    res = c.result(gh, 60).result
    assert res.error_code == res.SUCCESSFUL, res.error_string
    q = w.q_since(k0)
    step = float(np.max(np.abs(np.diff(q, axis=0))))
    last = w.sim_diag[-1]
    print(f"\nhijack (flood): {out.strip()}; holds {last['hijack_holds']}, copies refused "
          f"{last['copied_commands']}; largest step of any joint {step:.3g} rad; goal: max|e| "
          f"{max(res.summary.max_abs_error):.3g} rad")
    assert int(last["hijack_holds"]) >= 1 and int(last["copied_commands"]) > 0, last
    assert step < 1e-3, "no step of 150 N m"    # the goal's own steps are ~1e-4 rad
    assert max(res.summary.max_abs_error) < 1e-3
