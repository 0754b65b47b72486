"""The puma_sim node as a real process (install/puma_sim/lib/puma_sim/puma_sim) on a private domain.

The test process is the peer: it answers /joint_states with /effort_command (a
gravity-compensation commander, Pinocchio ``rnea(q, 0, 0)`` on the URDF), reads
/diagnostics, /clock, /robot_description and calls /puma_sim/reset. Nothing asserts
wall-clock speed (rates are printed; the only bound is a loose sanity one).
"""
from __future__ import annotations

import time
from array import array

import numpy as np
import pytest

from conftest import CONFIG, spin_until

PARAMS = CONFIG / "puma_sim.yaml"
NAMES = [f"joint_{i}" for i in range(1, 7)]
Q0 = [0.1, 0.6, -0.9, 0.2, 0.5, -0.3]
MS = 1_000_000
#: the commander id the test's commander sends in header.frame_id (protocol 3 of the contracts)
TEST_ID = "/test_client#0000c0de"


def start_sim(launch, **params):
    """puma_sim with config/puma_sim.yaml, then ``-p key:=value`` overrides (later wins)."""
    ros_args = ["--params-file", str(PARAMS)]
    for key, value in params.items():
        ros_args += ["-p", f"{key}:={value}"]
    return launch("puma_sim", "puma_sim", ros_args=ros_args)


@pytest.fixture(scope="module")
def gravity():
    import pinocchio as pin

    from puma_description import urdf_path

    model = pin.buildModelFromUrdf(str(urdf_path()))
    data = model.createData()
    zero = np.zeros(model.nv)
    return lambda q: pin.rnea(model, data, np.asarray(q, dtype=float), zero, zero).copy()


class SimClient:
    """The test's side of the graph; ``commander(q, qd, stamp_ns) -> tau`` answers each state."""

    def __init__(self, node, commander=None, commander_id=TEST_ID, names=NAMES):
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String

        from minjerk_interfaces.srv import Reset

        self.node = node
        self.commander = commander
        self.commander_id = commander_id
        self.names = list(names)  # the joint names commands carry (the robot's)
        self.state_names = None   # the names of the last /joint_states
        self.holders = []         # every /puma_sim/commander message, in order
        self.states = []          # (stamp_ns, q, qd, tau) of each new stamp, in order
        self.received = 0         # every /joint_states message, re-publications included
        self.stamps_seen = []
        self.diag = None          # latest: {"level": int, "message": str, **values}
        self.clock_ns = None
        self.description = None
        self.sent = 0
        self.JointState = JointState
        self.pub = node.create_publisher(JointState, "/effort_command", 10)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.subs = [
            node.create_subscription(JointState, "/joint_states", self._on_state, 10),
            node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 10),
            node.create_subscription(Clock, "/clock", self._on_clock, 10),
            node.create_subscription(String, "/robot_description", self._on_description, latched),
            node.create_subscription(String, "/puma_sim/commander", lambda m: self.holders.append(m.data), latched),
        ]
        self.reset_client = node.create_client(Reset, "/puma_sim/reset")
        self.Reset = Reset

    def close(self):
        for s in self.subs:
            self.node.destroy_subscription(s)
        self.node.destroy_publisher(self.pub)
        self.node.destroy_client(self.reset_client)

    def _on_state(self, msg):
        s = msg.header.stamp
        ns = s.sec * 1_000_000_000 + s.nanosec
        self.received += 1
        self.state_names = list(msg.name)
        self.stamps_seen.append(ns)
        if not self.states or ns > self.states[-1][0]:
            self.states.append((ns, np.array(msg.position), np.array(msg.velocity), np.array(msg.effort)))
        if self.commander is not None and ns == self.states[-1][0]:
            tau = self.commander(self.states[-1][1], self.states[-1][2], ns)
            if tau is not None:
                self.send(tau, ns)

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name.startswith("puma_sim"):
                d = {kv.key: kv.value for kv in st.values}
                d["level"] = st.level[0] if isinstance(st.level, bytes) else int(st.level)
                d["message"] = st.message
                self.diag = d

    def _on_clock(self, msg):
        self.clock_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec

    def _on_description(self, msg):
        self.description = msg.data

    def send(self, effort, stamp_ns, names=None):
        m = self.JointState()
        m.name = list(self.names if names is None else names)
        m.header.frame_id = self.commander_id
        m.effort = array("d", np.asarray(effort, dtype=float).tobytes())
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self.pub.publish(m)
        self.sent += 1

    def wait_steps(self, n, timeout=30.0, proc=None):
        ok = spin_until(self.node, lambda: len(self.states) >= n or (proc is not None and not proc.alive()),
                        timeout)
        if proc is not None:
            assert proc.alive(), f"puma_sim died:\n{proc.output()[-3000:]}"
        assert ok and len(self.states) >= n, f"only {len(self.states)} of {n} states in {timeout} s"

    def wait_diag(self, predicate, timeout=10.0):
        return spin_until(self.node, lambda: self.diag is not None and predicate(self.diag), timeout)

    def reset(self, positions, timeout=10.0):
        assert self.reset_client.wait_for_service(timeout_sec=timeout), "/puma_sim/reset not available"
        fut = self.reset_client.call_async(self.Reset.Request(positions=[float(x) for x in positions]))
        assert spin_until(self.node, fut.done, timeout), "reset call timed out"
        return fut.result()


def as_array(states):
    return np.array([np.concatenate([[ns], q, qd, tau]) for ns, q, qd, tau in states])


# ---------------------------------------------------------------------------- lockstep


def test_lockstep_gravity_compensation_holds_the_ideal_arm(launch, rclpy_node, gravity):
    sim = start_sim(launch, profile="ideal", mode="lockstep", initial_positions=Q0, diagnostics_period=0.2)
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    t0 = time.monotonic()
    client.wait_steps(501, proc=sim)
    wall = time.monotonic() - t0
    x = as_array(client.states[:501])
    stamps = x[:, 0].astype(np.int64)
    assert np.array_equal(stamps, np.arange(501) * MS), "one step of exactly 1 ms per command"
    q, qd, tau = x[:, 1:7], x[:, 7:13], x[:, 13:19]
    drift = np.max(np.abs(q - np.array(Q0)))
    print(f"\nlockstep ideal: 500 steps held, drift {drift:.2e} rad, max |qd| {np.max(np.abs(qd)):.2e}; "
          f"{wall:.2f} s wall incl. discovery")
    assert drift < 1e-9 and np.max(np.abs(qd)) < 1e-6
    # effort = the torque actually applied = our command in the ideal profile
    for k in (1, 250, 500):
        assert np.allclose(tau[k], gravity(q[k - 1]), rtol=0, atol=1e-12)
    assert spin_until(rclpy_node, lambda: client.description is not None and client.clock_ns is not None
                      and client.clock_ns >= 500 * MS, 5.0)
    assert '<robot name="puma560"' in client.description
    assert client.wait_diag(lambda d: int(d["steps"]) >= 500)
    d = client.diag
    assert d["mode"] == "lockstep" and d["profile"] == "ideal" and d["braking"] == "false"
    assert d["rejected_commands"] == "0" and d["faults"] == "0" and d["level"] == 0, d


def test_lockstep_two_runs_are_bit_identical(launch, rclpy_node, gravity):
    """Same command sequence, two sim processes one after the other: identical /joint_states."""
    wiggle = np.random.default_rng(7).normal(scale=3.0, size=(400, 6))

    def run():
        sim = start_sim(launch, profile="realistic", mode="lockstep", initial_positions=Q0)
        client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q) + wiggle[min(ns // MS, 399)])
        client.wait_steps(301, proc=sim)
        sim.stop()
        client.close()
        return as_array(client.states[:301])

    a, b = run(), run()
    assert a.shape == (301, 19) and np.ptp(a[:, 1:7], axis=0).max() > 1e-4, "the commands move the arm"
    assert a.tobytes() == b.tobytes(), f"max difference {np.max(np.abs(a - b))}"


def test_bad_commands_are_rejected_counted_and_the_sim_keeps_serving(launch, rclpy_node, gravity):
    sim = start_sim(launch, profile="ideal", mode="lockstep", initial_positions=Q0,
                    diagnostics_period=0.2, lockstep_republish_period=0.05)
    client = SimClient(rclpy_node)
    client.wait_steps(1, proc=sim)
    assert client.states[0][0] == 0
    g = gravity(Q0)
    client.send([float("nan")] + list(g[1:]), 0)
    client.send(g[:5], 0)                                     # wrong length
    client.send(g, 0, names=NAMES[:5] + ["joint_7"])           # unknown name
    client.send([0.0, float("inf"), 0, 0, 0, 0], 0, names=[])  # positional, inf
    assert client.wait_diag(lambda d: int(d["rejected_commands"]) >= 4), client.diag
    d = client.diag
    assert (d["rejected_non_finite"], d["rejected_length"], d["rejected_names"]) == ("2", "1", "1")
    assert d["steps"] == "0" and d["level"] == 1 and "rejected" in d["message"], d
    # the state was not stepped: only re-publications of the stamp-0 state, arm where it was
    n = client.received
    assert spin_until(rclpy_node, lambda: client.received >= n + 2, 5.0), "re-published while waiting"
    assert set(client.stamps_seen) == {0} and len(client.states) == 1
    assert np.array_equal(client.states[0][1], np.array(Q0))
    assert "rejected command" in sim.output()
    # still serving: valid commands step it, the arm is held
    client.commander = lambda q, qd, ns: gravity(q)
    client.send(g, 0)
    client.wait_steps(51, proc=sim)
    assert np.max(np.abs(client.states[50][1] - np.array(Q0))) < 1e-9
    assert client.wait_diag(lambda d: int(d["steps"]) >= 50 and d["level"] == 0), client.diag


def test_reset_service_good_and_bad_requests_and_limit_report(launch, rclpy_node, gravity):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    sim = start_sim(launch, profile="ideal", mode="lockstep", initial_positions=Q0, diagnostics_period=0.2)
    announced = []   # /puma_sim/resets: the start-up state, then every reset (issue 21)
    rclpy_node.create_subscription(JointState, "/puma_sim/resets", announced.append, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    client.wait_steps(11, proc=sim)
    target = [0.5, 1.0, -1.2, -0.4, 1.6, 1.5]
    client.commander = None
    spin_until(rclpy_node, lambda: False, 0.2)   # let the in-flight step land
    n, last = len(client.states), client.states[-1][0]
    res = client.reset(target)
    assert res.success, res.message
    assert "at rest" in res.message
    client.wait_steps(n + 1, proc=sim)
    ns, q, qd, _ = client.states[-1]
    assert ns == last + MS, "the reset state has the next stamp"
    assert np.allclose(q, target, rtol=0, atol=1e-12) and np.all(qd == 0)
    assert spin_until(rclpy_node, lambda: len(announced) == 2, 5.0), len(announced)
    start, reset = announced
    assert (start.header.stamp.sec, start.header.stamp.nanosec) == (0, 0) and np.allclose(start.position, Q0)
    assert reset.header.stamp.sec * 10**9 + reset.header.stamp.nanosec == ns and np.allclose(reset.position, target)
    for bad, text in [([0.0] * 5, "6 values"), ([0.0, float("nan"), 0.0, 0.0, 0.0, 0.0], "NaN"),
                      ([0.0, 0.0, 2.0, 0.0, 0.0, 0.0], "joint_3 = 2 not in"), ([], "6 values")]:
        res = client.reset(bad)
        assert not res.success and text in res.message, res.message
    # still serving, from the reset pose, which gravity compensation holds
    n = len(client.states)
    client.commander = lambda q, qd, ns: gravity(q)
    client.send(gravity(target), client.states[-1][0])
    client.wait_steps(n + 20, proc=sim)
    assert np.max(np.abs(client.states[-1][1] - np.array(target))) < 1e-9
    assert client.wait_diag(lambda d: d["resets"] == "1" and d["rejected_resets"] == "4"), client.diag
    assert len(announced) == 2, "a refused reset is not announced"
    # pushed into joint_5's +100 deg stop (0.145 rad away): reported, warned
    client.commander = lambda q, qd, ns: gravity(q) + 5.0 * np.eye(6)[4]
    assert client.wait_diag(lambda d: d["joints_at_limit"] == "joint_5"), client.diag
    assert client.diag["limit_hits"] == "1" and client.diag["level"] == 1, client.diag
    assert abs(client.states[-1][1][4] - np.deg2rad(100.0)) < 1e-3
    assert "joint position limit reached: ['joint_5']" in sim.output()


def test_the_robot_parameter_runs_another_arm(launch, rclpy_node):
    """robot:=panda (7 joints): names, default start, /robot_description and the banner follow the
    robot file; gravity compensation (Pinocchio on robot.pin_model()) holds it; resets need 7 values."""
    import pinocchio as pin

    from puma_description.robot import load_robot
    from puma_sim.plant import default_positions

    robot = load_robot("panda")
    model = robot.pin_model()
    data = model.createData()
    zero = np.zeros(robot.n)

    def gravity(q):
        return pin.rnea(model, data, np.asarray(q, dtype=float), zero, zero).copy()

    sim = start_sim(launch, robot="panda", profile="ideal", mode="lockstep", diagnostics_period=0.2)
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q), names=robot.joint_names)
    client.wait_steps(301, proc=sim)
    assert client.state_names == list(robot.joint_names)
    x = as_array(client.states[:301])
    q = x[:, 1:1 + robot.n]
    assert np.array_equal(q[0], default_positions(robot)), "unset initial_positions: the robot's default"
    assert np.max(np.abs(q - q[0])) < 1e-9, "gravity compensation holds the panda"
    assert spin_until(rclpy_node, lambda: client.description is not None, 5.0)
    assert client.description == robot.urdf_text
    assert robot.describe() in sim.output()
    assert client.wait_diag(lambda d: int(d["steps"]) >= 300 and d["level"] == 0), client.diag
    client.commander = None
    res = client.reset([0.0] * 6)
    assert not res.success and "7 values" in res.message and "panda_joint1" in res.message, res.message


# ---------------------------------------------------------------------------- realtime


def test_realtime_rate_zero_order_hold_and_brake_on_timeout(launch, rclpy_node, gravity):
    sim = start_sim(launch, profile="ideal", mode="realtime", initial_positions=Q0,
                    command_timeout=0.2, diagnostics_period=0.2)
    client = SimClient(rclpy_node, commander=lambda q, qd, ns: gravity(q))
    client.wait_steps(1, proc=sim)
    # publishing rate while commanded, over ~2 s of wall time
    n0, t0 = client.received, time.monotonic()
    spin_until(rclpy_node, lambda: not sim.alive(), 2.0)
    rate = (client.received - n0) / (time.monotonic() - t0)
    assert client.wait_diag(lambda d: d["braking"] == "false" and int(d["accepted_commands"]) > 0), client.diag
    d = client.diag
    print(f"\nrealtime: /joint_states at {rate:.0f} Hz (nominal 1000), realtime_factor {d['realtime_factor']}, "
          f"missing {d['missing_commands']}, late {d['late_commands']}, overruns {d['overruns']} "
          f"of {d['steps']} steps")
    assert rate > 200, "a sane rate"
    assert np.max(np.abs(client.states[-1][1] - np.array(Q0))) < 1e-2, "zero-order hold keeps the arm up"
    # a bad command: rejected and counted, the last good torque stays
    client.send([float("nan")] * 6, client.states[-1][0])
    assert client.wait_diag(lambda d: d["rejected_non_finite"] == "1" and d["braking"] == "false"), client.diag
    # silence: brake after command_timeout, reported, position held
    client.commander = None
    assert client.wait_diag(lambda d: d["braking"] == "true", timeout=5.0), client.diag
    d = client.diag
    assert "no valid command" in d["brake_reason"] and int(d["brake_events"]) == 1 and d["level"] == 1, d
    assert "braking" in sim.output()
    spin_until(rclpy_node, lambda: False, 0.1)
    k = len(client.states)
    spin_until(rclpy_node, lambda: False, 0.4)
    held = np.array([s[1] for s in client.states[k:]])
    assert len(held) > 50, "still publishing while braked"
    assert np.all(held == held[0]) and np.max(np.abs(client.states[-1][2])) < 1e-9, "position held"
    assert np.max(np.abs(held[0] - np.array(Q0))) < 1e-2
