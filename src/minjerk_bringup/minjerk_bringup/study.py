"""What Section 5 buys, in closed loop (issue 11 section 4): ``./minjerk reproduce --study section5``.

On the Section 6 line, every kind -- the paper's four, the two Section 5 kinds
(``cartesian_minmax_jerk``, ``cartesian_min_energy``) and TOPP-RA's time-optimal
parameterisation of the same line as the reference -- runs for a sweep of durations
from the kind's own minimum up to 1.8 s through the in-process closed loop
(:mod:`.inprocess`: the realistic plant, the controller's Supervisor and law). Each run
records the controller's statistics (max |e|, RMS e, peak torque, saturations) and the
jerk of the curve the controller actually tracks (its quintic Hermite interpolant of
the knots, on the controller's own check resampling): peak |jerk| and the integral of
jerk^2.

Where the trajectories come from:

* the paper's four kinds: the planner core (``planning.plan``), T = 0 giving T_min;
* the Section 5 kinds: :class:`section5.Section5Problem` on the planner's
  :class:`path.CartesianPath` with the torque model (armature and friction), its
  minimum time (``solve(kind, 0)``) the kind's minimum; knots at the sample period plus
  the NLP's interval boundaries;
* ``toppra``: TOPP-RA (velocity and acceleration limits, 201 grid points, constant
  acceleration per grid interval) on samples of the same path; its T is time-optimal
  under v/a only. Longer durations slow it uniformly (s(t) = s_opt(t T_opt / T)), which
  keeps it feasible.

The controller refuses a goal beyond its limits. Each kind runs with all the checks
first; the kinds that cannot pass by construction run with checks relaxed, and every
relaxation is recorded with the refusal that made it necessary: the constant-velocity
line (velocity steps) keeps only the position check, as in ``reproduce``; TOPP-RA
(acceleration steps, unbounded jerk) drops the jerk check, and if its interpolant is
still refused, keeps only the position check; a smooth kind refused at its minimum
(its interpolant passes a limit it touches between two knots) drops the jerk check.

Outputs in ``--out``: ``study.json`` and ``study.csv`` (one row per run), the figures
``study_error_vs_duration.png`` (max |e| and RMS e over all joints against T) and
``study_torque_jerk.png`` (joint 2 torque and jerk over time at the tightest duration
every smooth kind reaches).
"""
from __future__ import annotations

import csv
import json
import math
import pathlib
import time
from dataclasses import dataclass, field

import numpy as np

from . import inprocess

PLANNER_KINDS = ("minmax_jerk", "min_energy", "cartesian_triangular", "cartesian_constant_velocity")
SECTION5_KINDS = ("cartesian_minmax_jerk", "cartesian_min_energy")
TOPPRA = "toppra"
STUDY_KINDS = PLANNER_KINDS + SECTION5_KINDS + (TOPPRA,)
#: the kinds with a continuous acceleration (bounded jerk): the common duration is theirs
SMOOTH_KINDS = ("minmax_jerk", "min_energy", "cartesian_triangular") + SECTION5_KINDS
ALL_CHECKS = list(inprocess.CHECKS)
NO_JERK = ["position", "velocity", "acceleration", "effort"]
#: the checks a kind runs with when all of them refuse it (tried in order); a smooth kind
#: at its minimum may touch a limit that the controller's interpolant passes between knots
RELAXED = {"cartesian_constant_velocity": [["position"]], TOPPRA: [NO_JERK, ["position"]],
           **{k: [NO_JERK] for k in SMOOTH_KINDS}}
DEFAULT_DURATIONS = (1.2, 1.5, 1.8)
T_MAX = 1.8
TOPPRA_GRID = 201
JOINT = 1  # joint 2


@dataclass
class Motion:
    """One kind at one duration: knots for the controller (absolute joint angles)."""

    kind: str
    duration: float
    t_min: float
    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    source: str
    info: dict = field(default_factory=dict)


class Line:
    """The Section 6 line and every kind's trajectories on it."""

    def __init__(self, dt: float = 0.001, table=None, n_intervals: int | None = None):
        from minjerk_planner import ik, kinematics, section5
        from minjerk_planner.dynamics import build_torque_model
        from minjerk_planner.path import CartesianPath
        from puma_description.robot import load_robot

        self.dt = float(dt)
        self.table = table if table is not None else load_robot("puma560")
        d = ik.demo_move(self.table)
        if d.goal_pose is None:
            raise ValueError(f"{self.table.source}: the study needs a demo move with a goal pose (a line)")
        self.configuration = d.configuration
        self.q0 = d.start_joints
        self.goal_pose = d.goal_pose
        self.T0 = ik.for_robot(self.table).fkine(self.q0)
        self.T1 = kinematics.pose_from_pnoa(*self.goal_pose)
        self.path = CartesianPath(self.T0, self.T1, self.q0, self.table, configuration=self.configuration)
        self.tm = build_torque_model(self.table)
        kw = {} if n_intervals is None else {"n_intervals": n_intervals}
        self.problem = section5.Section5Problem(self.path, self.table, self.tm, **kw)
        self._warm = {}
        self._toppra = None

    # ------------------------------------------------------------------ kinds
    def minimum(self, kind: str) -> float:
        """The kind's shortest duration under the limits its trajectory is built with."""
        if kind in PLANNER_KINDS:
            return float(self._plan(kind, 0.0).t_min)
        if kind in SECTION5_KINDS:
            return float(self.problem.minimum_time().t_min)
        if kind == TOPPRA:
            return float(self.toppra().duration)
        raise ValueError(f"unknown study kind {kind!r}; known: {', '.join(STUDY_KINDS)}")

    def motion(self, kind: str, T: float) -> Motion:
        from minjerk_planner import section5
        from minjerk_planner.planning import on_ns_grid, sample_times, with_breakpoints

        if kind in PLANNER_KINDS:
            p = self._plan(kind, T)
            return Motion(kind, float(p.duration), float(p.t_min), p.time, p.q, p.qd, p.qdd, "planning.plan")
        if kind in SECTION5_KINDS:
            at_min = abs(T - self.minimum(kind)) <= 1e-9 * max(T, 1.0)
            traj = self.problem.solve(kind, 0.0 if at_min else T, warm=self._warm.get(kind))
            self._warm[kind] = traj
            t = on_ns_grid(with_breakpoints(sample_times(traj.duration, self.dt), traj.knots[1:-1], self.dt))
            q, qd, qdd, _ = section5.joint_samples(self.path, *traj.path_parameter(t))
            q[0], qd[0], qdd[0] = self.path(np.array([0.0]), 0)[0], 0.0, 0.0
            return Motion(kind, float(traj.duration), self.minimum(kind), t, q, qd, qdd,
                          "section5.Section5Problem on path.CartesianPath",
                          {"ipopt_status": traj.status, "iterations": int(traj.iterations),
                           "solve_time_s": float(traj.solve_time), "cost": float(traj.cost),
                           "peak_ratio": {k: np.asarray(v).tolist() for k, v in traj.peak_ratio.items()}})
        if kind == TOPPRA:
            jt = self.toppra()
            T_opt = float(jt.duration)
            if T < T_opt - 1e-12:
                raise ValueError(f"toppra: duration {T} s is below its time-optimal {T_opt:.6g} s")
            T = max(T, T_opt)
            k = T_opt / T  # uniform slow-down: q(t) = f(k t)
            t = on_ns_grid(sample_times(T, self.dt))
            tt = np.minimum(t * k, T_opt)
            q, qd, qdd = jt(tt, 0), jt(tt, 1) * k, jt(tt, 2) * k * k
            qd[0] = qd[-1] = 0.0
            qdd[-1] = 0.0
            return Motion(kind, T, T_opt, t, q, qd, qdd, f"toppra {TOPPRA_GRID} grid points, v/a limits",
                          {"time_scale": k})
        raise ValueError(f"unknown study kind {kind!r}; known: {', '.join(STUDY_KINDS)}")

    def _plan(self, kind, T):
        from minjerk_planner.planning import MotionRequest, plan

        return plan(MotionRequest(start_joints=self.q0, kind=kind, sample_period=self.dt, goal_pose=self.goal_pose,
                                  duration=T, configuration=self.configuration), self.table)

    def toppra(self):
        """TOPP-RA's time-optimal trajectory of the line under the v/a limits (cached)."""
        if self._toppra is None:
            import toppra
            import toppra.algorithm
            import toppra.constraint

            s = np.linspace(0.0, 1.0, TOPPRA_GRID)
            geom = toppra.SplineInterpolator(s, self.path(s, 0))
            t = self.table
            cons = [toppra.constraint.JointVelocityConstraint(np.column_stack([-t.v_max, t.v_max])),
                    toppra.constraint.JointAccelerationConstraint(np.column_stack([-t.a_max, t.a_max]))]
            algo = toppra.algorithm.TOPPRA(cons, geom, gridpoints=s, parametrizer="ParametrizeConstAccel")
            jt = algo.compute_trajectory(0.0, 0.0)
            if jt is None:
                raise RuntimeError("TOPP-RA found no parameterisation of the Section 6 line")
            self._toppra = jt
        return self._toppra


def tracked_jerk(trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and jerk (m, n) of the controller's interpolant on its check resampling."""
    from ct_pid_controller.feasibility import resample_times

    seg, tau = resample_times(trajectory.times)
    seg = np.append(seg, len(trajectory.times) - 2)
    tau = np.append(tau, trajectory.times[-1] - trajectory.times[-2])
    return trajectory.times[seg] + tau, trajectory.derivatives_at(seg, tau)[3]


def run_one(loop, line: Line, kind: str, T: float, start_delay_ns: int, hold: float) -> dict:
    """One closed-loop run; the row of the results (a refused or failed goal is a row too)."""
    t0 = time.perf_counter()
    m = line.motion(kind, T)
    t_plan = time.perf_counter() - t0
    row = {"kind": kind, "duration": m.duration, "t_min": m.t_min, "source": m.source, **m.info,
           "plan_wall_s": t_plan, "relaxed": [], "refusals": []}
    ladder = [ALL_CHECKS] + RELAXED.get(kind, [])
    for checks in ladder:
        try:
            run = loop.execute(m.time, m.q, m.qd, m.qdd, kind, line.q0, start_delay_ns, hold, checks)
        except inprocess.MotionFailed as e:
            f = e.finished
            row["refusals"].append({"limit_checks": list(checks), "error_code": int(f.code), "reason": f.reason})
            if f.samples:  # it ran and failed (not a refusal): that is the result
                row.update(outcome=f.outcome, error_code=int(f.code), error_string=f.reason,
                           limit_checks=sorted(checks), relaxed=sorted(set(ALL_CHECKS) - set(checks)))
                break
            continue
        row["limit_checks"] = sorted(checks)
        row["relaxed"] = sorted(set(ALL_CHECKS) - set(checks))
        f = run.finished
        tj, jerk = tracked_jerk(run.trajectory)
        e, tau = np.asarray(f.max_abs_error), np.asarray(f.peak_effort)
        row.update(
            outcome=f.outcome, error_code=int(f.code), samples=int(f.samples),
            max_abs_error=float(e.max()), max_abs_error_joint2=float(e[JOINT]),
            rms_error=float(np.sqrt(np.mean(np.asarray(f.rms_error) ** 2))),
            rms_error_joint2=float(f.rms_error[JOINT]),
            peak_torque=float(tau.max()), peak_torque_joint=int(np.argmax(tau / loop.table.tau_max)) + 1,
            peak_torque_ratio=float((tau / loop.table.tau_max).max()),
            saturations=int(np.sum(f.saturation_count)),
            peak_jerk=float(np.abs(jerk).max()), peak_jerk_joint2=float(np.abs(jerk[:, JOINT]).max()),
            jerk_energy=float(np.trapezoid((jerk ** 2).sum(axis=1), tj)),
            jerk_energy_joint2=float(np.trapezoid(jerk[:, JOINT] ** 2, tj)),
            per_joint={"max_abs_error": e.tolist(), "rms_error": np.asarray(f.rms_error).tolist(),
                       "peak_effort": tau.tolist(), "saturation_count": np.asarray(f.saturation_count).tolist()},
        )
        moving = run.trajectory_time >= 0
        row["_series"] = {"t": run.trajectory_time[moving], "torque2": run.effort[moving, JOINT],
                          "jerk_t": tj, "jerk2": jerk[:, JOINT]}
        break
    else:
        row.update(outcome="rejected", error_code=row["refusals"][-1]["error_code"],
                   error_string=row["refusals"][-1]["reason"])
    return row


def sweep(kind_min: float, durations) -> list:
    """The kind's minimum, then every duration above it (and <= T_MAX)."""
    out = [kind_min] + [float(T) for T in durations if T > kind_min * (1 + 1e-9) and T <= T_MAX + 1e-12]
    return sorted(set(round(T, 9) for T in out))


def run_study(kinds=STUDY_KINDS, durations=DEFAULT_DURATIONS, plant: str = "realistic", dt: float = 0.001,
              hold: float = 0.5, start_delay: float = 0.5, n_intervals: int | None = None, log=None,
              robot=None) -> dict:
    """Every kind over its sweep, plus one run each at the common tightest duration."""
    log = log or (lambda *_: None)
    bad = [k for k in kinds if k not in STUDY_KINDS]
    if bad or not kinds:
        raise ValueError(f"unknown study kind(s) {bad}; known: {', '.join(STUDY_KINDS)}")
    t_wall = time.perf_counter()
    line = Line(dt, table=robot, n_intervals=n_intervals)
    loop = inprocess.ClosedLoop(plant, robot=line.table)
    delay_ns = int(round(start_delay * 1e9))
    try:
        minima = {k: line.minimum(k) for k in kinds}
        smooth = [k for k in kinds if k in SMOOTH_KINDS]
        common = math.ceil(max(minima[k] for k in smooth) * 1000) / 1000 if smooth else None
        log("study section5: minimum durations " + ", ".join(f"{k} {v:.4f} s" for k, v in minima.items())
            + (f"; common duration {common:.3f} s" if common else ""))
        rows = []
        for kind in kinds:
            Ts = sweep(minima[kind], list(durations) + ([common] if common else []))
            for T in Ts:
                row = run_one(loop, line, kind, T, delay_ns, hold)
                rows.append(row)
                log(f"  {kind:<28} T = {row['duration']:.4f} s: {row['outcome']}"
                    + (f", max|e| {1e3 * row['max_abs_error']:.4f} mrad, RMS {1e3 * row['rms_error']:.4f} mrad, "
                       f"peak τ {row['peak_torque_ratio']:.2f} τ_max, {row['saturations']} sat, "
                       f"peak jerk {row['peak_jerk']:.4g}" if "max_abs_error" in row else
                       f" ({row.get('error_string', '')})")
                    + (f" [relaxed: {', '.join(row['relaxed'])}]" if row["relaxed"] else ""))
    finally:
        loop.close()
    return {"rows": rows, "minima": minima, "common_duration": common, "kinds": list(kinds),
            "durations": list(durations), "settings": {
                "plant": plant, "sample_period": dt, "hold": hold, "start_delay_s": start_delay,
                "configuration": line.configuration, "n_intervals": line.problem.N, "toppra_grid": TOPPRA_GRID,
                "controller": loop.params, "jerk": "of the controller's quintic Hermite interpolant of the knots, "
                                                  "on its check resampling"},
            "wall_time_s": time.perf_counter() - t_wall}


CSV_COLUMNS = ("kind", "duration", "t_min", "outcome", "max_abs_error", "max_abs_error_joint2", "rms_error",
               "rms_error_joint2", "peak_torque", "peak_torque_ratio", "saturations", "peak_jerk",
               "peak_jerk_joint2", "jerk_energy", "jerk_energy_joint2", "relaxed")


def write(out: pathlib.Path, doc: dict, log=None) -> dict:
    """study.json, study.csv and the two figures; returns the figure descriptions."""
    out.mkdir(parents=True, exist_ok=True)
    made = figures(out, doc)
    rows = [{k: v for k, v in r.items() if k != "_series"} for r in doc["rows"]]
    (out / "study.json").write_text(json.dumps({**doc, "rows": rows, "figures": made}, indent=2, default=float))
    with open(out / "study.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for r in rows:
            w.writerow([";".join(r.get(c, [])) if c == "relaxed" else
                        (f"{r[c]:.9g}" if isinstance(r.get(c), float) else r.get(c, "")) for c in CSV_COLUMNS])
    if log:
        log(f"wrote study.json, study.csv, {', '.join(sorted(made))} to {out}/")
    return made


def figures(out: pathlib.Path, doc: dict) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = {}
    ok = [r for r in doc["rows"] if "max_abs_error" in r]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    for kind in doc["kinds"]:
        rs = sorted((r for r in ok if r["kind"] == kind), key=lambda r: r["duration"])
        if not rs:
            continue
        T = [r["duration"] for r in rs]
        style = "o--" if kind in ("cartesian_constant_velocity", TOPPRA) else "o-"
        axes[0].semilogy(T, [1e3 * r["max_abs_error"] for r in rs], style, label=kind, ms=3)
        axes[1].semilogy(T, [1e3 * r["rms_error"] for r in rs], style, label=kind, ms=3)
    for ax, what in zip(axes, ("max |e| over all joints", "RMS e over all joints")):
        ax.set_xlabel("duration T (s)")
        ax.set_ylabel(f"{what} (mrad)")
        ax.grid(True, which="both", lw=0.4, alpha=0.6)
    axes[0].legend(fontsize=7)
    fig.suptitle("Tracking error against duration (closed loop, in-process, realistic plant)", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "study_error_vs_duration.png")
    plt.close(fig)
    made["study_error_vs_duration.png"] = {"curves": sorted({r["kind"] for r in ok})}

    Tc = doc.get("common_duration")
    at = [r for r in ok if Tc is not None and abs(r["duration"] - Tc) < 1e-9]
    if at:
        fig, axes = plt.subplots(2, 1, figsize=(8, 6.4), dpi=110, sharex=True)
        for r in at:
            s = r["_series"]
            style = "--" if r["kind"] in ("cartesian_constant_velocity", TOPPRA) else "-"
            axes[0].plot(s["t"], s["torque2"], style, lw=1.1, label=r["kind"])
            axes[1].plot(s["jerk_t"], s["jerk2"], style, lw=1.1, label=r["kind"])
        smooth_peak = max((np.abs(r["_series"]["jerk2"]).max() for r in at if r["kind"] in SMOOTH_KINDS), default=None)
        if smooth_peak:
            axes[1].set_ylim(-1.5 * smooth_peak, 1.5 * smooth_peak)
            axes[1].annotate("non-smooth kinds clipped", xy=(0.01, 0.03), xycoords="axes fraction", fontsize=7)
        axes[0].set_ylabel("joint 2 commanded torque (N m)")
        axes[1].set_ylabel("joint 2 jerk tracked (rad/s³)")
        axes[1].set_xlabel("time since the motion started (s)")
        for ax in axes:
            ax.grid(True, lw=0.4, alpha=0.6)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"Torque and jerk at T = {Tc:.3f} s (the tightest duration every smooth kind reaches)",
                     fontsize=10)
        fig.tight_layout()
        fig.savefig(out / "study_torque_jerk.png")
        plt.close(fig)
        made["study_torque_jerk.png"] = {"duration": Tc, "curves": [r["kind"] for r in at]}
    return made


def main_args(args) -> int:
    """``reproduce --study section5``: run, write, print."""
    import sys

    def log(msg=""):
        print(msg, flush=True)

    kinds = [k.strip() for k in args.study_kinds.split(",") if k.strip()] if args.study_kinds else list(STUDY_KINDS)
    durations = [float(x) for x in args.durations.split(",")] if args.durations else list(DEFAULT_DURATIONS)
    try:
        from .common import load_robot_arg

        doc = run_study(kinds, durations, plant=args.plant, dt=args.dt, hold=args.hold, log=log,
                        robot=load_robot_arg(args))
    except ValueError as e:
        print(f"minjerk reproduce --study: {e}", file=sys.stderr)
        return 2
    write(pathlib.Path(args.out), doc, log)
    return 0
