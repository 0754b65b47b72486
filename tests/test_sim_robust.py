"""puma_sim under hostile or faulty peers, as real processes: one commander, the lockstep
watchdog, parameters set at run time through the real SetParameters service, start-up
failures and Ctrl-C.

The peers are the test process (``SimClient`` of test_puma_sim_node.py): a
gravity-compensation commander with one id and, as the intruder, a second publisher on
/effort_command with another id that answers every /joint_states with its stamp.
"""
from __future__ import annotations

import signal

import numpy as np
import pytest

from conftest import spin_until
from test_puma_sim_node import MS, PARAMS, Q0, TEST_ID, SimClient, gravity, start_sim  # noqa: F401 (fixture)

INTRUDER = "/intruder#deadbeef"
PUSH = 20.0 * np.eye(6)[1]   # +20 N m on joint 2: what the intruder adds to gravity compensation


def _call(node, srv_type, name, request, timeout=10.0):
    client = node.create_client(srv_type, name)
    try:
        assert client.wait_for_service(timeout_sec=timeout), f"{name} not available"
        fut = client.call_async(request)
        assert spin_until(node, fut.done, timeout), f"{name} call timed out"
        return fut.result()
    finally:
        node.destroy_client(client)


def _release(node):
    from std_srvs.srv import Trigger

    return _call(node, Trigger, "/puma_sim/release", Trigger.Request())


def test_foreign_commander_refused_counted_reported_and_release_reset_free_the_arm(launch, rclpy_node, gravity):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    sim = start_sim(launch, profile="ideal", mode="lockstep", initial_positions=Q0, diagnostics_period=0.2)
    # Free at start-up: read before anyone commands (a commander's own reader can match after
    # its first command has claimed the arm, and a depth-1 latched topic then shows the claim only).
    first = []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    watch = rclpy_node.create_subscription(String, "/puma_sim/commander", lambda m: first.append(m.data), latched)
    assert spin_until(rclpy_node, lambda: first, 10.0), "no /puma_sim/commander message"
    rclpy_node.destroy_subscription(watch)
    assert first[0] == "", f"free at start-up, published before the claim: {first}"
    ours = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    ours.wait_steps(50, proc=sim)
    assert spin_until(rclpy_node, lambda: ours.holders[-1:] == [TEST_ID], 5.0), ours.holders

    intruder = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q) + PUSH, commander_id=INTRUDER)
    n = len(ours.states)
    ours.wait_steps(n + 500, proc=sim)
    q = np.array([s[1] for s in ours.states])
    assert np.max(np.abs(q - np.array(Q0))) < 1e-9, "the arm followed only the claimed commander"
    assert intruder.sent > 100, "the intruder answered the states"
    assert ours.wait_diag(lambda d: d["level"] >= 1 and INTRUDER in d["message"]), ours.diag
    d = ours.diag
    assert d["commander"] == TEST_ID and int(d["foreign_commands"]) > 100 and INTRUDER in d["foreign_ids"], d
    assert f"refused '{INTRUDER}': the arm is held by {TEST_ID}" in sim.output()
    # commands without an id are refused too
    ours.commander_id = ""
    assert ours.wait_diag(lambda d: int(d["anonymous_commands"]) > 0 and "(no id)" in d["message"]), ours.diag
    ours.commander_id = TEST_ID

    # release: our commander stops, the intruder claims the arm and drives it
    ours.commander = None
    spin_until(rclpy_node, lambda: False, 0.2)
    res = _release(rclpy_node)
    assert res.success and TEST_ID in res.message and "released" in res.message, res.message
    assert spin_until(rclpy_node, lambda: ours.holders[-1:] == [INTRUDER], 5.0), ours.holders
    # the free arm ("") is published between the two holders; a depth-1 reader may see it
    # coalesced with the claim that follows it at once
    assert ours.holders[-2] in ("", TEST_ID), ours.holders
    n = len(ours.states)
    ours.wait_steps(n + 100, proc=sim)
    assert ours.states[-1][1][1] - Q0[1] > 1e-3, "the new holder drives the arm"

    # a reset frees it again; our commander claims it back, the intruder is refused
    intruder.commander, ours.commander = None, (lambda q, qd, ns: gravity(q))
    spin_until(rclpy_node, lambda: False, 0.2)
    assert ours.reset(Q0).success
    assert spin_until(rclpy_node, lambda: ours.holders[-1:] == [TEST_ID], 5.0), ours.holders
    assert ours.holders[-2] in ("", INTRUDER), ours.holders


def test_lockstep_watchdog_warns_when_the_commander_is_gone(launch, rclpy_node, gravity):
    sim = start_sim(launch, profile="ideal", mode="lockstep", initial_positions=Q0,
                    diagnostics_period=0.2, lockstep_watchdog_timeout=0.5)
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    client.wait_steps(200, proc=sim)
    assert client.wait_diag(lambda d: d["level"] == 0 and int(d["steps"]) >= 200), client.diag
    client.commander = None      # the controller is gone
    assert client.wait_diag(lambda d: d["level"] == 1 and "WATCHDOG" in d["message"], 5.0), client.diag
    d = client.diag
    assert TEST_ID in d["message"] and d["last_commander"] == TEST_ID and float(d["seconds_without_command"]) > 0.5
    assert "watchdog: no command for" in sim.output() and TEST_ID in sim.output()
    # it never goes back to OK while silent
    for _ in range(5):
        seen = len(client.stamps_seen)
        client.diag = None
        assert client.wait_diag(lambda d: True, 2.0)
        assert client.diag["level"] == 1, client.diag
    assert len(client.stamps_seen) > seen, "the state is still re-published"
    # back: OK again
    client.commander = lambda q, qd, ns: gravity(q)
    client.send(gravity(client.states[-1][1]), client.states[-1][0])
    assert client.wait_diag(lambda d: d["level"] == 0, 5.0), client.diag


def test_realtime_refuses_commands_that_answer_no_recent_state(launch, rclpy_node, gravity):
    sim = start_sim(launch, profile="ideal", mode="realtime", initial_positions=Q0, diagnostics_period=0.2)
    client = SimClient(rclpy_node)
    client.wait_steps(200, proc=sim)     # braked, waiting for a first command; sim time runs
    # answer every state, but stamped 0 s: refused, the arm stays braked where it is
    client.send = (lambda send: lambda effort, stamp_ns, **kw: send(effort, 0, **kw))(client.send)
    client.commander = lambda q, qd, ns: gravity(q) + PUSH
    assert client.wait_diag(lambda d: int(d["stale_commands"]) > 100, 10.0), client.diag
    d = client.diag
    assert d["braking"] == "true" and d["commander"] == "" and d["accepted_commands"] == "0", d
    assert d["level"] >= 1 and "refused" in d["message"], d
    assert np.max(np.abs(client.states[-1][1] - np.array(Q0))) < 1e-12
    assert "refused a command from" in sim.output()


def test_set_parameters_take_effect_or_are_refused_with_the_reason(launch, rclpy_node, gravity):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import DescribeParameters, GetParameters, SetParameters
    from rosgraph_msgs.msg import Clock

    sim = start_sim(launch, profile="ideal", mode="lockstep", initial_positions=Q0,
                    diagnostics_period=0.2, lockstep_watchdog_timeout=60.0)
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    client.wait_steps(100, proc=sim)
    client.commander = None
    spin_until(rclpy_node, lambda: False, 1.0)
    assert client.wait_diag(lambda d: True) and "WATCHDOG" not in client.diag["message"], client.diag

    def set_(name, value):
        v = (ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value) if isinstance(value, float)
             else ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))
        res = _call(rclpy_node, SetParameters, "/puma_sim/set_parameters",
                    SetParameters.Request(parameters=[Parameter(name=name, value=v)]))
        return res.results[0]

    def get(name):
        res = _call(rclpy_node, GetParameters, "/puma_sim/get_parameters", GetParameters.Request(names=[name]))
        return res.values[0]

    # a valid change takes effect: the watchdog speaks after 0.3 s now
    r = set_("lockstep_watchdog_timeout", 0.3)
    assert r.successful, r.reason
    assert client.wait_diag(lambda d: d["level"] == 1 and "WATCHDOG" in d["message"], 5.0), client.diag
    # /clock every step instead of every 10 ms
    client.commander = lambda q, qd, ns: gravity(q)
    assert set_("clock_period", 0.001).successful
    clocks = []
    clock_sub = rclpy_node.create_subscription(
        Clock, "/clock", lambda m: clocks.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec), 100)
    client.send(gravity(client.states[-1][1]), client.states[-1][0])
    assert spin_until(rclpy_node, lambda: len(clocks) >= 50, 10.0)
    steps = np.diff(np.array(clocks[5:50]))
    assert np.all(steps == MS), steps
    rclpy_node.destroy_subscription(clock_sub)

    # invalid values: refused with the reason, the old value stays
    for name, value, words in [("command_timeout", -1.0, "command_timeout"),
                               ("lockstep_watchdog_timeout", float("nan"), "out of range"),
                               ("clock_period", 1.5e-10, "whole number of nanoseconds"),
                               ("diagnostics_period", "often", "type"),
                               ("diagnostics_period", 1e300, "out of range")]:
        r = set_(name, value)
        assert not r.successful and words in r.reason, (name, r.reason)
    assert get("command_timeout").double_value == 0.1
    r = set_("lockstep_republish_period", 1.0 / 30.0)   # any period, not only whole nanoseconds
    assert r.successful, r.reason
    assert get("lockstep_watchdog_timeout").double_value == 0.3
    # read-only: refused, says so
    for name, value in [("dt", 0.002), ("profile", "realistic"), ("mode", "realtime")]:
        r = set_(name, value)
        assert not r.successful and "read-only" in r.reason, (name, r.reason)
    assert get("dt").double_value == 0.001
    d = _call(rclpy_node, DescribeParameters, "/puma_sim/describe_parameters",
              DescribeParameters.Request(names=["dt", "command_timeout", "mode"])).descriptors
    assert d[0].read_only and not d[1].read_only and d[1].floating_point_range[0].from_value == 0.0
    assert "one of lockstep, realtime" in d[2].additional_constraints
    assert sim.alive()


@pytest.mark.parametrize("override, words", [
    ("mode:=bogus", "mode must be one of lockstep, realtime"),
    ("dt:=0.0", "dt"),
    ("initial_positions:=[0.0,0.0,3.0,0.0,0.0,0.0]", "joint_3"),
    ("profile:=heavy", "profile"),
    ("robot:=/nonexistent.yaml", "parameter robot: robot file /nonexistent.yaml: no such file"),
    ("initial_positions:=[0.0,0.0,0.0]", "initial_positions needs 6 values"),
])
def test_a_bad_start_up_value_is_one_fatal_line(launch, override, words):
    sim = launch("puma_sim", "puma_sim", ros_args=["--params-file", str(PARAMS), "-p", override])
    sim.popen.wait(30)
    out = sim.output()
    assert sim.popen.returncode not in (0, None), out
    fatal = [line for line in out.splitlines() if "FATAL" in line]
    assert len(fatal) == 1 and "cannot start" in fatal[0] and words in fatal[0], out
    assert "Traceback" not in out, out


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_sigint_leaves_no_traceback_and_no_fatal_line(launch, rclpy_node, gravity, mode):
    sim = start_sim(launch, profile="realistic", mode=mode, initial_positions=Q0)
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    client.wait_steps(300, proc=sim)
    sim.popen.send_signal(signal.SIGINT)     # while it is being commanded
    sim.popen.wait(10)
    out = sim.output()
    assert sim.popen.returncode == 0, out
    assert "Traceback" not in out and "FATAL" not in out and "Exception" not in out, out
