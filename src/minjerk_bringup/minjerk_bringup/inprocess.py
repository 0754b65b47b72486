"""The closed loop in one process: the same cores as the ROS graph, called in lockstep.

``./minjerk reproduce`` runs three node processes that talk over DDS. This module
drives the very objects those nodes wrap -- the simulator's :class:`Plant` and
:class:`SimStepper`, the controller's :class:`Supervisor` (law, model, goal checks), the
planner core -- directly, one tick at a time, without rclpy. It mirrors what the nodes
do with each message:

* the sim publishes ``stepper.state`` with ``stepper.stamp_ns``; the controller node
  calls ``supervisor.tick(stamp, q, qd)`` and, when the tick has a command, sends it
  stamped with the state's stamp and its commander id; the sim applies it with
  ``stepper.command`` (lockstep: exactly one step per answered state);
* a goal's trajectory goes through the same conversions as the message (times to
  integer ns, then ``sec + nsec * 1e-9``), :func:`check_trajectory` with the node's
  limits and slack, :func:`resolve_tolerances` and ``supervisor.offer``;
* ``/puma_sim/reset`` is ``stepper.reset``; the controller sees the jump on its next
  tick and resets itself, as in the graph;
* a goal is stamped to start ``start_delay_ns`` after the reset state's stamp.

Because lockstep is deterministic and nothing here depends on wall time, the
per-motion statistics equal the graph run's when both start each motion on the same
tick after its reset (up to the last bits of the law's float dt, which depend on the
absolute sim time; see tests/test_inprocess_vs_graph.py and test/test_inprocess.py).
The engine is also the one studies with many runs use
(:mod:`.study`): limit checks can be set per motion, and what was relaxed is returned.
"""
from __future__ import annotations

import math
import time
import uuid
from dataclasses import dataclass, field

import numpy as np

NS = 1_000_000_000
#: the id this engine's controller commands with (the sim refuses anonymous commands)
COMMANDER_ID = "/ct_pid_controller#00in0pro"
CHECKS = ("position", "velocity", "acceleration", "jerk", "effort")


def _ros_parameters(name: str, node: str) -> dict:
    """What node ``/<node>`` runs with from ``config/<name>``: the file read as the node reads
    it with ``--params-file`` (``/**`` and node-name sections, common.params_file_overrides),
    over the node's SCHEMA defaults (a default that follows from other values, such as the
    sim's initial positions from its robot, is left out: the engine derives it as the node does)."""
    import importlib

    from puma_description import config_file

    from .common import params_file_overrides

    schema = importlib.import_module({"ct_pid_controller": "ct_pid_controller.node", "puma_sim": "puma_sim.node"}[node])
    defaults = {p.name: p.default for p in schema.SCHEMA if not callable(p.default)}
    path = config_file(name)
    given = params_file_overrides([path], f"/{node}")
    if not given:
        raise ValueError(f"{path}: no parameters for /{node} (no {node}, /{node} or /** section)")
    empty = sorted(k for k, v in given.items() if v is None)
    if empty:  # as the node refuses them (minjerk_common.params)
        raise ValueError(f"{path}: parameter {empty[0]} is given without a value (an empty list [] loads as not "
                         "set): leave it out for its default")
    return {**defaults, **given}


def controller_parameters(overrides: dict | None = None) -> dict:
    """The controller's parameters as the node starts with them: config/controller.yaml
    (what the bringup passes), plus ``overrides``."""
    p = _ros_parameters("controller.yaml", "ct_pid_controller")
    for k, v in (overrides or {}).items():
        if k not in p:
            raise ValueError(f"unknown controller parameter {k!r}; known: {sorted(p)}")
        p[k] = v
    bad = [c for c in p["limit_checks"] if c not in CHECKS]
    if bad:
        raise ValueError(f"limit_checks {bad} unknown; choose from {CHECKS}")
    return p


def sim_parameters(profile: str | None = None) -> dict:
    """The simulator's parameters from config/puma_sim.yaml (``profile`` overrides it)."""
    p = _ros_parameters("puma_sim.yaml", "puma_sim")
    if profile is not None:
        p["profile"] = profile
    if p.get("mode", "lockstep") != "lockstep":
        raise ValueError("the in-process engine runs lockstep only")
    return p


@dataclass
class MotionRun:
    """One executed goal: its Finished event, the ticks it was judged on and the
    controller's per-tick stream from the reset on (the ``~/tracking_error`` topic)."""

    kind: str
    goal_id: str
    reset_ns: int
    start_ns: int
    finished: object  # supervisor.Finished
    stamps: np.ndarray  # (m,) s, as the stream's stamps read as float
    trajectory_time: np.ndarray  # (m,)
    error: np.ndarray  # (m, n) position error
    effort: np.ndarray  # (m, n) commanded
    saturated: np.ndarray  # (m, n) bool
    limit_checks: list = field(default_factory=list)
    ticks: int = 0  # ticks from the reset to the end of the hold
    trajectory: object = None  # the controller's Trajectory (the interpolant it tracked)

    @property
    def window(self) -> list:
        """(stamp, trajectory_time, e, tau, saturated) rows, as reproduce's Session collects them."""
        return list(zip(self.stamps.tolist(), self.trajectory_time.tolist(), self.error, self.effort,
                        self.saturated))

    def summary(self):
        """The MotionSummary fields of the goal's result (per joint lists)."""
        from types import SimpleNamespace

        f = self.finished
        return SimpleNamespace(goal_id=f.goal_id, outcome=f.outcome, error_code=int(f.code),
                               error_string=f.reason, samples=int(f.samples), duration=float(f.duration),
                               max_abs_error=[float(x) for x in f.max_abs_error],
                               rms_error=[float(x) for x in f.rms_error],
                               peak_effort=[float(x) for x in f.peak_effort],
                               saturation_count=[int(x) for x in f.saturation_count])


class MotionFailed(RuntimeError):
    """A goal was refused or did not succeed; ``finished`` carries the controller's code and reason."""

    def __init__(self, kind: str, finished):
        self.finished = finished
        super().__init__(f"{kind}: {finished.outcome} (code {finished.code}): {finished.reason}")


class ClosedLoop:
    """Plant + SimStepper + Supervisor in lockstep, configured as the bringup configures the nodes.

    ``plant``: a profile of config/sim.yaml (None = config/puma_sim.yaml's); ``controller``:
    parameter overrides over config/controller.yaml.
    """

    def __init__(self, plant: str | None = None, controller: dict | None = None, table=None, robot=None):
        from ct_pid_controller.feasibility import model_dynamics
        from ct_pid_controller.law import Controller, Friction, make_gains
        from ct_pid_controller.model import build_model
        from ct_pid_controller.supervisor import Supervisor
        from puma_description.robot import load_robot
        from puma_sim.plant import Plant, default_positions, load_sim_config
        from puma_sim.stepping import SimStepper

        self.sim_params = sp = sim_parameters(plant)
        self.params = p = controller_parameters(controller)
        # one robot for the plant and the controller, as the bringup gives every node the same file
        robot = robot if robot is not None else table
        self.table = t = load_robot(robot if robot is not None else sp.get("robot"))
        self.robot = t
        self.n = t.n
        self.joint_names = list(t.joint_names)
        self.plant_config = load_sim_config(sp.get("sim_config") or None, sp["profile"])
        self.plant = Plant(t, self.plant_config, dt=sp["dt"])
        q0 = sp.get("initial_positions")
        self.plant.reset(list(q0) if q0 is not None and robot is None else default_positions(t))
        self.stepper = SimStepper(self.plant, "lockstep", command_timeout=sp["command_timeout"],
                                  command_max_age=sp["command_max_age"],
                                  watchdog_timeout=sp["lockstep_watchdog_timeout"],
                                  throttle_period=sp["log_throttle_period"], clock=lambda: 0.0)
        kw = dict(payload_mass=p["payload_mass"], payload_com=list(p["payload_com"]), mass_scale=p["mass_scale"],
                  armature=p["armature_compensation"])
        model, data = build_model(t, **kw)
        self.friction = Friction.from_robot(t, p["friction_velocity_epsilon"]) if p["friction_compensation"] else None
        self.controller = Controller(model, data, make_gains(p["natural_frequency"], self.n, p["kp"], p["kv"], p["ki"]),
                                     t.tau_max, integral_limit=p["integral_limit"], friction=self.friction,
                                     max_dt=2.0 / p["rate"])
        cm, cd = build_model(t, **kw)
        self.dynamics = model_dynamics(cm, cd, self.friction)
        self.supervisor = Supervisor(self.controller, self._config())
        self.ticks = 0

    # -------------------------------------------------------------- the node's pieces
    def _config(self):
        from ct_pid_controller.supervisor import SupervisorConfig, Tolerances

        p, n, t = self.params, self.n, self.table
        tol = Tolerances(np.full(n, p["path_position_tolerance"]),
                         np.full(n, p["path_velocity_tolerance"] if p["path_velocity_tolerance"] else math.inf),
                         np.full(n, p["goal_position_tolerance"]), np.full(n, p["goal_velocity_tolerance"]),
                         p["goal_time_tolerance"])
        return SupervisorConfig(tol, t.v_max, t.a_max, getattr(t, "j_max", None),
                                policy=p["new_trajectory_policy"], start_tolerance=p["start_tolerance"],
                                jump_threshold=p["state_jump_threshold"], feedback_period=1.0 / p["feedback_rate"])

    def limits(self, checks=None):
        """The node's ``_limits()`` for ``checks`` (default: the limit_checks parameter)."""
        from ct_pid_controller.feasibility import Limits

        checks = set(self.params["limit_checks"] if checks is None else checks)
        bad = checks - set(CHECKS)
        if bad:
            raise ValueError(f"limit checks {sorted(bad)} unknown; choose from {CHECKS}")
        t = self.table
        big = np.full(self.n, math.inf)
        lim = Limits(t.q_min if "position" in checks else -big, t.q_max if "position" in checks else big,
                     t.v_max if "velocity" in checks else big, t.a_max if "acceleration" in checks else big,
                     t.tau_max, getattr(t, "j_max", None) if "jerk" in checks else None)
        return lim, (self.dynamics if "effort" in checks else None)

    def check(self, time, q, qd, qdd, kind: str = "", start_ns: int = 0, checks=None):
        """A goal as the node builds it from an ExecuteTrajectory goal with default tolerances:
        a supervisor Goal, or GoalRefused. ``time`` (s) is rounded to integer ns as the message
        carries it."""
        from ct_pid_controller.feasibility import check_trajectory
        from ct_pid_controller.supervisor import Goal, resolve_tolerances
        from minjerk_common.stamps import seconds_to_ns, split_ns

        sec, nsec = split_ns(seconds_to_ns(time))
        times = sec.astype(float) + nsec * 1e-9  # as the front door (intake.goal_table) reads time_from_start
        limits, dynamics = self.limits(checks)
        traj = check_trajectory(self.joint_names, self.joint_names, times, np.asarray(q, float),
                                np.asarray(qd, float), np.asarray(qdd, float), limits, dynamics,
                                self.params["limit_slack"])
        tol = resolve_tolerances(self.supervisor.config.tolerances, self.joint_names, (), (), 0.0)
        return Goal(uuid.uuid4().hex, traj, kind, int(start_ns), tol)

    # -------------------------------------------------------------------- ticks
    def tick(self):
        """One lockstep tick: the controller answers the current state, the sim applies it."""
        st = self.stepper
        stamp = st.stamp_ns
        s = st.state
        tk = self.supervisor.tick(stamp, s.q, s.qd)
        if tk.command is None:  # lockstep would stand still for ever
            raise RuntimeError(f"the controller sent no command at t = {stamp / NS:.6f} s "
                               f"(mode {self.supervisor.mode!r}, fault {self.supervisor.fault!r})")
        # the law's command is n finite floats in the plant's order: no second validation
        if not st.command((), tk.command, stamp, 0.0, commander=COMMANDER_ID, checked=True):
            raise RuntimeError(f"the sim did not step on the command for t = {stamp / NS:.6f} s: "
                               f"{st.last_error or st.counters.as_dict()}")
        self.ticks += 1
        return stamp, tk

    def reset(self, q) -> int:
        """``/puma_sim/reset``: the arm at ``q``, at rest; returns the reset state's stamp (ns)."""
        ok, msg = self.stepper.reset(list(np.asarray(q, float)), 0.0)
        if not ok:
            raise ValueError(f"/puma_sim/reset refused: {msg}")
        self.supervisor.reset_announced(self.stepper.stamp_ns)  # as /puma_sim/resets announces it
        return self.stepper.stamp_ns

    def run_until(self, t_ns: int) -> None:
        """Tick (no recording) until the state's stamp reaches ``t_ns``."""
        while self.stepper.stamp_ns < t_ns:
            self.tick()

    def execute(self, time, q, qd, qdd, kind: str, q_start, start_delay_ns: int, hold: float,
                checks=None, settle_ns: int = 50_000_000) -> MotionRun:
        """Reset to ``q_start``, hold, run the goal stamped ``reset + start_delay_ns``, then hold
        ``hold`` s of sim time after its result; MotionFailed if it does not succeed."""
        from ct_pid_controller.feasibility import GoalRefused

        reset_ns = self.reset(q_start)
        start_ns = reset_ns + int(start_delay_ns)
        cap = int((start_ns - reset_ns) / (self.plant.dt * NS)) + int((time[-1] + hold + 5.0) / self.plant.dt) + 16
        # the stream's rows; each tick's arrays are fresh (nothing changes them later): keep them
        # and stack once at the end (an append is cheaper than writing into preallocated rows)
        rows = []
        finished = None
        end_ns = None
        goal = None
        ticks = 0
        while True:
            stamp, tk = self.tick()
            ticks += 1
            if tk.e is not None and not tk.repeat:
                if len(rows) == cap:
                    raise RuntimeError(f"{kind}: more ticks than the motion can take ({cap}); a goal that never ends?")
                rows.append((stamp, tk.trajectory_time, tk.e, tk.command, tk.saturated))
            for ev in tk.events:
                if goal is not None and getattr(ev, "goal_id", None) == goal.goal_id and hasattr(ev, "code"):
                    finished = ev
                    end_ns = ev.t_ns
            if finished is not None and finished.code != 0:
                raise MotionFailed(kind, finished)
            if goal is None and stamp >= reset_ns + settle_ns:
                # the goal reaches the controller after the reset has settled, before its start
                try:
                    goal = self.check(time, q, qd, qdd, kind, start_ns, checks)
                except GoalRefused as e:
                    from ct_pid_controller.supervisor import Finished

                    raise MotionFailed(kind, Finished("", kind, e.code, e.reason, stamp, float(time[-1]))) from None
                for ev in self.supervisor.offer(goal):
                    if hasattr(ev, "code"):
                        raise MotionFailed(kind, ev)
            if end_ns is not None and stamp * 1e-9 >= end_ns * 1e-9 + hold:
                break
        stamps, tts, err, eff, sat = zip(*rows)
        sec, nsec = np.divmod(np.array(stamps, np.int64), NS)
        return MotionRun(kind, goal.goal_id, reset_ns, start_ns, finished, sec.astype(float) + nsec * 1e-9,
                         np.array(tts, float), np.array(err, float), np.array(eff, float), np.array(sat, bool),
                         sorted(self.params["limit_checks"] if checks is None else checks), ticks,
                         goal.trajectory)

    def close(self) -> None:
        self.plant.close()


def _settings(loop: ClosedLoop, args, start_delay_ns: int) -> dict:
    return {"plant": loop.plant_config, "mode": "lockstep (in-process)",
            "parameters": {"puma_sim": loop.sim_params, "ct_pid_controller": loop.params},
            "sample_period": args.dt, "hold": args.hold, "start_delay_s": start_delay_ns * 1e-9,
            "commander_id": COMMANDER_ID}


def run_experiment(kinds, duration: float = 1.8, plant: str | None = "realistic", dt: float = 0.001,
                   hold: float = 0.5, start_delay_ns: int | None = None, overrides: dict | None = None,
                   log=None, robot=None) -> dict:
    """The paper's Section 6 experiment in-process: for each kind, reset to the start pose,
    plan it with the planner core, execute it as reproduce does, and compute reproduce's
    metrics. Returns ``{"kinds": {kind: metrics}, "plans": {kind: MotionPlan},
    "runs": {kind: MotionRun}, "timing": {...}, "settings": {...}}``. ``overrides``: per-kind
    controller limit_checks (default: reproduce's BASELINE_OVERRIDES)."""
    from types import SimpleNamespace

    from . import reproduce as R

    log = log or (lambda *_: None)
    args = SimpleNamespace(duration=duration, dt=dt, hold=hold, plant=plant,
                           robot=getattr(robot, "spec", robot) or "puma560")
    start_delay_ns = R.START_DELAY_NS if start_delay_ns is None else int(start_delay_ns)
    overrides = R.BASELINE_OVERRIDES if overrides is None else overrides
    t0 = time.perf_counter()
    loop = ClosedLoop(plant, robot=robot)
    q0 = R.start_joints(loop.table)
    # start-up: the controller takes the sim's first state and holds it (as after bringup)
    loop.run_until(loop.stepper.stamp_ns + 10 * loop.stepper.dt_ns)
    t_up = time.perf_counter() - t0
    sim0, ticks0 = loop.stepper.stamp_ns, loop.ticks
    results, plans, runs = {}, {}, {}
    t_plan = c_plan = 0.0
    t1, c1 = time.perf_counter(), time.process_time()
    try:
        for kind in kinds:
            tp, cp = time.perf_counter(), time.process_time()
            planned = R.plan_kind(kind, q0, args, loop.table)
            t_plan += time.perf_counter() - tp
            c_plan += time.process_time() - cp
            checks = overrides.get(kind, {}).get("ct_pid_controller", {}).get("limit_checks")
            run = loop.execute(planned.time, planned.q, planned.qd, planned.qdd, kind, q0, start_delay_ns, hold,
                               checks)
            s = run.summary()
            plans[kind], runs[kind] = planned, run
            results[kind] = R.metrics(kind, planned, s, run.window, args)
            log(f"  {kind:<28} T = {planned.duration:.3f} s (T_min {planned.t_min:.3f} s), "
                f"{s.outcome}, max|e2| while moving {1e3 * s.max_abs_error[R.JOINT]:.3f} mrad")
    finally:
        wall, cpu = time.perf_counter() - t1, time.process_time() - c1
        sim_s = (loop.stepper.stamp_ns - sim0) / NS
        ticks = loop.ticks - ticks0
        loop.close()
    # wall time is what the user waits; CPU time (this process) says what a loaded machine hides
    timing = {"startup_wall_s": t_up, "run_wall_s": wall, "run_cpu_s": cpu, "planning_wall_s": t_plan,
              "planning_cpu_s": c_plan, "simulated_s": sim_s, "ticks": ticks,
              "realtime_factor": sim_s / wall if wall > 0 else math.nan,
              "realtime_factor_cpu": sim_s / cpu if cpu > 0 else math.nan,
              "realtime_factor_closed_loop": sim_s / (wall - t_plan) if wall > t_plan else math.nan,
              "us_per_tick_cpu": 1e6 * (cpu - c_plan) / max(ticks, 1)}
    return {"kinds": results, "plans": plans, "runs": runs, "timing": timing,
            "settings": _settings(loop, args, start_delay_ns)}
