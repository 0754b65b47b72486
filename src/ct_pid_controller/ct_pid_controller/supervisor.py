"""The controller's state machine, ROS-free: goals, ticks, cancel, watchdog, commander.

The node converts messages and calls a :class:`Supervisor`; everything that decides
what the arm does lives here and is tested without processes (test/test_supervisor.py).
Times are integer nanoseconds of sim time (the states' stamps).

Calls and what they return:

* ``offer(goal)`` (a trajectory already checked by :func:`.feasibility.check_trajectory`)
  -> events: a :class:`Finished` refusal (no feedback before it), or one :class:`Feedback`
  (trajectory_time <= 0: accepted, waiting for its start) plus, with policy ``replace``,
  the :class:`Finished` of a goal that was only waiting;
* ``tick(t_ns, q, qd)`` -> :class:`Tick`: the command (None = send nothing), the tracking
  data and the events of this tick;
* ``bad_state(t_ns, reason)`` -> :class:`Tick` repeating the last good command;
* ``cancel(goal_id)``, ``state_timeout(reason)``, ``commander(holder)`` -> events;
* ``reset_announced(t_ns)``: the simulator announced a reset whose state has stamp ``t_ns``;
  ``jump_unexplained()`` -> events: a pending jump no announcement explained (the node
  calls it after a grace of wall time);
* ``desired_state(t_ns)`` -> :class:`DesiredQuery`: the desired (q, q', q'') at a sim time
  from the latest tick on, of what will run then as far as it is known now (the running
  goal, its stop or the hold, or a waiting goal from its start stamp on). A planner
  that replans mid-motion asks for it at a stamp a few ticks ahead, plans from it and
  sends the new goal with that stamp: under ``replace`` the new goal takes over at
  exactly that stamp, so q, q', q'' are continuous there.

States: *holding* (before any goal, and after each one: the law with (q_hold, 0, 0));
a goal *waits* until its start stamp (0 = the next tick) while the arm does what it did;
it *runs*; it ends

* SUCCESSFUL once past its end every joint is within the goal tolerance, or
  GOAL_TOLERANCE_VIOLATED when that has not happened goal_time_tolerance after the end
  (then the arm holds the last point);
* PATH_TOLERANCE_VIOLATED when |e| or |e'| leaves the path tolerance while it runs; the
  arm then stops smoothly (:mod:`.stopping`) and holds;
* PREEMPTED when a newer goal starts (policy ``replace``; it must start within
  start_tolerance of the desired state at its start, and it takes over at its start
  stamp exactly). A goal stamped later than a waiting goal's stamp waits behind it
  (it continues that goal from its own stamp on, as :meth:`Supervisor.desired_state`
  answers); any other new goal replaces the waiting ones (they end PREEMPTED before they
  start). With policy ``reject`` a goal offered while one waits or runs is refused at once. A goal whose velocities/accelerations were fitted from the desired
  state at its stamp is refused when that state changed meanwhile (a newer goal, a
  cancel): its fit no longer joins the motion smoothly;
* CANCELED after a cancel: the arm stops smoothly from its current desired state
  (:mod:`.stopping`: the shortest stop within v/a/j, continuous desired acceleration);
  the result comes when it is at rest (a waiting goal ends at once);
* ABORTED_STATE_TIMEOUT (no states: nothing is commanded until states come back, then
  the arm holds where it is), ABORTED_STATE_JUMP (a reset the simulator announced:
  hold the new state; or a stamp going back or a position jump no announced reset
  explains: nothing is commanded for that state while a grace for the announcement
  runs, then it is a fault: abort with the reason, command nothing (the lockstep sim
  stands still, the realtime sim brakes) until an announced reset), ABORTED_BAD_STATE (a non-finite or
  incomplete state: the last good command is repeated, then hold), ABORTED_LOST_ARM
  (the sim's commander became someone else: nothing is commanded until the arm is free,
  then hold where it is).

A state with the stamp of the last answered one (the lockstep sim re-publishes until
answered) gets the same command again.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, NamedTuple, Sequence

import numpy as np

from minjerk_common.quoting import quote

from . import feasibility as codes
from .feasibility import GoalRefused
from .law import Controller, NonFiniteStateError, TrackingStats
from .sampling import DesiredState, Trajectory
from .stopping import Stop, plan_stop

NS = 1_000_000_000
POLICIES = ("replace", "reject")

OUTCOMES = {codes.SUCCESSFUL: "succeeded", codes.PREEMPTED: "preempted", codes.CANCELED: "canceled",
            codes.INVALID_GOAL: "rejected", codes.INVALID_JOINTS: "rejected",
            codes.OLD_HEADER_TIMESTAMP: "rejected"}


def outcome_of(code: int) -> str:
    return OUTCOMES.get(code, "aborted")


@dataclass
class Tolerances:
    """Per joint (n,) tolerances; ``inf`` = no check. goal_time in s."""

    path_position: np.ndarray
    path_velocity: np.ndarray
    goal_position: np.ndarray
    goal_velocity: np.ndarray
    goal_time: float


def resolve_tolerances(defaults: Tolerances, joint_names: Sequence[str], path=(), goal=(),
                       goal_time: float = 0.0) -> Tolerances:
    """A goal's tolerances: ``path``/``goal`` are (name, position, velocity) rows as in
    JointTolerance (0 = the default of this joint, < 0 = no check); goal_time 0 = default."""
    names = list(joint_names)
    out = {}
    for label, rows in (("path", path), ("goal", goal)):
        pos = getattr(defaults, f"{label}_position").copy()
        vel = getattr(defaults, f"{label}_velocity").copy()
        for name, p, v in rows:
            if name not in names:
                raise GoalRefused(codes.INVALID_JOINTS, f"{label}_tolerance names an unknown joint {quote(name)}; "
                                                        f"the joints are {names}")
            j = names.index(name)
            for arr, x in ((pos, p), (vel, v)):
                if not np.isfinite(x):
                    raise GoalRefused(codes.INVALID_GOAL, f"{label}_tolerance of {name} is not finite: {x}")
                if x < 0:
                    arr[j] = np.inf
                elif x > 0:
                    arr[j] = x
        out[f"{label}_position"], out[f"{label}_velocity"] = pos, vel
    if not np.isfinite(goal_time) or goal_time < 0:
        raise GoalRefused(codes.INVALID_GOAL, f"goal_time_tolerance must be >= 0 s, got {goal_time}")
    return Tolerances(**out, goal_time=float(goal_time) if goal_time > 0 else defaults.goal_time)


@dataclass
class Goal:
    """A checked trajectory to run. ``start_ns`` 0 = at the first tick after the offer."""

    goal_id: str
    trajectory: Trajectory
    kind: str = ""
    start_ns: int = 0
    tolerances: Tolerances | None = None  # None = the supervisor's defaults
    t0_ns: int | None = None  # its t = 0 (sim time), once it runs
    stop: Stop | None = None  # set by a cancel
    stop_t0_ns: int = 0
    stats: TrackingStats | None = None
    checks_path_velocity: bool = True  # set by offer: False when every path velocity tolerance is inf


@dataclass
class Feedback:
    goal_id: str
    t_ns: int
    trajectory_time: float
    desired: DesiredState
    q: np.ndarray
    qd: np.ndarray

    @property
    def error(self) -> tuple[np.ndarray, np.ndarray]:
        return self.desired.q - self.q, self.desired.qd - self.qd


@dataclass
class Finished:
    goal_id: str
    kind: str
    code: int
    reason: str
    t_ns: int
    duration: float
    samples: int = 0
    max_abs_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rms_error: np.ndarray = field(default_factory=lambda: np.zeros(0))
    peak_effort: np.ndarray = field(default_factory=lambda: np.zeros(0))
    saturation_count: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def outcome(self) -> str:
        return outcome_of(self.code)


class DesiredQuery(NamedTuple):
    """Answer of :meth:`Supervisor.desired_state`: the time answered (ns), the desired
    state, whether a goal (or a stop) is moving the arm then, and that goal's id."""

    t_ns: int
    desired: DesiredState
    moving: bool
    goal_id: str


@dataclass
class Tick:
    """One tick's answer. ``command`` None: send nothing for this state."""

    t_ns: int
    command: np.ndarray | None
    saturated: np.ndarray | None = None
    e: np.ndarray | None = None
    ed: np.ndarray | None = None
    desired: DesiredState | None = None
    trajectory_time: float = -1.0
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    events: list = field(default_factory=list)
    repeat: bool = False


@dataclass
class SupervisorConfig:
    tolerances: Tolerances
    v_max: np.ndarray
    a_max: np.ndarray
    j_max: np.ndarray | None = None
    policy: str = "replace"
    start_tolerance: float = 0.01
    jump_threshold: float = 0.05
    feedback_period: float = 0.05  # s of sim time


class Supervisor:
    """See the module docstring. ``log(level, text)`` gets one line per transition
    (levels "info", "warn", "error")."""

    def __init__(self, controller: Controller, config: SupervisorConfig,
                 log: Callable[[str, str], None] | None = None):
        if config.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}, got {config.policy!r}")
        if config.j_max is None:
            raise ValueError("SupervisorConfig.j_max is needed: the smooth stop is jerk-limited")
        self.controller = controller
        self.config = config
        self.n = controller.n
        self.log = log or (lambda level, text: None)
        self.active: Goal | None = None
        # goals waiting for their start, by stamp: each continues the one before it from its own
        # stamp on (a stamp-0 goal waits alone)
        self.waiting: list[Goal] = []
        self.stop: Stop | None = None  # a goal-less stop (after a path violation)
        self.stop_t0_ns = 0
        self.last_t_ns: int | None = None  # stamp of the last good tick
        self.now_ns = 0  # stamp of the tick being handled (the time of its events)
        self.last_q: np.ndarray | None = None
        self.last_qd: np.ndarray | None = None
        self.last_tick: Tick | None = None
        self.stale = False
        self.lost_to = ""  # the commander that holds the arm when it is not us
        self.fault = ""
        self.jump_fault = ""  # an unexplained state jump: nothing is commanded until an announced reset
        self.pending_jump = ""  # a jump waiting for its announcement (the node times the grace)
        self._announced: list[int] = []  # stamps of announced resets not yet seen in a state
        self._reset_next = True
        self._last_feedback_ns = None
        self.counts = {"accepted": 0, "refused": 0, "succeeded": 0, "preempted": 0, "canceled": 0,
                       "aborted": 0, "ticks": 0, "bad_states": 0}

    # ------------------------------------------------------------------ queries
    @property
    def pending(self) -> Goal | None:
        """The next goal to start, or None."""
        return self.waiting[0] if self.waiting else None

    @property
    def mode(self) -> str:
        if self.lost_to:
            return "lost"
        if self.jump_fault:
            return "state jump"
        if self.stale:
            return "stale"
        if self.last_t_ns is None:
            return "waiting for states"
        if self.active is not None:
            return "stopping" if self.active.stop is not None else "tracking"
        if self.stop is not None:
            return "stopping"
        return "holding"

    def desired_at(self, t_ns: int) -> DesiredState:
        """What the arm is meant to do at sim time ``t_ns`` (s), from what runs now."""
        g = self.active
        if g is not None and g.stop is not None:
            return g.stop.sample((t_ns - g.stop_t0_ns) / NS)
        if g is not None:
            return g.trajectory.sample((t_ns - g.t0_ns) / NS)
        if self.stop is not None:
            return self.stop.sample((t_ns - self.stop_t0_ns) / NS)
        h = self.controller.hold_target
        if h is None:
            return DesiredState(self.last_q.copy(), np.zeros(self.n), np.zeros(self.n))
        return h

    def desired_state(self, t_ns: int = 0) -> DesiredQuery:
        """The desired state at sim time ``t_ns`` (0 = the latest tick); ValueError before
        the latest tick (that past is gone) or before any state."""
        if self.last_t_ns is None:
            raise ValueError("the controller has no joint state yet (no tick to answer from)")
        now = self.last_t_ns
        t = int(t_ns) or now
        if t < now:
            raise ValueError(f"stamp {t / NS:.9f} s is before the controller's latest tick {now / NS:.9f} s "
                             "(sim time); ask for the latest tick (0) or later")
        g = self.active
        for p in reversed(self.waiting):
            if p.start_ns and t >= p.start_ns:
                tt = (t - p.start_ns) / NS
                return DesiredQuery(t, p.trajectory.sample(tt), tt < p.trajectory.duration, p.goal_id)
        if g is not None and g.stop is not None:
            return DesiredQuery(t, self.desired_at(t), (t - g.stop_t0_ns) / NS < g.stop.T, g.goal_id)
        if g is not None:
            return DesiredQuery(t, self.desired_at(t), (t - g.t0_ns) / NS < g.trajectory.duration, g.goal_id)
        if self.stop is not None:
            return DesiredQuery(t, self.desired_at(t), (t - self.stop_t0_ns) / NS < self.stop.T, "")
        return DesiredQuery(t, self.desired_at(t), False, "")

    def _ahead(self, start_ns: int) -> list:
        """The waiting goals a goal stamped ``start_ns`` waits behind (stamped before it); the
        others it replaces."""
        if not start_ns:
            return []
        return [w for w in self.waiting if w.start_ns and w.start_ns < start_ns]

    def join_state(self, start_ns: int) -> DesiredState:
        """The desired state a goal stamped ``start_ns`` (0 = the next tick) must join: of the
        last waiting goal stamped before it, else of what runs now (what
        :meth:`desired_state` answers for that stamp)."""
        t = start_ns or self.last_t_ns
        ahead = self._ahead(start_ns)
        if ahead:
            return ahead[-1].trajectory.sample((t - ahead[-1].start_ns) / NS)
        return self.desired_at(t)

    # ------------------------------------------------------------------- goals
    def _refuse(self, goal: Goal, code: int, reason: str) -> list:
        self.counts["refused"] += 1
        # a refusal answers the client's goal (its mistake, or the arm not ready), not a fault of this node
        self.log("warn", f"goal {goal.goal_id or '(topic)'} refused: {reason}")
        return [Finished(goal.goal_id, goal.kind, code, reason, self.last_t_ns or 0,
                         goal.trajectory.duration if goal.trajectory is not None else 0.0)]

    def refuse(self, goal_id: str, kind: str, code: int, reason: str) -> list:
        """A goal that failed its checks (off the control path): its Finished event."""
        return self._refuse(Goal(goal_id, None, kind), code, reason)

    def offer(self, goal: Goal) -> list:
        if self.last_t_ns is None or self.stale:
            return self._refuse(goal, codes.INVALID_GOAL, "no current /joint_states to start from")
        if self.lost_to:
            return self._refuse(goal, codes.ABORTED_LOST_ARM, f"the arm is commanded by {self.lost_to!r}, "
                                                              "not by this controller")
        if self.fault:
            return self._refuse(goal, codes.INVALID_GOAL, f"the joint states are faulty ({self.fault})")
        if self.jump_fault or self.pending_jump:
            return self._refuse(goal, codes.ABORTED_STATE_JUMP, self.jump_fault or self.pending_jump)
        now = self.last_t_ns
        if goal.start_ns and goal.start_ns <= now:
            return self._refuse(goal, codes.OLD_HEADER_TIMESTAMP,
                                f"header.stamp {goal.start_ns / NS:.9f} s is not after the controller's "
                                f"time {now / NS:.9f} s (sim time); use 0 to start at once")
        busy = self.active is not None or bool(self.waiting)
        if busy and self.config.policy == "reject":
            running = self.active or self.pending
            return self._refuse(goal, codes.INVALID_GOAL, f"goal {running.goal_id or '(topic)'} is running and "
                                                          "new_trajectory_policy is 'reject'")
        ref_full = self.join_state(goal.start_ns)
        ref = ref_full.q
        first = goal.trajectory.positions[0]
        dev = np.abs(first - ref)
        if np.any(dev > self.config.start_tolerance):
            j = int(np.argmax(dev))
            name = goal.trajectory.joint_names[j] if goal.trajectory.joint_names else f"joint {j}"
            if goal.trajectory.from_start:  # its first knot is the desired state when it was checked
                return self._refuse(goal, codes.INVALID_GOAL,
                                    f"the arm's desired position at the goal's start moved by {dev[j]:.6g} rad at "
                                    f"{name} while the goal was checked (from {first[j]:.6g} to {ref[j]:.6g} rad; "
                                    f"start_tolerance is {self.config.start_tolerance:g} rad): send it again, or "
                                    "stamp it ahead of the arm (~/desired_state) to join a moving arm exactly")
            return self._refuse(goal, codes.INVALID_GOAL,
                                f"the trajectory starts {dev[j]:.6g} rad away from the arm's desired position at "
                                f"{name} (start {first[j]:.6g}, arm {ref[j]:.6g} rad); start_tolerance is "
                                f"{self.config.start_tolerance:g} rad")
        fs = goal.trajectory.fit_start
        if (goal.trajectory.fitted or goal.trajectory.from_start) and goal.start_ns:
            # the fit (or the first knot) began from the desired state at the stamp as it was then: it must still be
            v0, a0 = ((np.zeros(self.n), np.zeros(self.n)) if fs is None else
                      (np.asarray(fs.qd, float), np.asarray(fs.qdd, float)))
            rows = (("velocity", v0, ref_full.qd, "rad/s"), ("acceleration", a0, ref_full.qdd, "rad/s^2"))
            if goal.trajectory.from_start:
                rows = (("position", np.asarray(fs.q, float), ref_full.q, "rad"),) + rows
            for what, have, want, unit in rows:
                gap = np.abs(have - want)
                if np.any(gap > 1e-9 * (1.0 + np.abs(want))):
                    j = int(np.argmax(gap))
                    name = goal.trajectory.joint_names[j] if goal.trajectory.joint_names else f"joint {j + 1}"
                    return self._refuse(goal, codes.INVALID_GOAL,
                                        f"the arm's desired {what} at the goal's start changed while the goal was "
                                        f"checked ({name}: the fit began from {have[j]:.6g}, now "
                                        f"{want[j]:.6g} {unit}; a newer goal or a cancel?); send it again")
        if goal.tolerances is None:
            goal.tolerances = self.config.tolerances
        goal.checks_path_velocity = bool(np.isfinite(goal.tolerances.path_velocity).any())
        goal.stats = TrackingStats(self.n)
        events = []
        ahead = self._ahead(goal.start_ns)
        for w in self.waiting[len(ahead):]:
            events += self._finish_goal(w, codes.PREEMPTED,
                                        f"preempted by goal {goal.goal_id or '(topic)'} at {now / NS:.6f} s "
                                        "(sim time), before it started")
        self.waiting = ahead + [goal]
        self.counts["accepted"] += 1
        self.log("info", f"goal {goal.goal_id or '(topic)'} accepted: {quote(goal.kind) if goal.kind else 'unnamed'}, "
                         f"{len(goal.trajectory.times) - goal.trajectory.from_start} points"
                         + (" from the desired state at its start" if goal.trajectory.from_start else "")
                         + f", {goal.trajectory.duration:.4f} s"
                         + (f", {'accelerations' if goal.trajectory.fitted == 'velocities' else 'velocities and accelerations'}"
                            " fitted" if goal.trajectory.fitted else "")
                         + (f", starts at {goal.start_ns / NS:.6f} s" if goal.start_ns else ""))
        tt = min((now - goal.start_ns) / NS, 0.0) if goal.start_ns else 0.0
        events.append(Feedback(goal.goal_id, now, tt, goal.trajectory.sample(0.0), self.last_q.copy(),
                               self.last_qd.copy()))
        return events

    def cancel(self, goal_id: str) -> list:
        ids = [w.goal_id for w in self.waiting]
        if goal_id in ids:
            i = ids.index(goal_id)
            g, behind = self.waiting[i], self.waiting[i + 1:]
            self.waiting = self.waiting[:i]
            at = f"{self.last_t_ns / NS:.6f} s (sim time)" if self.last_t_ns is not None else "its start"
            events = self._finish_goal(g, codes.CANCELED, f"canceled by the client at {at}, before it started")
            for b in behind:  # they were to continue the canceled goal: they cannot join anything now
                events += self._finish_goal(b, codes.CANCELED, f"canceled: goal {g.goal_id or '(topic)'}, which it "
                                                               f"was to follow, was canceled by the client at {at} "
                                                               "before it started")
            return events
        g = self.active
        if g is None or g.goal_id != goal_id or g.stop is not None:
            return []
        d = self.controller.last_desired
        if d is None:
            self.active = None
            return self._finish_goal(g, codes.CANCELED, f"canceled by the client at {self.last_t_ns / NS:.6f} s "
                                                        "(sim time), before its first command")
        g.stop = plan_stop(d.q, d.qd, d.qdd, self.config.v_max, self.config.a_max, self.config.j_max)
        g.stop_t0_ns = self.last_t_ns
        self.log("info", f"goal {goal_id} canceled: stopping in {g.stop.T:.4f} s")
        return []

    def _finish_goal(self, g: Goal, code: int, reason: str) -> list:
        s = g.stats or TrackingStats(self.n)
        f = Finished(g.goal_id, g.kind, code, reason, self.now_ns or self.last_t_ns or 0, g.trajectory.duration,
                     s.samples,
                     s.max_abs_error, s.rms_error, s.peak_effort, s.saturation_count)
        self.counts[f.outcome if f.outcome != "rejected" else "refused"] += 1
        level = "info" if code in (codes.SUCCESSFUL, codes.CANCELED, codes.PREEMPTED) else "error"
        self.log(level, f"goal {g.goal_id or '(topic)'} {f.outcome} (code {code}) after {s.samples} ticks"
                        + (f": {reason}" if reason else "") +
                        (f"; max|e| = {s.max_abs_error.max():.3e} rad" if s.samples else ""))
        return [f]

    def _abort_all(self, code: int, reason: str) -> list:
        events = []
        for g in [self.active] + self.waiting:
            if g is not None:
                events += self._finish_goal(g, code, reason)
        self.active = None
        self.waiting = []
        self.stop = None
        return events

    # ------------------------------------------------------------------- ticks
    def tick(self, t_ns: int, q, qd) -> Tick:
        if self.lost_to:
            self.last_q, self.last_qd = np.asarray(q, float), np.asarray(qd, float)
            return Tick(t_ns, None)
        if (self.last_tick is not None and t_ns == self.last_t_ns and not self.stale
                and not self._reset_next):
            return replace(self.last_tick, events=[], repeat=True)
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        # a sum of finite values is finite unless it overflows: then look element by element
        if (not math.isfinite(sum(q.tolist()) + sum(qd.tolist()))
                and not (np.isfinite(q).all() and np.isfinite(qd).all())):
            return self.bad_state(t_ns, f"non-finite joint state: q = {q.tolist()}, qd = {qd.tolist()}")
        events = []
        self.now_ns = t_ns
        if self.last_q is None:
            jump = 0.0
        else:
            step = (q - self.last_q).tolist()
            jump = max(max(step), -min(step))  # max |step|, without two more numpy calls
        back = self.last_t_ns is not None and t_ns < self.last_t_ns
        announced = None
        if self._announced:
            # a reset made a state after the last good tick (or before it, when the stamps went
            # back: a restarted sim); an older one came late and was seen as a good state already
            last = self.last_t_ns
            announced = [r for r in self._announced if r <= t_ns and (back or last is None or r > last)]
            self._announced = [r for r in self._announced if r > t_ns]
        if announced:  # a reset the simulator announced: abort, hold the new state
            if not self._reset_next:
                why = f"the state jumped: the simulator was reset (state at {announced[-1] / NS:.6f} s)"
                events += self._abort_all(codes.ABORTED_STATE_JUMP, why)
                if self.jump_fault or self.pending_jump:
                    self.log("info", f"{why}: the state jump fault is cleared")
                self.log("warn", f"{why}: holding the new state")
            self._reset_next = True
            self.jump_fault = self.pending_jump = ""
        elif self.jump_fault:
            self.last_q, self.last_qd = q, qd
            return Tick(t_ns, None)
        elif not self._reset_next and (back or jump > self.config.jump_threshold):
            # neither our command nor an announced reset explains it: not a new set point
            if back:
                why = f"the state stamp went back from {self.last_t_ns / NS:.6f} to {t_ns / NS:.6f} s"
            else:
                j = int(np.argmax(np.abs(q - self.last_q)))
                why = (f"the position of joint {j + 1} jumped by {jump:.4g} rad between two states "
                       f"(at {t_ns / NS:.6f} s)")
            if not self.pending_jump:
                self.log("warn", f"{why}, and no reset was announced: not commanding while waiting for one")
            self.pending_jump = f"{why} and the simulator announced no reset"
            return Tick(t_ns, None)  # last_q stays: the next state is judged against the good one
        if self._reset_next:
            self.stop = None
            self.controller.reset(q)
            self._reset_next = False
            self.stale = False
        if self.fault:
            self.log("info", f"joint states fine again after: {self.fault}")
            self.fault = ""
        self.last_q, self.last_qd = q, qd
        p = self.pending
        while p is not None and (p.start_ns == 0 or t_ns >= p.start_ns):
            if self.active is not None or self.stop is not None:
                self._log_splice(p, t_ns)
            if self.active is not None:
                old = self.active
                by = f"goal {p.goal_id or '(topic)'} at {t_ns / NS:.6f} s (sim time)"
                events += self._finish_goal(old, codes.CANCELED if old.stop is not None else codes.PREEMPTED,
                                            f"{self._canceled(old)}; its stop was cut short by {by}"
                                            if old.stop is not None else
                                            f"preempted by {by}, {(t_ns - old.t0_ns) / NS:.4f} s into its "
                                            f"{old.trajectory.duration:.4f} s trajectory")
            self.stop = None
            self.active = self.waiting.pop(0)
            p.t0_ns = p.start_ns or t_ns
            self._last_feedback_ns = None
            p = self.pending
        g = self.active
        desired = None
        tt = -1.0
        if g is not None:
            tt = (t_ns - g.t0_ns) / NS
            desired = self.desired_at(t_ns)
        elif self.stop is not None:
            desired = self.desired_at(t_ns)
        try:
            r = self.controller.step(t_ns / NS, q, qd, desired)
        except NonFiniteStateError as e:
            return self.bad_state(t_ns, str(e))
        self.counts["ticks"] += 1
        self.last_t_ns = t_ns
        d = self.controller.last_desired
        if g is not None:
            ae = np.abs(r.e)  # for the statistics and the path tolerance
            g.stats.add(r.e, r.tau, r.saturated, ae)
            events += self._judge(g, t_ns, tt, r.e, r.ed, ae)
            if (self.active is g and (self._last_feedback_ns is None or
                                      t_ns - self._last_feedback_ns >= self.config.feedback_period * NS)):
                self._last_feedback_ns = t_ns
                events.append(Feedback(g.goal_id, t_ns, tt, d, q, qd))
        elif self.stop is not None and (t_ns - self.stop_t0_ns) / NS >= self.stop.T:
            self.controller.hold(self.stop.final_state().q)
            self.stop = None
        tick = Tick(t_ns, r.tau, r.saturated, r.e, r.ed, d, tt, q, qd, events)
        self.last_tick = tick
        return tick

    def _log_splice(self, p: Goal, t_ns: int) -> None:
        """How continuous the take-over of a moving arm is (a planner should make it exact)."""
        was = self.desired_at(t_ns)
        now = p.trajectory.sample((t_ns - (p.start_ns or t_ns)) / NS)
        jumps = [float(np.max(np.abs(a - b))) for a, b in zip(now, was)]
        level = "info" if max(jumps) <= 1e-9 else "warn"
        self.log(level, f"goal {p.goal_id or '(topic)'} takes over at {t_ns / NS:.6f} s; desired state jumps by "
                        f"{jumps[0]:.3g} rad, {jumps[1]:.3g} rad/s, {jumps[2]:.3g} rad/s^2")

    @staticmethod
    def _canceled(g: Goal) -> str:
        """Why a canceled goal that was running ended: when it was canceled and how it stopped."""
        return (f"canceled by the client at {g.stop_t0_ns / NS:.6f} s (sim time), "
                f"{(g.stop_t0_ns - g.t0_ns) / NS:.4f} s into its {g.trajectory.duration:.4f} s trajectory; "
                f"stopped within the velocity, acceleration and jerk limits in {g.stop.T:.4f} s")

    def _judge(self, g: Goal, t_ns: int, tt: float, e, ed, ae) -> list:
        if g.stop is not None:  # canceled: done when at rest
            if (t_ns - g.stop_t0_ns) / NS >= g.stop.T:
                self.active = None
                self.controller.hold(g.stop.final_state().q)
                return self._finish_goal(g, codes.CANCELED, f"{self._canceled(g)}; at rest and holding at "
                                                            f"{t_ns / NS:.6f} s")
            return []
        tol = g.tolerances
        T = g.trajectory.duration
        if tt < T:
            bad = ae > tol.path_position
            if g.checks_path_velocity:
                bad = bad | (np.abs(ed) > tol.path_velocity)
            if any(bad.tolist()):
                j = int(np.argmax(bad))
                name = g.trajectory.joint_names[j] if g.trajectory.joint_names else f"joint {j}"
                what = (f"position error {e[j]:.4g} rad (tolerance {tol.path_position[j]:g})"
                        if ae[j] > tol.path_position[j] else
                        f"velocity error {ed[j]:.4g} rad/s (tolerance {tol.path_velocity[j]:g})")
                d = self.controller.last_desired
                self.stop = plan_stop(d.q, d.qd, d.qdd, self.config.v_max, self.config.a_max, self.config.j_max)
                self.stop_t0_ns = t_ns
                self.active = None
                return self._finish_goal(g, codes.PATH_TOLERANCE_VIOLATED,
                                         f"{name}: {what} at t = {tt:.4f} s; stopping and holding")
            return []
        ok = np.all(np.abs(e) <= tol.goal_position) and np.all(np.abs(ed) <= tol.goal_velocity)
        if ok or tt > T + tol.goal_time:
            self.active = None
            self.controller.hold(g.trajectory.final_state().q)
            if ok:
                return self._finish_goal(g, codes.SUCCESSFUL, "")
            j = int(np.argmax(np.maximum(np.abs(e) / tol.goal_position, np.abs(ed) / tol.goal_velocity)))
            name = g.trajectory.joint_names[j] if g.trajectory.joint_names else f"joint {j + 1}"
            return self._finish_goal(g, codes.GOAL_TOLERANCE_VIOLATED,
                                     f"{name}: error {e[j]:.4g} rad, {ed[j]:.4g} rad/s is still outside the "
                                     f"goal tolerance ({tol.goal_position[j]:g} rad, {tol.goal_velocity[j]:g} rad/s) "
                                     f"{tol.goal_time:g} s after the end; holding the last point")
        return []

    def bad_state(self, t_ns: int, reason: str) -> Tick:
        """A state that cannot be used: repeat the last good command, abort, then hold."""
        self.counts["bad_states"] += 1
        if reason != self.fault:
            self.log("error", f"bad joint state at t = {t_ns / NS:.6f} s: {reason}")
        self.fault = reason
        if self.last_tick is None or self.stale or self._reset_next or self.lost_to:
            return Tick(t_ns, None)
        events = self._abort_all(codes.ABORTED_BAD_STATE, f"bad joint state: {reason}; holding")
        d = self.controller.last_desired
        if d is not None:
            self.controller.hold(d.q)
        return Tick(t_ns, self.controller.last_command.copy(), events=events)

    # ------------------------------------------------------------ watchdogs
    def state_timeout(self, reason: str) -> list:
        """No states for too long: abort, command nothing until states come back."""
        if self.stale or self.last_t_ns is None:
            return []
        self.stale = True
        self._reset_next = True
        self.log("error", f"{reason}: stopped commanding")
        return self._abort_all(codes.ABORTED_STATE_TIMEOUT, reason)

    def reset_announced(self, t_ns: int) -> None:
        """The simulator announced a reset; its state has stamp ``t_ns`` (/puma_sim/resets)."""
        if int(t_ns) not in self._announced:
            self._announced = (self._announced + [int(t_ns)])[-100:]

    def jump_unexplained(self) -> list:
        """The grace for a pending jump's announcement ran out: a fault. Abort with the reason;
        nothing is commanded until an announced reset."""
        if not self.pending_jump:
            return []
        self.jump_fault = f"{self.pending_jump}: a fault (the arm moved by something else than this controller)"
        self.pending_jump = ""
        self.log("error", f"{self.jump_fault}; not commanding until the simulator announces a reset")
        return self._abort_all(codes.ABORTED_STATE_JUMP, self.jump_fault + "; not commanding until a reset")

    def commander(self, holder: str, ours: str) -> list:
        """The sim's commander changed to ``holder`` ("" = free)."""
        if holder and holder != ours:
            if self.lost_to == holder:
                return []
            self.lost_to = holder
            self.log("error", f"the arm is now commanded by {holder!r}: stopped commanding")
            return self._abort_all(codes.ABORTED_LOST_ARM, f"the arm is now commanded by {holder!r}")
        if self.lost_to:
            self.log("info", f"the arm is free again ({holder or 'no commander'}): holding where it is")
            self.lost_to = ""
            self._reset_next = True
        return []
