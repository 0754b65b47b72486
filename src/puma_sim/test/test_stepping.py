"""SimStepper (the node's decisions) on the real PyBullet plant, without rclpy."""
import functools
import math

import numpy as np
import pinocchio as pin
import pytest

from puma_description.robot import load_robot
from puma_sim.plant import Plant, load_sim_config
from puma_sim.stepping import (ERROR, OK, WARN, CommandError, CommandValidator, SimStepper, Throttle,
                               dt_to_ns, ns_to_stamp, stamp_to_ns)

ROBOT = load_robot("puma560")
TABLE = ROBOT.table  # the PUMA's own numbers (G, ...), as the tests' oracle
URDF = ROBOT.urdf_path
NAMES = list(TABLE.joint_names)
Q0 = np.array([0.1, 0.6, -0.9, 0.2, 0.5, -0.3])
MS = 1_000_000  # dt = 1 ms in ns
CTRL = "/ct_pid_controller#3f2a9c01"   # the commander id of the tests' controller


class Wall:
    """A settable wall clock, so that timeouts are tested without sleeping."""

    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture
def make():
    plants = []

    def _make(mode="lockstep", profile="ideal", q0=Q0, as_commander=CTRL, **kw):
        """A stepper; ``as_commander``: the id its ``command`` calls carry by default."""
        plant = Plant(ROBOT, load_sim_config(profile=profile), dt=1e-3)
        plants.append(plant)
        plant.reset(q0)
        logs = []
        st = SimStepper(plant, mode, log=lambda lvl, text: logs.append((lvl, text)), **kw)
        st.logs = logs
        if as_commander is not None:
            st.command = functools.partial(st.command, commander=as_commander)
        return st

    yield _make
    for p in plants:
        p.close()


MODEL = pin.buildModelFromUrdf(str(URDF))
DATA = MODEL.createData()


def gravity(q):
    return pin.rnea(MODEL, DATA, np.asarray(q, float), np.zeros(6), np.zeros(6)).copy()


# ---------------------------------------------------------------- small pieces


def test_stamps_are_integer_nanoseconds():
    assert dt_to_ns(1e-3) == MS and dt_to_ns(0.0005) == 500_000
    assert ns_to_stamp(3 * 10**9 + 7) == (3, 7) and stamp_to_ns(3, 7) == 3 * 10**9 + 7
    for bad in (0.0, -1e-3, float("nan"), 1.5e-10):
        with pytest.raises(ValueError, match="dt"):
            dt_to_ns(bad)


def test_validator_orders_by_name_and_refuses_bad_commands():
    v = CommandValidator(NAMES)
    tau = np.arange(6.0)
    assert np.array_equal(v(NAMES, tau), tau)
    assert np.array_equal(v([], tau), tau), "no names: the sim's joint order"
    rev = NAMES[::-1]
    assert np.array_equal(v(rev, tau[::-1]), tau)
    assert np.array_equal(v(rev, tau[::-1]), tau), "cached permutation"
    cases = [
        (NAMES, [1.0, float("nan"), 0, 0, 0, 0], "non_finite", "joint_2"),
        (NAMES, [0, 0, 0, float("inf"), 0, 0], "non_finite", "joint_4"),
        (NAMES, [0.0] * 5, "length", "6 names but 5 efforts"),
        ([], [0.0] * 7, "length", "7 values"),
        (NAMES[:5], [0.0] * 5, "length", "missing \\['joint_6'\\]"),
        (NAMES[:5] + ["elbow"], [0.0] * 6, "names", "unknown joint names \\['elbow'\\]"),
        (NAMES[:5] + ["joint_1"], [0.0] * 6, "names", "duplicate"),
    ]
    for names, eff, reason, text in cases:
        with pytest.raises(CommandError, match=text) as e:
            v(names, eff)
        assert e.value.reason == reason


def test_throttle_counts_what_it_suppresses():
    th = Throttle(2.0)
    assert th("a", 0.0) == 0
    assert th("a", 1.0) is None and th("a", 1.5) is None
    assert th("b", 1.5) == 0, "keys are independent"
    assert th("a", 2.1) == 2


# ---------------------------------------------------------------- lockstep


def test_lockstep_steps_once_per_matching_command(make):
    st = make()
    assert st.stamp_ns == 0 and not st.braking
    q = st.state.q.copy()
    assert st.command(NAMES, gravity(q), 0) is True
    assert st.stamp_ns == MS and st.counters.steps == 1
    # answering the old state again (e.g. a re-published one): ignored, no step
    assert st.command(NAMES, gravity(q), 0) is False
    assert st.command(NAMES, gravity(q), 5 * MS) is False
    assert st.stamp_ns == MS and st.counters.ignored_commands == 2 and st.counters.steps == 1
    for _ in range(499):
        assert st.command(NAMES, gravity(st.state.q), st.stamp_ns)
    assert st.stamp_ns == 500 * MS and st.counters.accepted_commands == 500
    assert np.max(np.abs(st.state.q - Q0)) < 1e-9, "gravity compensation holds the ideal arm"
    assert np.allclose(st.state.tau, gravity(st.state.q), atol=1e-9)


def test_lockstep_rejects_bad_commands_without_stepping(make):
    st = make()
    before = st.state
    bad = [(NAMES, [float("nan")] * 6), (NAMES, [0.0] * 3), (["a", "b", "c", "d", "e", "f"], [0.0] * 6)]
    for names, eff in bad:
        assert st.command(names, eff, 0) is False
    c = st.counters
    assert (c.rejected_non_finite, c.rejected_length, c.rejected_names) == (1, 1, 1)
    assert c.rejected_commands == 3 and c.steps == 0 and st.stamp_ns == 0
    assert np.array_equal(st.state.q, before.q) and np.array_equal(st.plant.state.q, before.q)
    assert all(lvl == WARN for lvl, _ in st.logs) and "not stepped" in st.logs[0][1]
    assert st.command(NAMES, gravity(Q0), 0), "still serving"
    level, message, values = st.diagnostics()
    d = dict(values)
    assert level == WARN and "3 commands rejected" in message
    assert d["rejected_commands"] == "3" and d["rejected_names"] == "1" and d["steps"] == "1"


def test_lockstep_is_deterministic(make):
    rng = np.random.default_rng(3)
    wiggle = rng.normal(scale=2.0, size=(300, 6))

    def run():
        st = make(profile="realistic")
        out = []
        for w in wiggle:
            st.command(NAMES, gravity(st.state.q) + w, st.stamp_ns)
            out.append(np.concatenate([st.state.q, st.state.qd, st.state.tau]))
        return np.array(out)

    a, b = run(), run()
    assert a.tobytes() == b.tobytes()
    assert np.ptp(a[:, 0]) > 0, "the wiggle moves the arm"


def test_a_checked_command_steps_as_a_validated_one(make):
    """command(..., checked=True) (the in-process engine's path) counts and steps as the node's."""
    rng = np.random.default_rng(4)
    wiggle = rng.normal(scale=2.0, size=(200, 6))
    a, b = make(profile="realistic"), make(profile="realistic")
    for w in wiggle:
        tau = gravity(a.state.q) + w
        assert a.command(NAMES, tau.tolist(), a.stamp_ns)
        assert b.command((), tau.copy(), b.stamp_ns, checked=True)
        for x, y in zip(a.state, b.state):
            assert np.array_equal(x, y)
    assert a.counters.as_dict() == b.counters.as_dict() and a.holder == b.holder == CTRL
    # the commander and the stamp are still checked
    assert not b.command((), np.zeros(6), b.stamp_ns - MS, checked=True)
    assert not b.command((), np.zeros(6), b.stamp_ns, commander="/other#00000000", checked=True)
    assert b.counters.ignored_commands == 1 and b.counters.foreign_commands == 1


class FailingPlant:
    """The real plant, whose step() raises once on demand (fault injection)."""

    def __init__(self, plant):
        self._plant = plant
        self.fail_next = False

    def __getattr__(self, name):
        return getattr(self._plant, name)

    def step(self, tau, **kw):
        if self.fail_next:
            self.fail_next = False
            raise RuntimeError("injected")
        return self._plant.step(tau, **kw)


def test_a_plant_exception_brakes_and_the_node_keeps_serving(make):
    base = make()
    plant = FailingPlant(base.plant)
    for mode in ("lockstep", "realtime"):
        logs = []
        st = SimStepper(plant, mode, log=lambda lvl, text: logs.append((lvl, text)))
        st.command = functools.partial(st.command, commander=CTRL)
        wall = 10.0
        st.command(NAMES, gravity(st.state.q), st.stamp_ns, wall)
        if mode == "realtime":
            st.tick(wall)
        plant.fail_next = True
        stamp = st.stamp_ns
        stepped = (st.command(NAMES, gravity(st.state.q), st.stamp_ns, wall) if mode == "lockstep"
                   else st.tick(wall + 1e-3))
        assert stepped and st.stamp_ns == stamp + MS, "a brake step instead"
        assert st.braking and st.brake_reason.startswith("fault") and st.counters.faults == 1
        assert st.counters.brake_steps == 1 and np.max(np.abs(st.state.qd)) < 1e-12
        assert any(lvl == ERROR and "injected" in text for lvl, text in logs)
        assert st.diagnostics(wall)[0] == ERROR
        if mode == "realtime":
            st.tick(wall + 2e-3)
            assert st.braking, "stays braked until a valid command"
        st.command(NAMES, gravity(st.state.q), st.stamp_ns, wall + 3e-3)
        if mode == "realtime":
            st.tick(wall + 3e-3)
        assert not st.braking


# ---------------------------------------------------------------- realtime


def test_realtime_holds_torque_counts_and_brakes_on_timeout(make):
    wall = Wall()
    st = make("realtime", command_timeout=0.05, clock=wall)
    assert st.braking and "first command" in st.brake_reason
    # before any command: ticks brake, the arm does not move
    for _ in range(20):
        wall.t += 1e-3
        assert st.tick()
    assert np.max(np.abs(st.state.q - Q0)) < 1e-12 and st.counters.brake_events == 0
    # commands: released, torque held between commands
    st.command(NAMES, gravity(st.state.q), st.stamp_ns)
    assert not st.braking
    for k in range(30):
        wall.t += 1e-3
        if k % 3 == 0:
            st.command(NAMES, gravity(st.state.q), st.stamp_ns)
        st.tick()
    assert st.counters.missing_commands == 20, "two ticks in three had no fresh command"
    assert st.counters.brake_steps == 20
    # a command for an older state is used but counted late
    st.command(NAMES, gravity(st.state.q), st.stamp_ns - 3 * MS)
    assert st.counters.late_commands == 1
    # bad commands keep the last good torque
    st.command(NAMES, [float("nan")] * 6, st.stamp_ns)
    wall.t += 1e-3
    st.tick()
    assert st.counters.rejected_non_finite == 1 and not st.braking
    assert np.allclose(st.state.tau, gravity(st.state.q), atol=1e-6)
    # silence: after command_timeout the brake engages and holds the position exactly
    for _ in range(60):
        wall.t += 1e-3
        st.tick()
    assert st.braking and st.counters.brake_events == 1 and "no valid command" in st.brake_reason
    assert any(lvl == WARN and "braking" in text for lvl, text in st.logs)
    held = st.state.q.copy()
    for _ in range(200):
        wall.t += 1e-3
        st.tick()
    assert np.array_equal(st.state.q, held) and np.max(np.abs(st.state.qd)) < 1e-12
    level, message, values = st.diagnostics()
    assert level == WARN and "BRAKING" in message and dict(values)["braking"] == "true"
    # a wall-clock gap counts the skipped periods
    wall.t += 5e-3
    st.tick()
    assert st.counters.overruns == 4


def test_realtime_timeout_without_any_command_is_not_an_event(make):
    wall = Wall()
    st = make("realtime", command_timeout=0.01, clock=wall)
    for _ in range(50):
        wall.t += 1e-3
        st.tick()
    assert st.braking and st.counters.brake_events == 0 and st.counters.missing_commands == 0


# ---------------------------------------------------------------- reset, limits


def test_reset_good_and_bad(make):
    for mode in ("lockstep", "realtime"):
        st = make(mode)
        st.command(NAMES, gravity(Q0), st.stamp_ns)
        stamp = st.stamp_ns
        target = [0.5, 1.0, -1.0, 0.3, -0.4, 2.0]
        ok, msg = st.reset(target)
        assert ok and "at rest" in msg
        assert np.allclose(st.state.q, target) and np.all(st.state.qd == 0)
        assert st.stamp_ns == stamp + MS, "the reset state has the next stamp"
        assert math.isclose(st.plant.state.t, st.stamp_ns / 1e9)
        if mode == "lockstep":
            assert not st.command(NAMES, gravity(Q0), stamp), "a command for the old state is ignored"
        else:
            assert st.braking, "realtime: braked at the new pose until the next command"
        for bad, text in [([0.0] * 5, "6 values"), ([0.0, float("nan"), 0, 0, 0, 0], "joint_2"),
                          ([0.0, 0.0, 0.0, 0.0, 3.0, 0.0], "joint_5 = 3 not in"), ("abc", "numbers")]:
            ok, msg = st.reset(bad)
            assert not ok and text in msg, msg
        assert np.allclose(st.state.q, target), "a refused reset changes nothing"
        assert st.counters.resets == 1 and st.counters.rejected_resets == 4


def test_limit_hits_are_counted_and_reported(make):
    st = make(q0=[0.0, 0.6, -0.9, 0.0, 1.6, 0.0])
    push = 5.0 * np.eye(6)[4]   # drive joint_5 into its +100 deg stop
    for _ in range(400):
        st.command(NAMES, gravity(st.state.q) + push, st.stamp_ns)
        if st.counters.limit_hits:
            break
    assert st.counters.limit_hits == 1 and st.at_limit() == ["joint_5"]
    assert any(lvl == WARN and "joint_5" in text for lvl, text in st.logs)
    level, message, values = st.diagnostics()
    assert level == WARN and "joint_5" in message and dict(values)["joints_at_limit"] == "joint_5"
    for _ in range(20):  # staying at the limit is one hit
        st.command(NAMES, gravity(st.state.q) + push, st.stamp_ns)
    assert st.counters.limit_hits == 1


def test_diagnostics_ok_when_quiet(make):
    st = make()
    for _ in range(10):
        st.command(NAMES, gravity(st.state.q), st.stamp_ns)
    st.diagnostics(1.0)
    level, message, values = st.diagnostics(2.0)
    d = dict(values)
    assert level == OK and message.startswith("lockstep, 10 steps")
    assert d["mode"] == "lockstep" and d["profile"] == "ideal" and d["braking"] == "false"
    assert d["sim_time"] == "0.010000000" and d["realtime_factor"] == "0.000"


# ---------------------------------------------------------------- one commander, watchdog

INTRUDER = "/intruder#deadbeef"


def test_first_commander_claims_and_the_arm_follows_only_it(make):
    st = make(as_commander=None)
    assert st.holder == ""
    push = 20.0 * np.eye(6)[1]
    # no id: refused, counted, no claim, no step
    assert st.command(NAMES, gravity(Q0), 0) is False
    assert st.holder == "" and st.counters.anonymous_commands == 1 and st.stamp_ns == 0
    # a command for another state does not claim either
    assert st.command(NAMES, gravity(Q0), 7 * MS, commander=INTRUDER) is False and st.holder == ""
    assert st.command(NAMES, gravity(Q0), 0, commander=CTRL) is True
    assert st.holder == CTRL and st.counters.claims == 1
    for _ in range(300):
        # the intruder answers every state first, with its stamp, pushing joint 2
        assert st.command(NAMES, gravity(st.state.q) + push, st.stamp_ns, commander=INTRUDER) is False
        assert st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL) is True
    assert np.max(np.abs(st.state.q - Q0)) < 1e-9, "the arm followed only its commander"
    assert st.counters.foreign_commands == 300 and st.foreign_ids == {"": 1, INTRUDER: 300}
    assert any(lvl == WARN and INTRUDER in text and CTRL in text for lvl, text in st.logs)
    level, message, values = st.diagnostics()
    d = dict(values)
    assert level == WARN and INTRUDER in message and "held by " + CTRL in message, message
    assert d["commander"] == CTRL and d["foreign_commands"] == "300" and f"{INTRUDER}:300" in d["foreign_ids"]
    # the next report without intruders is OK again, the counts stay
    st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL)
    level, message, values = st.diagnostics()
    assert level == OK and dict(values)["foreign_commands"] == "300", message


@pytest.mark.parametrize("free", ["release", "reset"])
def test_release_or_reset_frees_the_arm_for_the_next_commander(make, free):
    st = make(as_commander=None)
    st.command(NAMES, gravity(Q0), 0, commander=CTRL)
    ok, msg = st.release() if free == "release" else st.reset(Q0)
    assert ok and st.holder == "" and st.last_commander == CTRL and st.counters.releases == 1, msg
    push = 20.0 * np.eye(6)[1]
    for _ in range(100):
        st.command(NAMES, gravity(st.state.q) + push, st.stamp_ns, commander=INTRUDER)
    assert st.holder == INTRUDER and st.counters.claims == 2
    assert st.state.q[1] - Q0[1] > 1e-3, "the new holder drives the arm"
    assert st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL) is False
    assert st.counters.foreign_commands == 1
    assert st.release() == (True, f"{INTRUDER} released the arm (release); the next valid command claims it")
    assert st.release() == (True, "the arm was free")


def test_realtime_refuses_stale_and_future_stamps(make):
    wall = Wall()
    st = make("realtime", clock=wall, command_max_age=0.01, as_commander=None)
    for _ in range(100):
        wall.t += 1e-3
        st.tick()
    assert st.stamp_ns == 100 * MS
    # stamped 0 s (not answering a recent state), or ahead of the current state: refused, no claim
    for stamp in (0, 50 * MS, 101 * MS):
        st.command(NAMES, gravity(Q0), stamp, commander=INTRUDER)
    assert st.counters.stale_commands == 3 and st.holder == "" and st.braking
    assert any(lvl == WARN and "stamped 0.000000000 s" in text for lvl, text in st.logs)
    # within command_max_age: applied (late), claims
    st.command(NAMES, gravity(Q0), 95 * MS, commander=CTRL)
    assert st.holder == CTRL and not st.braking and st.counters.late_commands == 1
    level, message, _ = st.diagnostics()
    assert level == WARN and "refused" in message, message


def test_lockstep_watchdog_speaks_and_names_the_last_commander(make):
    wall = Wall()
    st = make(clock=wall, watchdog_timeout=0.5, as_commander=None)
    assert st.diagnostics()[0] == OK, "just started"
    wall.t += 0.6
    assert st.watchdog() is True
    level, message, values = st.diagnostics()
    assert level == WARN and "no commander has come" in message, message
    st.command(NAMES, gravity(st.state.q), st.stamp_ns)          # no id: refused
    assert "only refused ones, from (no id)" in st.diagnostics()[1]
    for _ in range(10):
        st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL)
        wall.t += 1e-3
    assert st.watchdog() is False and st.diagnostics()[0] == OK
    wall.t += 0.4
    assert st.diagnostics()[0] == OK, "not yet"
    wall.t += 0.2
    st.logs.clear()
    assert st.watchdog() and st.watchdog(), "silent"
    assert [text for lvl, text in st.logs if lvl == WARN] == [
        f"watchdog: no command for 0.6 s from {CTRL} (holds the arm): is it gone? sim time stands still at 0.010 s"
    ], "said once per silence"
    level, message, values = st.diagnostics()
    assert level == WARN and CTRL in message and float(dict(values)["seconds_without_command"]) > 0.5
    # commands again: OK; foreign commands do not feed the watchdog
    st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL)
    level, message, _ = st.diagnostics()
    assert level == OK, message
    wall.t += 0.6
    st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=INTRUDER)
    assert st.watchdog()
    # realtime has its brake instead
    assert make("realtime", clock=wall, watchdog_timeout=0.5).watchdog(wall.t + 10) is False


# ---------------------------------------------------------------- the claim is bound to the writer

HOLDER_W = ("/ct_pid_controller", "01" * 16)
COPIER_W = ("/hostile", "02" * 16)


def _bound(make, mode="lockstep", **kw):
    """A stepper whose arm the controller's writer claimed, sequence number 5000 (it ran a while)."""
    st = make(mode, as_commander=None, **kw)
    st.graph([HOLDER_W])
    assert st.command(NAMES, gravity(Q0), st.stamp_ns, commander=CTRL, seq=5000, writers=1) is (st.lockstep)
    assert st.holder == CTRL and st.holder_gid == HOLDER_W[1] and st.holder_node == HOLDER_W[0]
    return st


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_copied_id_from_another_writer_is_refused_named_and_never_applied(make, mode):
    wall = Wall()
    st = _bound(make, mode, clock=wall)
    st.graph([HOLDER_W, COPIER_W])  # the copier's writer matched: the node re-reads the graph
    seq, push = 5000, 150.0 * np.eye(6)[1]
    for k in range(300):
        wall.t += 0.001
        # the copier answers every state first, with the holder's id and its stamp: its own
        # writer's numbers start at 1
        st.command(NAMES, gravity(st.state.q) + push, st.stamp_ns, commander=CTRL, seq=k + 1, writers=2)
        seq += 1
        st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL, seq=seq, writers=2)
        if not st.lockstep:
            st.tick(wall.t)
    assert np.max(np.abs(st.state.q - Q0)) < 1e-6, "the arm followed only the holder's writer"
    assert st.counters.copied_commands == 300 and st.counters.hijack_holds == 0 and not st.braking
    assert st.counters.accepted_commands == 301
    level, message, values = st.diagnostics(wall.t)
    d = dict(values)
    assert level == ERROR and COPIER_W[0] in message and COPIER_W[1] in message, message
    assert d["intruders"] == f"{COPIER_W[0]} {COPIER_W[1]}:300" and d["holder_writer"].endswith(HOLDER_W[1])
    assert any(lvl == ERROR and "holder's id" in text and COPIER_W[1] in text for lvl, text in st.logs)
    # the next report without copies is OK again
    seq += 1
    st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL, seq=seq, writers=2)
    assert st.diagnostics(wall.t + 0.001)[0] == OK


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_sequence_number_seen_twice_holds_the_arm_until_the_holder_writes_alone(make, mode):
    wall = Wall()
    st = _bound(make, mode, clock=wall)
    st.graph([HOLDER_W, COPIER_W])
    # the copier numbered its writer up to the holder's head before it matched, and won the race
    assert st.command(NAMES, gravity(Q0), st.stamp_ns, commander=CTRL, seq=5001, writers=2) is st.lockstep
    stamp = st.stamp_ns
    # the holder's own 5001 comes next: one of the two was not the holder's -> hold, apply nothing
    assert st.command(NAMES, gravity(Q0), stamp, commander=CTRL, seq=5001, writers=2) is False
    assert st.hijack and st.counters.hijack_holds == 1
    for k in range(50):  # neither writer moves the arm while held
        st.command(NAMES, gravity(Q0) + 150.0, st.stamp_ns, commander=CTRL, seq=5002 + k, writers=2)
        if not st.lockstep:
            wall.t += 0.001
            st.tick(wall.t)
    if st.lockstep:
        assert st.stamp_ns == stamp, "lockstep: sim time stands still"
    else:
        assert st.braking and st.brake_reason.startswith("hijack")
    level, message, _ = st.diagnostics(wall.t)
    assert level == ERROR and "HOLDING" in message and COPIER_W[1] in message, message
    # the copier's writer leaves: the holder's next command re-synchronises and is applied
    st.graph([HOLDER_W])
    assert not st.hijack
    st.command(NAMES, gravity(st.state.q), st.stamp_ns, commander=CTRL, seq=6000, writers=1)
    assert st.counters.accepted_commands == 3 and not st.braking


def test_a_gap_is_the_holders_only_while_it_writes_alone_and_an_unbound_claim_keeps_its_sequence(make):
    st = _bound(make)
    # alone on the topic: a gap forward is samples lost on the way, applied
    assert st.command(NAMES, gravity(Q0), st.stamp_ns, commander=CTRL, seq=5010, writers=1) is True
    # another writer present: a gap cannot be told apart -> hold
    st.graph([HOLDER_W, COPIER_W])
    assert st.command(NAMES, gravity(Q0), st.stamp_ns, commander=CTRL, seq=5020, writers=2) is False
    assert st.hijack and "gap" in st.hijack
    # a release frees the arm (and ends the hold)
    st.release()
    assert not st.hijack and st.holder == ""
    # two writers, the id names neither node: claimed, bound to the sequence only
    assert st.command(NAMES, gravity(Q0), st.stamp_ns, commander="/someone#00000001", seq=7, writers=2)
    assert st.holder == "/someone#00000001" and st.holder_gid == "" and st.counters.unbound_claims == 1
    assert not st.command(NAMES, gravity(Q0), st.stamp_ns, commander="/someone#00000001", seq=9, writers=2)
    assert st.hijack
