"""ROS-free logic of the ``puma_sim`` node: commands, stepping, braking, counters.

``SimStepper`` owns a ``Plant`` and decides, for every ``/effort_command`` and
every realtime tick, whether and how the plant steps. The node (``node.py``)
only converts messages and calls it; everything here imports and tests
without rclpy (``test/test_stepping.py``).

Sim time is an integer number of nanoseconds, ``stamp_ns``, advanced by
``dt_ns = round(dt * 1e9)`` per step, so that lockstep stamps match exactly
(no float round-off between the sim's stamp and the controller's echo).

Modes
-----
``lockstep``
    The state with stamp ``t_k`` waits for one command stamped ``t_k``; a valid
    one is applied for one step (``stamp_ns`` becomes ``t_{k+1}``); a command
    stamped for another state is ignored (``ignored_commands``); an invalid one
    is rejected. Without commands nothing steps: sim time stands still and the
    arm stays where it is (no brake needed).
``realtime``
    ``tick(now)`` is called by a wall-clock timer at 1/dt; each tick steps once
    with the latest valid torque held (zero-order hold). A tick with no fresh
    command since the previous one counts as ``missing_commands``; a command
    answering an older state than the latest published one, but no older than
    ``command_max_age`` s of sim time, is used and counts as ``late_commands``;
    one older than that (e.g. stamped 0 s), or stamped ahead of the current
    state, is refused (``stale_commands``); wall-clock gaps of more than 1.5 dt between ticks count
    the skipped periods as ``overruns``. The arm is braked (``Plant.brake()``,
    position held) before the first command, after a reset until the next
    command, and when no valid command came for ``command_timeout`` s; a valid
    command releases the brake.

In both modes an exception from the plant while stepping is caught, counted
(``faults``) and answered with a brake step; the brake stays on until the next
valid command.

One commander
-------------
Every command carries its sender's id (``header.frame_id``, e.g.
``/ct_pid_controller#3f2a9c01``). The arm is free at start-up, after a reset and
after ``release()``; the first command the sim would apply (valid values, and the
stamp of the current state: lockstep exactly, realtime within
``command_max_age``) claims it for its id. From then on commands with another id,
or with no id, are refused (``foreign_commands`` / ``anonymous_commands``, by id in
``foreign_ids``), logged (throttled) and reported at WARN in the next
diagnostics, naming the ids. ``holder`` is the id in force ("" = free); the node
publishes it whenever it changes. This keeps a second, honest-but-wrong commander
(a forgotten script, a second controller) off the arm and makes it visible.

The claim is bound to the writer, not to the string (the id is public: the node
publishes it). The node tells the stepper what the graph knows about the writers
of the command topic (``graph(writers)``: (node, GID) pairs, refreshed whenever the
number of matched writers changes, never per command) and, per command, the
writer's publication sequence number and the number of matched writers (both come
with the message, no graph query). At the claim the writer is identified (the only
writer of the topic, or the one writer whose node the id names) and its GID becomes
``holder_gid``; when it cannot be (``unbound_claims``, WARN) the claim is bound to the
sequence alone (no gap allowed, no writer to name). From then on a
command with the holder's id is applied only if it continues the holder writer's
sequence (``seq == last + 1``; a gap forward only while that writer is the topic's
only one, e.g. samples a slow reader lost). A command with the holder's id whose
sequence number lies far behind (more than ``SEQ_WINDOW``) is another writer's copy:
refused, counted (``copied_commands``), logged and reported at ERROR with the
other writers' nodes and GIDs (``intruders``). A number at or just behind the
head (a number seen twice) or a gap while other writers are on the topic cannot be
told apart from the holder's: the stepper **holds** (``hijack``, counted in
``hijack_holds``): no command is applied (lockstep: sim time stands still;
realtime: the brake holds the position) until the graph shows the holder's writer
as the only one again, a release or a reset. No copied command is ever applied;
at worst the arm stands still. Commands given without a sequence number (the
in-process engine) skip this check.

Watchdog
--------
In lockstep the sim waits for commands forever (sim time stands still). When no
command was applied for ``watchdog_timeout`` s of wall time (the commander is
gone, or never came), ``diagnostics()`` is WARN and names the last commander, and
``watchdog(now)`` logs it once per silence.
"""
from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, fields

import numpy as np

from minjerk_common.quoting import quote_items

MODES = ("lockstep", "realtime")
REJECT_REASONS = ("non_finite", "length", "names")
NS = 1_000_000_000
#: a holder-id command whose sequence number lies this far or farther behind the holder's is
#: another writer's copy; nearer it could be the holder's own (a number seen twice): hold
SEQ_WINDOW = 64

# Diagnostic levels (diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR).
OK, WARN, ERROR = 0, 1, 2


def dt_to_ns(dt: float) -> int:
    """``dt`` (s) as an integer number of nanoseconds; refuses a dt that is not a whole ns."""
    if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    ns = round(dt * 1e9)
    if ns < 1 or abs(ns - dt * 1e9) > 1e-3:
        raise ValueError(f"dt = {dt!r} s is not a whole number of nanoseconds (stamps are integer ns)")
    return int(ns)


def ns_to_stamp(ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time."""
    return divmod(int(ns), NS)


def stamp_to_ns(sec: int, nanosec: int) -> int:
    return int(sec) * NS + int(nanosec)


class CommandError(ValueError):
    """A command the sim refuses; ``reason`` is one of ``REJECT_REASONS``."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


class CommandValidator:
    """Turns (names, efforts) of a command into the torque vector in plant joint order.

    ``names`` empty: ``efforts`` are in the plant's joint order. Otherwise every
    plant joint must appear exactly once, in any order, with one effort each.
    Raises ``CommandError`` (reason ``length``, ``names`` or ``non_finite``).
    The name-to-index permutation of the last name list is cached.
    """

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self.n = len(self.joint_names)
        self._index = {name: i for i, name in enumerate(self.joint_names)}
        self._last_names: list | None = None
        self._last_perm: np.ndarray | None = None

    def _perm(self, names) -> np.ndarray:
        if self._last_names is not None and names == self._last_names:
            return self._last_perm
        unknown = [x for x in names if x not in self._index]
        if unknown:
            raise CommandError("names", f"unknown joint names {quote_items(unknown)}; the sim's joints are "
                                        f"{list(self.joint_names)}")
        if len(set(names)) != len(names):
            dup = sorted(x for x, k in Counter(names).items() if k > 1)  # linear: a command may name 10^6
            raise CommandError("names", f"duplicate joint names {quote_items(dup)}")
        if len(names) != self.n:
            missing = [x for x in self.joint_names if x not in names]
            raise CommandError("length", f"{len(names)} joints named, missing {missing}; a command "
                                         f"sets all {self.n} joints")
        perm = np.array([self._index[x] for x in names], dtype=np.intp)
        self._last_names, self._last_perm = list(names), perm
        return perm

    def __call__(self, names, efforts) -> np.ndarray:
        try:
            e = np.array(efforts, dtype=float)
        except (TypeError, ValueError):
            raise CommandError("non_finite", f"effort is not numeric: {efforts!r}") from None
        if e.ndim != 1:
            raise CommandError("length", f"effort must be a flat list, got shape {e.shape}")
        if len(names) == 0:
            if e.size != self.n:
                raise CommandError("length", f"effort has {e.size} values and no names; need {self.n} "
                                             f"({', '.join(self.joint_names)})")
            tau = e
        else:
            if len(names) != e.size:
                raise CommandError("length", f"{len(names)} names but {e.size} efforts")
            perm = self._perm(names)
            tau = np.empty(self.n)
            tau[perm] = e
        # a sum of finite values is finite unless it overflows: then look element by element
        if not math.isfinite(sum(tau.tolist())) and not np.isfinite(tau).all():
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(tau))]
            raise CommandError("non_finite", f"effort must be finite; NaN/inf at {bad}")
        return tau


class Throttle:
    """At most one message per ``key`` every ``period`` s; counts what it suppressed."""

    def __init__(self, period: float):
        self.period = float(period)
        self._last: dict = {}
        self._suppressed: dict = {}

    def __call__(self, key, now: float):
        """``None`` to stay quiet, else the number of messages suppressed since the last one."""
        last = self._last.get(key)
        if last is not None and now - last < self.period:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return None
        self._last[key] = now
        return self._suppressed.pop(key, 0)


@dataclass
class Counters:
    """Everything the node reports on /diagnostics (cumulative since start)."""

    steps: int = 0                  # plant steps (commanded + braked)
    brake_steps: int = 0            # of which braked
    accepted_commands: int = 0      # valid commands (lockstep: applied)
    rejected_non_finite: int = 0
    rejected_length: int = 0
    rejected_names: int = 0
    ignored_commands: int = 0       # lockstep: valid, but stamped for another state
    late_commands: int = 0          # realtime: answering an older state than the latest published
    missing_commands: int = 0       # realtime: ticks without a fresh command (torque held)
    overruns: int = 0               # realtime: timer periods skipped (wall clock)
    brake_events: int = 0           # times the brake engaged
    limit_hits: int = 0             # joint arrivals at a position limit
    faults: int = 0                 # exceptions caught while handling a command or a tick
    resets: int = 0
    rejected_resets: int = 0
    foreign_commands: int = 0       # refused: another commander holds the arm
    anonymous_commands: int = 0     # refused: no commander id (empty header.frame_id)
    stale_commands: int = 0         # realtime, refused: stamp older than command_max_age, or ahead
    claims: int = 0                 # times a commander claimed the arm
    releases: int = 0               # times the arm was freed (release or reset) while held
    copied_commands: int = 0        # refused: the holder's id from another writer (sequence far behind)
    hijack_holds: int = 0           # times the arm was held: a holder-id command not told apart
    unbound_claims: int = 0         # claims whose writer the graph could not identify (sequence-bound only)

    @property
    def rejected_commands(self) -> int:
        return self.rejected_non_finite + self.rejected_length + self.rejected_names

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["rejected_commands"] = self.rejected_commands
        return d


def _log_nothing(level: int, text: str) -> None:
    pass


@dataclass
class _Window:
    wall: float
    stamp_ns: int
    rejected: int
    limit_hits: int
    faults: int
    refused: int


class SimStepper:
    """The simulator's decisions, without ROS: see the module docstring.

    ``log(level, text)`` receives throttled messages (levels ``OK``/``WARN``/``ERROR``
    mean info/warn/error). ``clock`` is the wall clock used when a method is not
    given ``now`` (monotonic seconds).
    """

    def __init__(self, plant, mode: str = "lockstep", *, command_timeout: float = 0.1,
                 command_max_age: float = 0.05, watchdog_timeout: float = 1.0,
                 log=None, throttle_period: float = 2.0, clock=time.monotonic):
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        for name, value in (("command_timeout", command_timeout), ("command_max_age", command_max_age),
                            ("watchdog_timeout", watchdog_timeout)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0 s, got {value!r}")
        self.plant = plant
        self.mode = mode
        self.lockstep = mode == "lockstep"
        self.n = plant.n
        self.joint_names = tuple(plant.joint_names)
        self.dt_ns = dt_to_ns(plant.dt)
        self.command_timeout = float(command_timeout)
        self.command_max_age = float(command_max_age)
        self.watchdog_timeout = float(watchdog_timeout)
        self.validator = CommandValidator(self.joint_names)
        self.counters = Counters()
        self.log = log or _log_nothing
        self.throttle = Throttle(throttle_period)
        self.clock = clock
        self.state = plant.state
        self.stamp_ns = int(round(self.state.t * 1e9))
        self.braking = False
        self.brake_reason = ""
        self.last_error = ""
        self._at_limit = np.zeros(self.n, dtype=bool)
        self._tau_hold: np.ndarray | None = None
        self._last_good_wall: float | None = None
        self._fresh = False
        self._last_tick_wall: float | None = None
        self._window: _Window | None = None
        self.holder = ""                # the commander id that holds the arm; "" = free
        self.last_commander = ""        # the last id that held it (kept after a release)
        self.foreign_ids: dict[str, int] = {}   # refused id ("" = none) -> count
        self._foreign_window: set = set()       # refused ids since the last diagnostics
        self._started_wall = clock()
        self._last_applied_wall: float | None = None
        self._watchdog_said = False
        self.holder_gid = ""            # the writer the claim is bound to (graph endpoint GID, hex)
        self.holder_node = ""
        self.writers: tuple = ()        # (node, gid) of every writer of the command topic (the graph)
        self._seq: int | None = None    # the holder writer's last sequence number
        self.hijack = ""                # why commands are held ("" = not held)
        self.intruders: dict[str, list] = {}    # gid -> [node, copied commands]
        self._intruder_window = False
        if not self.lockstep:
            self._engage_brake("waiting for the first command", count=False)

    # ------------------------------------------------------------------ helpers

    def _say(self, key, level: int, text: str, now: float | None = None) -> None:
        suppressed = self.throttle(key, self.clock() if now is None else now)
        if suppressed is None:
            return
        if suppressed:
            text += f" ({suppressed} similar suppressed)"
        self.log(level, text)

    def _engage_brake(self, reason: str, count: bool = True) -> None:
        if not self.braking:
            self.braking = True
            if count:
                self.counters.brake_events += 1
        self.brake_reason = reason

    def _release_brake(self, now) -> None:
        if self.braking:
            self._say("brake_release", OK, f"brake released ({self.brake_reason}): commands resumed", now)
        self.braking = False
        self.brake_reason = ""

    def _after_step(self, state, now) -> None:
        self.state = state
        self.stamp_ns += self.dt_ns
        self.counters.steps += 1
        hit = state.limit_hit
        if any(hit.tolist()) or any(self._at_limit.tolist()):  # builtins: cheaper than ndarray.any on a few values
            new = hit & ~self._at_limit
            if new.any():
                self.counters.limit_hits += int(new.sum())
                names = [self.joint_names[i] for i in np.flatnonzero(new)]
                q = {self.joint_names[i]: round(float(state.q[i]), 4) for i in np.flatnonzero(new)}
                self._say("limit", WARN, f"joint position limit reached: {names} at {q} rad "
                                         f"(t = {self.stamp_ns / NS:.3f} s)", now)
            self._at_limit = hit.copy()

    def _brake_step(self, now) -> bool:
        """One brake step; False if even the brake failed (state not advanced)."""
        try:
            state = self.plant.brake()
        except Exception as e:  # noqa: BLE001 - nothing may crash the node
            self.counters.faults += 1
            self.last_error = f"brake failed: {type(e).__name__}: {e}"
            self._say("brake_fault", ERROR, self.last_error, now)
            return False
        self.counters.brake_steps += 1
        self._after_step(state, now)
        return True

    def _step(self, tau: np.ndarray, now) -> tuple[bool, bool]:
        """(state advanced, plant step succeeded); a failed step is answered with a brake step."""
        try:
            state = self.plant.step(tau, checked=True)  # the validator checked it
        except Exception as e:  # noqa: BLE001 - nothing may crash the node
            return self.fault(f"plant step failed: {type(e).__name__}: {e}", now), False
        self._after_step(state, now)
        return True, True

    def _reject(self, err: CommandError, now) -> None:
        setattr(self.counters, f"rejected_{err.reason}", getattr(self.counters, f"rejected_{err.reason}") + 1)
        self.last_error = f"rejected command ({err.reason}): {err}"
        then = "the state is not stepped" if self.lockstep else (
            "the last valid torque is held" if self._tau_hold is not None and not self.braking
            else "the arm stays braked")
        self._say(("reject", err.reason), WARN,
                  f"{self.last_error} ({self.counters.rejected_commands} rejected so far; {then})", now)

    # ------------------------------------------------------------------ API

    def fault(self, what: str, now: float | None = None) -> bool:
        """Something went wrong (an exception): count it, log it, brake one step.

        Returns whether the state advanced (i.e. there is a new state to publish).
        """
        now = self.clock() if now is None else now
        self.counters.faults += 1
        self.last_error = what
        self._engage_brake(f"fault: {what}")
        self._say("fault", ERROR, f"{what}; braking (position held) until the next valid command", now)
        return self._brake_step(now)

    def command(self, names, efforts, stamp_ns: int, now: float | None = None,
                commander: str = "", *, checked: bool = False, seq: int | None = None,
                writers: int | None = None) -> bool:
        """Handle one effort command from ``commander`` (its id); True when the state advanced.

        ``checked=True``: ``efforts`` is already an ``(n,)`` float array of finite values in
        the plant's joint order, handed over (the in-process engine's controller made it);
        the validator is skipped. The node, whose commands come from the graph, never says so.
        ``seq``: the writer's publication sequence number, ``writers``: the number of writers
        matched on the command topic when it arrived (the node gives both; see "One commander").
        """
        now = self.clock() if now is None else now
        if checked:
            tau = efforts
        else:
            try:
                tau = self.validator(names, efforts)
            except CommandError as e:
                self._reject(e, now)
                return False
        if not commander or (self.holder and commander != self.holder):
            self._refuse_commander(commander, now)
            return False
        if seq is not None and self.holder and not self._continues(seq, writers, now):
            return False
        if self.lockstep:
            if stamp_ns != self.stamp_ns:
                self.counters.ignored_commands += 1
                self._say("ignored", OK, f"ignored a command stamped {stamp_ns / NS:.9f} s: the current "
                                         f"state is {self.stamp_ns / NS:.9f} s "
                                         f"({self.counters.ignored_commands} ignored so far)", now)
                return False
            if not self._claim(commander, now, seq, writers):
                return False
            self.counters.accepted_commands += 1
            self._applied(now)
            advanced, ok = self._step(tau, now)
            if ok:
                self._release_brake(now)
            return advanced
        # realtime: a command answers one of the states published lately, else it is refused
        age_ns = self.stamp_ns - stamp_ns
        if age_ns < 0 or age_ns > self.command_max_age * NS:
            self.counters.stale_commands += 1
            self._say("stale", WARN, f"refused a command from {commander} stamped {stamp_ns / NS:.9f} s: "
                                     f"the current state is {self.stamp_ns / NS:.9f} s and commands older than "
                                     f"{self.command_max_age:g} s or ahead of it are refused "
                                     f"({self.counters.stale_commands} so far)", now)
            return False
        if not self._claim(commander, now, seq, writers):
            return False
        self.counters.accepted_commands += 1
        if age_ns > 0:
            self.counters.late_commands += 1
        self._applied(now)
        self._tau_hold = tau
        self._last_good_wall = now
        self._fresh = True
        self._release_brake(now)
        return False

    # ------------------------------------------------------------------ the claim's writer

    def graph(self, writers, now: float | None = None) -> None:
        """What the graph says about the command topic's writers: (node, gid) pairs.

        The node calls it when the number of matched writers changes (and when a command
        shows a count the last report did not), never per command.
        """
        now = self.clock() if now is None else now
        self.writers = tuple((str(node), str(gid)) for node, gid in writers)
        gids = [g for _, g in self.writers]
        for node, gid in self.writers:
            if gid == self.holder_gid:
                self.holder_node = node     # the graph may learn a writer's node name after its GID
        if self.holder and self.holder_gid and self.holder_gid not in gids:
            self._say("holder_gone", WARN, f"the writer of {self.holder} ({self.holder_node}, gid "
                                           f"{self.holder_gid}) has left the graph; the arm stays held by it "
                                           "(release or reset to free it)", now)
        if self.hijack and gids == [self.holder_gid]:
            self._say("hijack_end", OK, f"the holder's writer is the only one again: commands from {self.holder} "
                                        f"resume (was held: {self.hijack})", now)
            self.hijack = ""
            self._seq = None    # re-synchronised by the next command, which only the holder can send now

    def others(self) -> list:
        """The command topic's writers other than the holder's, as the graph shows them."""
        return [w for w in self.writers if w[1] != self.holder_gid]

    def _suspects(self) -> str:
        others = self.others()
        if not others:
            return "a writer the graph does not show yet"
        return ", ".join(f"node {n} (gid {g})" for n, g in others)

    def _exclusive(self, writers) -> bool:
        return writers == 1 and len(self.writers) == 1 and self.writers[0][1] == self.holder_gid

    def _continues(self, seq: int, writers, now) -> bool:
        """Whether a command with the holder's id comes from the holder's writer (see "One commander")."""
        if self.hijack:
            return False
        last = self._seq
        if last is None:            # just re-synchronised (or claimed without a number)
            if self._exclusive(writers):
                self._seq = seq
                return True
            self._hold(f"a command with the holder's id while {writers} writers are on the topic and no "
                       "sequence number of the holder's is known", now)
            return False
        if seq == last + 1 or (seq > last + 1 and self._exclusive(writers)):
            self._seq = seq
            return True
        if seq <= last - SEQ_WINDOW:
            self.counters.copied_commands += 1
            self._intruder_window = True
            for node, gid in self.others():
                self.intruders[gid] = [node, self.intruders.get(gid, [node, 0])[1] + 1]
            self._say("copied", ERROR, f"refused a command with the holder's id {self.holder} from another writer "
                                       f"(its sequence number {seq} lies behind the holder's {last}): "
                                       f"{self._suspects()}; the holder's writer is {self.holder_node} (gid "
                                       f"{self.holder_gid}) ({self.counters.copied_commands} copies refused so far)",
                      now)
            return False
        what = ("a sequence number seen twice" if seq <= last else
                f"a gap in the sequence ({last} -> {seq}) while other writers are on the topic")
        self._hold(f"a command with the holder's id that cannot be told apart from the holder's: {what}; "
                   f"other writers: {self._suspects()}", now)
        return False

    def _hold(self, why: str, now) -> None:
        self.hijack = why
        self.counters.hijack_holds += 1
        self._intruder_window = True
        for node, gid in self.others():
            self.intruders.setdefault(gid, [node, 0])
        then = "sim time stands still" if self.lockstep else "the brake holds the position"
        self._say("hijack", ERROR, f"holding the arm: {why}; no command is applied ({then}) until the holder's "
                                   "writer is the only one again, a release or a reset", now)
        if not self.lockstep:
            self._tau_hold = None
            self._engage_brake(f"hijack: {why}")

    def _claim(self, commander: str, now, seq=None, writers=None) -> bool:
        """Claim a free arm for ``commander`` (True: it holds it)."""
        if self.holder:
            return True
        gid = node = ""
        if seq is not None:     # from the graph: bind the claim to the writer that sent it
            cands = list(self.writers)
            if len(cands) > 1:
                cands = [w for w in cands if w[0] == commander.split("#", 1)[0]]
            if writers == len(self.writers) and len(cands) == 1:
                node, gid = cands[0]
            else:
                # still held by its sequence (every command must continue it), but no writer to
                # name and no gap allowed
                self.counters.unbound_claims += 1
                shown = ", ".join(f"{n} (gid {g})" for n, g in self.writers) or "none"
                self._say("unbound", WARN, f"the claim of {commander} is bound to its writer's sequence only: "
                                           f"cannot tell which writer sent it ({writers} writers matched, the "
                                           f"graph shows: {shown}; an id that names its sending node can be "
                                           "bound)", now)
        self.holder = self.last_commander = commander
        self.holder_gid, self.holder_node, self._seq = gid, node, seq
        self.counters.claims += 1
        self._say(("claim", commander), OK, f"{commander} holds the arm"
                                            + (f" (writer {node}, gid {gid})" if gid else "")
                                            + ": commands from any other id or writer are refused until a release "
                                              "or a reset", now)
        return True

    def _refuse_commander(self, commander: str, now) -> None:
        c = self.counters
        if commander:
            c.foreign_commands += 1
        else:
            c.anonymous_commands += 1
        self.foreign_ids[commander] = self.foreign_ids.get(commander, 0) + 1
        self._foreign_window.add(commander)
        who = repr(commander) if commander else "a command without a commander id (empty header.frame_id)"
        held = f"the arm is held by {self.holder}" if self.holder else "no id, no claim"
        self._say(("foreign", commander), WARN,
                  f"refused {who}: {held} ({self.foreign_ids[commander]} refused from it so far)", now)

    def _applied(self, now) -> None:
        self._last_applied_wall = now
        if self._watchdog_said:
            self._watchdog_said = False
            self._say("watchdog_end", OK, f"commands resumed from {self.holder}", now)

    def release(self, now: float | None = None, why: str = "release") -> tuple[bool, str]:
        """Free the arm: the next valid command claims it. Returns (success, message)."""
        now = self.clock() if now is None else now
        if not self.holder:
            return True, "the arm was free"
        was = self.holder
        self.holder = self.holder_gid = self.holder_node = self.hijack = ""
        self._seq = None
        self.counters.releases += 1
        msg = f"{was} released the arm ({why}); the next valid command claims it"
        self._say(("release", why), OK, msg, now)
        return True, msg

    def silence(self, now: float | None = None) -> float | None:
        """Lockstep: wall seconds without an applied command, when over ``watchdog_timeout``; else None."""
        if not self.lockstep:
            return None
        now = self.clock() if now is None else now
        since = self._last_applied_wall if self._last_applied_wall is not None else self._started_wall
        quiet = now - since
        return quiet if quiet > self.watchdog_timeout else None

    def _silence_text(self, quiet: float) -> str:
        if self.last_commander:
            return (f"no command for {quiet:.1f} s from {self.last_commander} "
                    f"({'holds the arm' if self.holder else 'released'}): is it gone? "
                    f"sim time stands still at {self.stamp_ns / NS:.3f} s")
        if self.foreign_ids:
            ids = ", ".join(repr(i) if i else "(no id)" for i in sorted(self.foreign_ids))
            return f"no command applied for {quiet:.1f} s since start-up: only refused ones, from {ids}"
        return f"no command for {quiet:.1f} s since start-up: no commander has come"

    def watchdog(self, now: float | None = None) -> bool:
        """Lockstep watchdog: logs a WARN once per silence; True while silent."""
        now = self.clock() if now is None else now
        quiet = self.silence(now)
        if quiet is None:
            return False
        if not self._watchdog_said:
            self._watchdog_said = True
            self.log(WARN, f"watchdog: {self._silence_text(quiet)}")
        return True

    def tick(self, now: float | None = None) -> bool:
        """One realtime timer tick: step once (held torque, or brake). True if the state advanced."""
        now = self.clock() if now is None else now
        if self._last_tick_wall is not None:
            gap = now - self._last_tick_wall
            period = self.dt_ns / NS
            if gap > 1.5 * period:
                self.counters.overruns += int(round(gap / period)) - 1
        self._last_tick_wall = now
        if not self.braking and (self._last_good_wall is None
                                 or now - self._last_good_wall > self.command_timeout):
            self._engage_brake(f"no valid command for {self.command_timeout:g} s")
            who = f" from {self.last_commander}" if self.last_commander else ""
            self._say("timeout", WARN, f"no valid /effort_command{who} for more than "
                                       f"{self.command_timeout:g} s: braking, position held", now)
        if self.braking:
            self._fresh = False
            return self._brake_step(now)
        if not self._fresh:
            self.counters.missing_commands += 1
        self._fresh = False
        return self._step(self._tau_hold, now)[0]

    def check_positions(self, positions) -> np.ndarray:
        """``positions`` as a vector if it is a valid reset target, else ValueError saying why."""
        q = self.plant.vector("positions", positions)
        lo, hi = np.asarray(self.plant.q_min), np.asarray(self.plant.q_max)
        out = (q < lo) | (q > hi)
        if out.any():
            bad = ", ".join(f"{self.joint_names[i]} = {q[i]:.6g} not in [{lo[i]:.6g}, {hi[i]:.6g}]"
                            for i in np.flatnonzero(out))
            raise ValueError(f"positions outside the joint limits (rad): {bad}")
        return q

    def reset(self, positions, now: float | None = None) -> tuple[bool, str]:
        """Put the arm at ``positions``, at rest. Returns (success, message).

        The reset state gets the next stamp (t + dt), so commands computed for
        the state before the reset no longer match (lockstep) or count as late
        (realtime). In realtime the arm is braked at the new position until the
        next valid command.
        """
        now = self.clock() if now is None else now
        try:
            q = self.check_positions(positions)
        except ValueError as e:
            self.counters.rejected_resets += 1
            self._say("reset_rejected", WARN, f"reset refused: {e}", now)
            return False, f"reset refused: {e}"
        stamp = self.stamp_ns + self.dt_ns
        try:
            state = self.plant.reset(q, t=stamp / NS)
        except Exception as e:  # noqa: BLE001
            self.counters.rejected_resets += 1
            self.fault(f"plant reset failed: {type(e).__name__}: {e}", now)
            return False, f"reset failed: {type(e).__name__}: {e}"
        self.state = state
        self.stamp_ns = stamp
        self._at_limit = state.limit_hit.copy()
        self.counters.resets += 1
        self.release(now, why="reset")
        if self.lockstep:
            self._release_brake(now)
        else:
            self._tau_hold = None
            self._fresh = False
            self._last_good_wall = None
            self.braking = False
            self._engage_brake("reset: waiting for a command", count=False)
        msg = (f"arm at {np.round(q, 6).tolist()} rad, at rest, t = {stamp / NS:.6f} s")
        self._say("reset", OK, f"reset: {msg}", now)
        return True, msg

    # ------------------------------------------------------------------ reporting

    def at_limit(self) -> list:
        return [self.joint_names[i] for i in np.flatnonzero(self._at_limit)]

    def diagnostics(self, now: float | None = None) -> tuple[int, str, list]:
        """(level, message, [(key, value-string), ...]) for one DiagnosticStatus.

        Level: ERROR while braked after a fault, while holding against a command that
        cannot be told apart from the holder's, or when copies of the holder's id came
        from other writers since the previous report (naming their nodes and GIDs);
        WARN while braked otherwise, while
        a joint is at a limit, while the lockstep watchdog sees no commands, or if
        commands were rejected or refused (foreign, anonymous, stale) or limits
        reached since the previous report (the message names the refused ids);
        else OK.
        """
        now = self.clock() if now is None else now
        c = self.counters
        refused = c.foreign_commands + c.anonymous_commands + c.stale_commands
        w = self._window
        self._window = _Window(now, self.stamp_ns, c.rejected_commands, c.limit_hits, c.faults, refused)
        if w is None:
            w = _Window(now, self.stamp_ns, 0, 0, 0, 0)   # the first report counts from the start
        rtf = (self.stamp_ns - w.stamp_ns) / NS / (now - w.wall) if now > w.wall else float("nan")
        new_rej = c.rejected_commands - w.rejected
        new_lim = c.limit_hits - w.limit_hits
        new_faults = c.faults - w.faults
        new_refused = refused - w.refused
        foreign_now = sorted(self._foreign_window)
        self._foreign_window = set()
        at_limit = self.at_limit()
        parts = [f"{self.mode}, {c.steps} steps, t = {self.stamp_ns / NS:.3f} s"]
        level = OK
        if self.braking:
            level = ERROR if self.brake_reason.startswith(("fault", "hijack")) else WARN
            parts.append(f"BRAKING ({self.brake_reason})")
        if self.hijack:
            level = ERROR
            parts.append(f"HOLDING: {self.hijack}")
        if self._intruder_window:
            level = ERROR
            parts.append(f"commands with the holder's id {self.holder or self.last_commander} from other writers: "
                         + ", ".join(f"node {n} (gid {g})" for g, (n, _) in sorted(self.intruders.items())))
        self._intruder_window = False
        quiet = self.silence(now)
        if quiet is not None:
            level = max(level, WARN)
            parts.append(f"WATCHDOG: {self._silence_text(quiet)}")
        if at_limit:
            level = max(level, WARN)
            parts.append(f"at position limit: {', '.join(at_limit)}")
        for count, what in ((new_lim, "limit hits"), (new_rej, "commands rejected"), (new_faults, "faults")):
            if count:
                level = max(level, WARN)
                parts.append(f"{count} {what} since the last report")
        if new_refused:
            level = max(level, WARN)
            ids = ", ".join(repr(i) if i else "(no id)" for i in foreign_now)
            parts.append(f"{new_refused} commands refused since the last report"
                         + (f" from {ids} (the arm is held by {self.holder or 'nobody'})" if ids else " (stale)"))
        values = [
            ("mode", self.mode),
            ("profile", str(getattr(self.plant, "profile", ""))),
            ("sim_time", f"{self.stamp_ns / NS:.9f}"),
            ("realtime_factor", f"{rtf:.3f}"),
            ("braking", str(self.braking).lower()),
            ("brake_reason", self.brake_reason),
            ("joints_at_limit", ",".join(at_limit)),
            ("commander", self.holder),
            ("last_commander", self.last_commander),
            ("foreign_ids", ",".join(f"{i or '(no id)'}:{n}" for i, n in sorted(self.foreign_ids.items()))),
            ("holder_writer", f"{self.holder_node} {self.holder_gid}".strip()),
            ("writers", ",".join(f"{n} {g}" for n, g in self.writers)),
            ("intruders", ",".join(f"{n} {g}:{k}" for g, (n, k) in sorted(self.intruders.items()))),
            ("hijack", self.hijack),
            ("seconds_without_command", "" if quiet is None else f"{quiet:.3f}"),
        ]
        values += [(k, str(v)) for k, v in c.as_dict().items()]
        values.append(("last_error", self.last_error))
        return level, "; ".join(parts), values
