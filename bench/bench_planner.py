#!/usr/bin/env python
"""Speed of the paper's joint-space planners against Ruckig (not a test).

Prints markdown tables (goals: bench/README.md):

1. One 6-joint rest-to-rest plan sampled at 1 kHz (~2 s of motion): our
   ``minmax_jerk`` and ``min_energy`` (timing by ``t_min`` + closed-form
   profile evaluation) vs Ruckig computing and sampling a jerk-limited
   trajectory for the same joints. Ruckig gets the table's velocity and
   acceleration limits and, per joint, ``max_jerk`` = the peak jerk of the
   synchronised ``minmax_jerk`` profile (``32 |S_i| / T^3``), so both produce
   a motion of the same duration under the same limits.
2. 10,000 random motions (q0, qf uniform within the table's joint limits):
   one vectorised call (``t_min`` + closed-form peaks, optionally 100 samples
   per motion) vs a Python loop of Ruckig ``calculate()`` calls.
1b. The same from a goal pose: ``planning.plan(MotionRequest(..., goal_pose=(p, n, o, a)))``
   (IK + timing + profile) for the paper's Section 6 move, against Ruckig on the
   joint motion to our IK solution.
3. Ruckig's time-optimal duration / our ``t_min`` over the same random motions.
1c. The Section 6 Cartesian plan (``cartesian_triangular``, 181 samples, from the
   pose goal) against TOPP-RA's time-optimal parameterisation of the same line
   (a SplineInterpolator through our path object's samples, the table's v/a limits,
   200 grid points, algorithm TOPPRA), in the same run.
4. Resource budget: peak RSS and time of the largest request the sample cap allows,
   per kind, in a child process each (with and without the node's message building).

The per-plan call goes through ``plan_joints(kind, q0, qf, dt)``: if
``minjerk_planner.planning`` provides ``plan_joints`` (or ``plan_joint``) it is
used as is; otherwise a local stand-in built on ``profiles`` + ``timing``.

Run:  source scripts/env.sh && python bench/bench_planner.py
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from typing import NamedTuple

import numpy as np
import ruckig

from benchlib import median_time  # bench/ is on sys.path

from minjerk_planner import profiles, timing
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK
from puma_description import load_table

TABLE = load_table()
V_MAX = np.asarray(TABLE.v_max, float)
A_MAX = np.asarray(TABLE.a_max, float)
Q_MIN = np.asarray(TABLE.q_min, float)
Q_MAX = np.asarray(TABLE.q_max, float)
DOF = len(V_MAX)
KINDS = (MINMAX_JERK, MIN_ENERGY)
# Ruckig's max_jerk = our peak jerk * (1 + JERK_SLACK). Exactly at equality the
# time-optimal profile degenerates (zero-length constant-acceleration/velocity phases)
# and Ruckig raises "error in step 1" on a good share of random motions (counted below).
JERK_SLACK = 1e-6


# --------------------------------------------------------------------------- planner under test
class _Plan(NamedTuple):
    """The fields of minjerk_planner.planning.MotionPlan this bench uses."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    qddd: np.ndarray
    duration: float


def _local_plan_joints(kind, q0, qf, dt, table):
    """Stand-in for minjerk_planner.planning.plan_joints: t_min + profile evaluation.

    Samples every ``dt`` from 0 to the first sample at or after T (at rest after T).
    """
    q0 = np.asarray(q0, float)
    S = np.asarray(qf, float) - q0
    T = float(timing.t_min(kind, S, table.v_max, table.a_max))
    t = np.arange(int(np.ceil(T / dt - 1e-9)) + 1) * dt
    r = profiles.evaluate(kind, S, T, t)
    return _Plan(t, q0 + r.q, r.qd, r.qdd, r.qddd, T)


def _find_planner():
    """The lead's planner if it imports, else the local stand-in (and why)."""
    try:
        from minjerk_planner import planning  # IK + timing + profile, provided by the lead
    except ImportError as e:
        return _local_plan_joints, f"local stand-in (profiles + timing; minjerk_planner.planning: {e})"
    fn = getattr(planning, "plan_joints", None)
    if not callable(fn):
        return _local_plan_joints, "local stand-in (minjerk_planner.planning has no plan_joints)"
    return fn, "minjerk_planner.planning.plan_joints"


# plan_joints(kind, q0, qf, dt, table) -> object with .time .q .qd .qdd .qddd .duration
plan_joints, PLANNER_NAME = _find_planner()
PLANNER_SHORT = "planning.plan_joints" if PLANNER_NAME.startswith("minjerk") else "local stand-in"


# --------------------------------------------------------------------------- helpers
def peak_jerk(kind, S, T):
    """Per-joint peak |jerk| of the synchronised profile (closed form)."""
    return profiles.peaks(kind, S, T).jerk


def ruckig_jerk(jerk):
    return np.asarray(jerk) * (1.0 + JERK_SLACK)


def ruckig_objects(jerk):
    otg = ruckig.Ruckig(DOF)
    inp = ruckig.InputParameter(DOF)
    traj = ruckig.Trajectory(DOF)
    inp.max_velocity = V_MAX
    inp.max_acceleration = A_MAX
    inp.max_jerk = jerk
    return otg, inp, traj


def ruckig_plan_sampled(otg, inp, traj, t):
    res = otg.calculate(inp, traj)
    if res not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise RuntimeError(f"ruckig failed: {res}")
    s = np.array([traj.at_time(tk) for tk in t])  # (m, 3, dof): position, velocity, acceleration
    return s[:, 0], s[:, 1], s[:, 2]


def fmt_t(sec):
    if sec < 1e-3:
        return f"{sec * 1e6:.1f} µs"
    if sec < 1:
        return f"{sec * 1e3:.2f} ms"
    return f"{sec:.2f} s"


# --------------------------------------------------------------------------- 1. one plan at 1 kHz
def bench_single(repeats, dt=1e-3):
    # A long, mostly joint-1 acceleration-limited move: minmax_jerk T_min = 2.0 s.
    q0 = np.array([-2.5, -0.5, 0.5, -1.5, -1.2, -2.0])
    qf = np.array([2.5, 2.0, -2.0, 1.5, 1.2, 2.0])
    S = qf - q0
    Tb = float(timing.t_min(MINMAX_JERK, S, V_MAX, A_MAX))
    jerk = peak_jerk(MINMAX_JERK, S, Tb)
    otg, inp, traj = ruckig_objects(ruckig_jerk(jerk))
    inp.current_position = q0
    inp.target_position = qf

    rows = []
    plans = {}
    for kind in KINDS:
        plans[kind] = plan_joints(kind, q0, qf, dt, TABLE)
        tt = median_time(lambda: plan_joints(kind, q0, qf, dt, TABLE), repeats)
        rows.append((f"ours `{kind}` ({PLANNER_SHORT})", plans[kind].duration, len(plans[kind].time), tt))
    bb = plans[MINMAX_JERK]
    t_r = bb.time  # Ruckig is sampled at exactly the minmax_jerk plan's sample times
    t_ruckig = median_time(lambda: ruckig_plan_sampled(otg, inp, traj, t_r), repeats)
    t_calc = median_time(lambda: otg.calculate(inp, traj), repeats)
    rows.append(("Ruckig: calculate() + at_time() per sample", traj.duration, len(t_r), t_ruckig))
    rows.append(("Ruckig: calculate() alone (no samples)", traj.duration, 0, t_calc))

    # Cross-check: with max_jerk = the bang-bang's own peak jerk, Ruckig's time-optimal
    # trajectory *is* the bang-bang profile (it is the jerk-only minimum-time motion).
    pr, vr, ar = ruckig_plan_sampled(otg, inp, traj, t_r)
    dev = (np.abs(pr - bb.q).max(), np.abs(vr - bb.qd).max() / np.abs(bb.qd).max(),
           np.abs(ar - bb.qdd).max() / np.abs(bb.qdd).max())
    note = (f"Ruckig duration {traj.duration:.6f} s vs minmax_jerk T_min {Tb:.6f} s. Max deviation of "
            f"Ruckig's samples from our minmax_jerk samples: position {dev[0]:.1e} rad, velocity "
            f"{dev[1]:.1e}, acceleration {dev[2]:.1e} (relative to their peaks).")

    print(f"### 1a. One 6-joint rest-to-rest plan to a joint goal, sampled at {1 / dt:.0f} Hz "
          f"(median of {repeats} repeats)\n")
    print(f"Move: q0 = {np.round(q0, 3).tolist()}, qf = {np.round(qf, 3).tolist()} rad. "
          f"Ruckig: table v_max, a_max; max_jerk = (1 + {JERK_SLACK:g}) 32 |S_i| / T^3 with "
          f"T = minmax_jerk T_min, = {np.round(jerk, 3).tolist()} rad/s^3.\n")
    print("| planner | duration [s] | samples | time per plan | Ruckig (calculate + samples) / this |")
    print("|---|---:|---:|---:|---:|")
    for name, T, n, tt in rows:
        print(f"| {name} | {T:.4f} | {n} | {fmt_t(tt)} | {t_ruckig / tt:.1f}x |")
    print()
    print(note + "\n")


# --------------------------------------------------------------------------- 1b. one plan from a pose goal
# The paper's Section 6 move (Paul's p, n, o, a in the base frame): start = IK of SEC6_START
# in SEC6_CONFIGURATION, goal pose SEC6_GOAL with the same orientation, duration 1.8 s.
SEC6_NOA = ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
SEC6_START, SEC6_GOAL = (0.0, 0.4, 0.2), (0.4, 0.4, -0.2)
SEC6_CONFIGURATION, SEC6_DURATION = "right up flip", 1.8


def bench_single_pose(repeats, dt=1e-3):
    """``planning.plan`` from a goal pose (IK + timing + profile) vs Ruckig on the joint motion."""
    try:
        from minjerk_planner import kinematics
        from minjerk_planner.planning import MotionRequest, plan
        from minjerk_planner.planning import plan_joints as planning_plan_joints
    except ImportError as e:
        print(f"### 1b. Pose goal: skipped (minjerk_planner.planning / kinematics: {e})\n")
        return
    n, o, a = SEC6_NOA
    q0, _ = kinematics.ikine(kinematics.pose_from_pnoa(SEC6_START, n, o, a), TABLE,
                             configuration=SEC6_CONFIGURATION)
    goal = (SEC6_GOAL, n, o, a)
    T = SEC6_DURATION

    def req(kind):
        return MotionRequest(start_joints=q0, kind=kind, sample_period=dt, goal_pose=goal, duration=T,
                             configuration=SEC6_CONFIGURATION)

    rows, plans = [], {}
    for kind in KINDS:
        r = req(kind)
        plans[kind] = p = plan(r, TABLE)
        tt = median_time(lambda: plan(r, TABLE), repeats)
        rows.append((f"ours `{kind}`: `plan()` from the goal pose (IK + timing + profile)", p.duration,
                     len(p.time), tt))
        qf = p.q[-1].copy()
        tj = median_time(lambda: planning_plan_joints(kind, q0, qf, dt, TABLE, duration=T), repeats)
        rows.append((f"ours `{kind}`: `plan_joints()` to that IK solution (no IK)", p.duration,
                     len(p.time), tj))
    qf = plans[MINMAX_JERK].q[-1]
    jerk = peak_jerk(MINMAX_JERK, qf - q0, T)
    otg, inp, traj = ruckig_objects(ruckig_jerk(jerk))
    inp.current_position = q0
    inp.target_position = qf
    bb = plans[MINMAX_JERK]
    t_ruckig = median_time(lambda: ruckig_plan_sampled(otg, inp, traj, bb.time), repeats)
    t_calc = median_time(lambda: otg.calculate(inp, traj), repeats)
    rows.append(("Ruckig: calculate() + at_time() per sample (joint goal = our IK solution)",
                 traj.duration, len(bb.time), t_ruckig))
    rows.append(("Ruckig: calculate() alone (no samples)", traj.duration, 0, t_calc))
    pr, vr, ar = ruckig_plan_sampled(otg, inp, traj, bb.time)
    dev = (np.abs(pr - bb.q).max(), np.abs(vr - bb.qd).max() / np.abs(bb.qd).max(),
           np.abs(ar - bb.qdd).max() / np.abs(bb.qdd).max())

    print(f"### 1b. One 6-joint plan from a pose goal (IK, timing, profile), sampled at {1 / dt:.0f} Hz "
          f"(median of {repeats} repeats)\n")
    print(f"The paper's Section 6 move: start = IK of p = {SEC6_START} in \"{SEC6_CONFIGURATION}\" "
          f"= {np.round(q0, 3).tolist()} rad; goal p = {SEC6_GOAL}, n = {n}, o = {o}, a = {a}, the same "
          f"configuration; duration {T} s (T_min: `minmax_jerk` {plans[MINMAX_JERK].t_min:.4f} s, "
          f"`min_energy` {plans[MIN_ENERGY].t_min:.4f} s). Ruckig has no IK: it gets our IK solution "
          f"qf = {np.round(qf, 3).tolist()} rad, the table's v_max, a_max and max_jerk = "
          f"(1 + {JERK_SLACK:g}) 32 |S_i| / T^3 at T = {T} s = {np.round(jerk, 3).tolist()} rad/s^3.\n")
    print("| planner | duration [s] | samples | time per plan | Ruckig (calculate + samples) / this |")
    print("|---|---:|---:|---:|---:|")
    for name, d, m, tt in rows:
        print(f"| {name} | {d:.4f} | {m} | {fmt_t(tt)} | {t_ruckig / tt:.1f}x |")
    print()
    print(f"Ruckig duration {traj.duration:.6f} s vs our {T} s. Max deviation of Ruckig's samples from "
          f"our minmax_jerk samples: position {dev[0]:.1e} rad, velocity {dev[1]:.1e}, acceleration "
          f"{dev[2]:.1e} (relative to their peaks).\n")


# --------------------------------------------------------------------------- 1c. Cartesian plan vs TOPP-RA
def bench_cartesian_vs_toppra(repeats, dt=0.01, grid_points=200):
    """``plan()`` of the Section 6 line (``cartesian_triangular``, T = 1.8 s, 181 samples, from the
    pose goal) against TOPP-RA's time-optimal parameterisation of the same line and limits."""
    try:
        import toppra
        import toppra.algorithm as ta
        import toppra.constraint as tc
        from minjerk_planner import kinematics
        from minjerk_planner.path import CartesianPath
        from minjerk_planner.planning import MotionRequest, plan
    except ImportError as e:
        print(f"### 1c. Cartesian plan vs TOPP-RA: skipped ({e})\n")
        return
    toppra.setup_logging("WARNING")
    n, o, a = SEC6_NOA
    T0 = kinematics.pose_from_pnoa(SEC6_START, n, o, a)
    T1 = kinematics.pose_from_pnoa(SEC6_GOAL, n, o, a)
    q0, _ = kinematics.ikine(T0, TABLE, configuration=SEC6_CONFIGURATION)
    rows = {}
    for kind, duration in (("cartesian_triangular", SEC6_DURATION), ("cartesian_triangular", 0.0),
                           ("cartesian_constant_velocity", SEC6_DURATION)):
        r = MotionRequest(start_joints=q0, kind=kind, sample_period=dt, goal_pose=(SEC6_GOAL, n, o, a),
                          duration=duration)
        p = plan(r, TABLE)
        rows[(kind, duration)] = (p, median_time(lambda: plan(r, TABLE), repeats))
    p_ours, t_ours = rows[("cartesian_triangular", SEC6_DURATION)]
    t_path = median_time(lambda: CartesianPath(T0, T1, q0, TABLE), repeats)

    path = CartesianPath(T0, T1, q0, TABLE)
    s_way, q_way = path.s_grid, path.grid[0]  # the path object's samples (its check grid)
    vlim = np.column_stack([-V_MAX, V_MAX])
    alim = np.column_stack([-A_MAX, A_MAX])
    gridpoints = np.linspace(0.0, 1.0, grid_points)

    def toppra_solve(spline=None):
        sp = spline if spline is not None else toppra.SplineInterpolator(s_way, q_way)
        inst = ta.TOPPRA([tc.JointVelocityConstraint(vlim), tc.JointAccelerationConstraint(alim)], sp,
                         gridpoints=gridpoints, parametrizer="ParametrizeConstAccel")
        return inst.compute_trajectory(0.0, 0.0)

    def toppra_sampled(spline=None):
        traj = toppra_solve(spline)
        t = np.linspace(0.0, traj.duration, len(p_ours.time))
        return traj, traj(t), traj(t, 1), traj(t, 2)

    spline = toppra.SplineInterpolator(s_way, q_way)
    # The headline ratio from alternating calls (ours, TOPP-RA, ours, ...), so that both sides
    # meet the same phases of a shared machine; the median of the per-pair ratios.
    r_ours = MotionRequest(start_joints=q0, kind="cartesian_triangular", sample_period=dt,
                           goal_pose=(SEC6_GOAL, n, o, a), duration=SEC6_DURATION)
    pairs = np.empty((repeats, 2))
    for i in range(repeats + 3):
        t0 = time.perf_counter()
        plan(r_ours, TABLE)
        t1 = time.perf_counter()
        toppra_solve()
        t2 = time.perf_counter()
        if i >= 3:
            pairs[i - 3] = t1 - t0, t2 - t1
    pair_ratio = float(np.median(pairs[:, 0] / pairs[:, 1]))
    t_topp = median_time(toppra_solve, repeats)
    t_topp_noss = median_time(lambda: toppra_solve(spline), repeats)
    t_topp_s = median_time(toppra_sampled, repeats)
    traj, qt, qdt, qddt = toppra_sampled()
    fine = np.linspace(0.0, traj.duration, 20001)
    v_ratio = (np.abs(traj(fine, 1)) / V_MAX).max()
    a_ratio = (np.abs(traj(fine, 2)) / A_MAX).max()
    end_err = np.abs(qt[-1] - p_ours.q[-1]).max()

    print(f"### 1c. The Section 6 Cartesian line: `plan()` vs TOPP-RA (median of {repeats} repeats)\n")
    print(f"Our plan: `cartesian_triangular` from the goal pose, T = {SEC6_DURATION} s, dt = {dt} s "
          f"({len(p_ours.time)} samples): path (IK on the check grid + checks), T_min from the cached "
          f"derivatives, samples. TOPP-RA {getattr(toppra, '__version__', '')}: SplineInterpolator "
          f"through our path object's {len(s_way)} check-grid samples g(s), JointVelocityConstraint + "
          f"JointAccelerationConstraint with the table's v_max, a_max, algorithm TOPPRA on "
          f"{grid_points} grid points, compute_trajectory(0, 0).\n")
    print("| what | duration [s] | time per call | ours `plan()` / this |")
    print("|---|---:|---:|---:|")
    for (kind, d), (p, tt) in rows.items():
        what = f"ours `plan()` `{kind}`, " + ("T = T_min" if d == 0 else f"T = {d} s")
        print(f"| {what}, {len(p.time)} samples | {p.duration:.4f} | {fmt_t(tt)} | {t_ours / tt:.2f} |")
    print(f"| ours: `CartesianPath(...)` alone (IK + checks on {len(s_way)} points) | — | {fmt_t(t_path)} | "
          f"{t_ours / t_path:.2f} |")
    print(f"| TOPP-RA: spline + TOPPRA + compute_trajectory | {traj.duration:.4f} | {fmt_t(t_topp)} | "
          f"**{t_ours / t_topp:.2f}** |")
    print(f"| TOPP-RA: the same with the spline built beforehand | {traj.duration:.4f} | "
          f"{fmt_t(t_topp_noss)} | {t_ours / t_topp_noss:.2f} |")
    print(f"| TOPP-RA: spline + TOPPRA + compute_trajectory + {len(p_ours.time)} samples | "
          f"{traj.duration:.4f} | {fmt_t(t_topp_s)} | {t_ours / t_topp_s:.2f} |")
    print()
    print(f"Alternating calls ({repeats} pairs): ours {fmt_t(float(np.median(pairs[:, 0])))}, TOPP-RA "
          f"(spline + TOPPRA + compute_trajectory) {fmt_t(float(np.median(pairs[:, 1])))}; median per-pair "
          f"ratio ours / TOPP-RA **{pair_ratio:.2f}** (goal <= 2), ours min {fmt_t(float(pairs[:, 0].min()))} "
          f"vs TOPP-RA min {fmt_t(float(pairs[:, 1].min()))}.\n")
    print(f"TOPP-RA's time-optimal duration {traj.duration:.4f} s vs our `cartesian_triangular` T_min "
          f"{rows[('cartesian_triangular', 0.0)][0].t_min:.4f} s; its peak |v|/v_max {v_ratio:.4f}, "
          f"|a|/a_max {a_ratio:.4f} (on 20001 points); end point vs ours {end_err:.1e} rad.\n")


# --------------------------------------------------------------------------- 4. resource budget
BUDGET_CHILD = r"""
import json, resource, sys, time
from minjerk_planner import kinematics as kin
from minjerk_planner.planning import MAX_SAMPLES, MotionRequest, plan
from puma_description import load_table

def peak_rss_kB():
    # VmHWM: this process image's peak RSS (ru_maxrss would carry the parent's peak across fork + exec).
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

kind, with_msg = sys.argv[1], sys.argv[2] == "1"
table = load_table()
N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
q0 = kin.ikine(kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A), table, "right up flip")[0]
goal = ((0.4, 0.4, -0.2), N, O, A)
plan(MotionRequest(start_joints=q0, kind=kind, sample_period=0.01, goal_pose=goal, duration=1.8), table)
if with_msg:
    from minjerk_planner.node import to_joint_trajectory
base = peak_rss_kB()
req = MotionRequest(start_joints=q0, kind=kind, sample_period=1.8 / (MAX_SAMPLES - 3), goal_pose=goal,
                    duration=1.8)
t0 = time.perf_counter()
p = plan(req, table)
t1 = time.perf_counter()
if with_msg:
    to_joint_trajectory(p, table.joint_names)
t2 = time.perf_counter()
print(json.dumps({"samples": int(p.time.size), "base_kB": base, "plan_s": t1 - t0, "msg_s": t2 - t1,
                  "peak_kB": peak_rss_kB()}))
"""


def bench_budget():
    """Peak RSS (child process, ``resource.getrusage``) of the largest request the cap allows."""
    import json
    import subprocess
    import sys

    from minjerk_planner.planning import KINDS as ALL_KINDS, MAX_SAMPLES

    print(f"### 4. Resource budget: the largest allowed request ({MAX_SAMPLES} samples, Section 6 move, "
          "T = 1.8 s), one child process each; peak RSS = its VmHWM\n")
    print("| kind | samples | `plan()` | peak RSS, `plan()` | + node's `to_joint_trajectory` | peak RSS, both |")
    print("|---|---:|---:|---:|---:|---:|")
    for kind in ALL_KINDS:
        row = []
        for with_msg in ("0", "1"):
            r = subprocess.run([sys.executable, "-c", BUDGET_CHILD, kind, with_msg], capture_output=True,
                               text=True, timeout=600)
            if r.returncode != 0:
                print(f"| {kind} | failed: {r.stderr.strip().splitlines()[-1]} |||||")
                break
            row.append(json.loads(r.stdout))
        else:
            a, b = row
            print(f"| `{kind}` | {a['samples']} | {a['plan_s']:.2f} s | {a['peak_kB'] / 1024:.0f} MB "
                  f"(imports {a['base_kB'] / 1024:.0f} MB) | {b['msg_s']:.1f} s | {b['peak_kB'] / 1024:.0f} MB |")
    print()


# --------------------------------------------------------------------------- 2./3. random motions
def plan_batch(kind, q0, qf):
    S = qf - q0
    T = timing.t_min(kind, S, V_MAX, A_MAX)
    return T, profiles.peaks(kind, S, T)


def plan_batch_sampled(kind, q0, qf, m=100):
    S = qf - q0
    T = timing.t_min(kind, S, V_MAX, A_MAX)
    # One time grid per motion, shape (M, m): evaluate broadcasts it against T (M,).
    t = np.linspace(0.0, 1.0, m)[None, :] * T[:, None]
    return T, profiles.evaluate(kind, S, T, t)


def ruckig_batch(q0, qf, jerk, samples=0):
    """Loop of Ruckig calculate() over motions; jerk is (M, dof). Durations (NaN = failed)."""
    otg, inp, traj = ruckig_objects(jerk[0])
    M = len(q0)
    dur = np.empty(M)
    q0l, qfl, jl = q0.tolist(), qf.tolist(), jerk.tolist()  # Ruckig's inputs are lists
    s01 = np.linspace(0.0, 1.0, samples) if samples else None
    ok = (ruckig.Result.Working, ruckig.Result.Finished)
    for i in range(M):
        inp.current_position = q0l[i]
        inp.target_position = qfl[i]
        inp.max_jerk = jl[i]
        try:
            if otg.calculate(inp, traj) not in ok:
                dur[i] = np.nan
                continue
        except ruckig.RuckigError:
            dur[i] = np.nan
            continue
        dur[i] = traj.duration
        if samples:
            _ = [traj.at_time(tk) for tk in s01 * dur[i]]
    return dur


def trapezoid_time(S):
    """Time-optimal rest-to-rest with |v| <= v_max, |a| <= a_max only (jerk unbounded)."""
    S = np.abs(S)
    tri = S <= V_MAX**2 / A_MAX
    Ti = np.where(tri, 2.0 * np.sqrt(S / A_MAX), S / V_MAX + V_MAX / A_MAX)
    return Ti.max(axis=-1)


def bench_random(M, repeats, seed):
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(Q_MIN, Q_MAX, size=(M, DOF))
    qf = rng.uniform(Q_MIN, Q_MAX, size=(M, DOF))
    S = qf - q0

    # The (M, m) time grid relies on evaluate() broadcasting t of shape (M, m) (its
    # docstring documents (m,)): check it once against per-motion calls.
    for kind in KINDS:
        T, r = plan_batch_sampled(kind, q0[:3], qf[:3], m=7)
        for i in range(3):
            one = profiles.evaluate(kind, S[i], T[i], np.linspace(0, 1, 7) * T[i])
            np.testing.assert_allclose(r.q[i], one.q, rtol=0, atol=1e-12)

    Tb, pb = plan_batch(MINMAX_JERK, q0, qf)
    Tq, pq = plan_batch(MIN_ENERGY, q0, qf)
    jb, jq = ruckig_jerk(pb.jerk), ruckig_jerk(pq.jerk)  # (M, dof)

    t_r = median_time(lambda: ruckig_batch(q0, qf, jb), 3, warmup=1)
    t_rs = median_time(lambda: ruckig_batch(q0, qf, jb, samples=100), 1, warmup=0)
    rows = []  # (name, total time, the Ruckig time for the same output)
    for kind in KINDS:
        tt = median_time(lambda: plan_batch(kind, q0, qf), repeats)
        rows.append((f"ours `{kind}`: t_min + closed-form peaks, one vectorised call", tt, t_r))
    for kind in KINDS:
        tt = median_time(lambda: plan_batch_sampled(kind, q0, qf), max(3, repeats // 4), warmup=1)
        rows.append((f"ours `{kind}`: + 100 samples per motion (pos, vel, acc, jerk), one call", tt, t_rs))
    rows.append(("Ruckig: Python loop of calculate() (max_jerk = minmax_jerk peak jerk)", t_r, t_r))
    rows.append(("Ruckig: loop of calculate() + 100 at_time() (pos, vel, acc) per motion", t_rs, t_rs))

    print(f"### 2. {M} random motions (q0, qf uniform within the joint limits; seed {seed})\n")
    print("Ruckig's inputs are converted to Python lists before the timed loop. Speed-up is "
          "against the Ruckig row with the same output (plan only / plan + 100 samples).\n")
    print("| planner | total | per motion | speed-up vs Ruckig |")
    print("|---|---:|---:|---:|")
    for name, tt, ref in rows:
        print(f"| {name} | {fmt_t(tt)} | {fmt_t(tt / M)} | {ref / tt:.1f}x |")
    print()

    # ---- 3. durations: Ruckig time-optimal vs our t_min
    d_bb = ruckig_batch(q0, qf, jb)  # jerk bound = the bang-bang's own peak jerk per joint
    fail_exact = int(np.isnan(ruckig_batch(q0, qf, pb.jerk)).sum())  # ... with no slack
    d_q = ruckig_batch(q0, qf, jq)  # jerk bound = the quintic's own peak jerk per joint
    # A fixed per-joint jerk limit (median over the motions of the bang-bang's peak jerk);
    # our profiles then need T = max(t_min, max_i (c_j |S_i| / J_i)^(1/3)).
    J_fix = np.median(pb.jerk, axis=0)
    d_fix = ruckig_batch(q0, qf, np.broadcast_to(J_fix, (M, DOF)))
    TbJ = np.maximum(Tb, np.cbrt(32.0 * np.abs(S) / J_fix).max(axis=1))
    TqJ = np.maximum(Tq, np.cbrt(60.0 * np.abs(S) / J_fix).max(axis=1))
    T_trap = trapezoid_time(S)
    failed = int(np.isnan(d_bb).sum() + np.isnan(d_q).sum() + np.isnan(d_fix).sum())

    def stats(num, den):
        r = num / den
        r = r[np.isfinite(r)]
        return np.median(r), np.percentile(r, 5), np.percentile(r, 95), r.max()

    comp = [
        ("`minmax_jerk` t_min", "v, a + max_jerk = its own peak jerk 32 abs(S_i)/T^3", d_bb, Tb),
        ("`min_energy` t_min", "v, a + max_jerk = its own peak jerk 60 abs(S_i)/T^3", d_q, Tq),
        ("`minmax_jerk` t_min", "v, a only (jerk unbounded: analytic trapezoid)", T_trap, Tb),
        ("`min_energy` t_min", "v, a only (jerk unbounded: analytic trapezoid)", T_trap, Tq),
        ("`minmax_jerk`, T stretched to meet J_fix", "v, a + fixed J_fix", d_fix, TbJ),
        ("`min_energy`, T stretched to meet J_fix", "v, a + fixed J_fix", d_fix, TqJ),
    ]
    print(f"### 3. Time-optimal duration (Ruckig; analytic when jerk is unbounded) / ours, "
          f"over the {M} motions\n")
    print(f"J_fix = per-joint median of the minmax_jerk peak jerk = {np.round(J_fix, 2).tolist()} rad/s^3. "
          f"Ruckig failures: {failed} (with max_jerk exactly = the minmax_jerk peak jerk, no slack: "
          f"{fail_exact} of {M}, \"error in step 1\"). Ratios <= 1: Ruckig is time-optimal "
          "and our profiles are feasible for the limits it is given.\n")
    print("| ours | limits given to the time-optimal planner | median | p5 | p95 | max |")
    print("|---|---|---:|---:|---:|---:|")
    for a, b, num, den in comp:
        med, p5, p95, mx = stats(num, den)
        print(f"| {a} | {b} | {med:.4f} | {p5:.4f} | {p95:.4f} | {mx:.4f} |")
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--motions", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=200, help="repeats for the single-plan medians")
    ap.add_argument("--batch-repeats", type=int, default=20, help="repeats for the vectorised batch")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-budget", action="store_true", help="skip the resource-budget children (~30 s)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    print("## minjerk planner benchmark\n")
    print(f"Python {platform.python_version()}, numpy {np.__version__}, ruckig "
          f"{getattr(ruckig, '__version__', '?')}, {os.cpu_count()} CPUs (shared); "
          f"planner: {PLANNER_NAME}. Times: time.perf_counter, medians.\n")
    bench_single(a.repeats)
    bench_single_pose(a.repeats)
    bench_cartesian_vs_toppra(a.repeats)
    bench_random(a.motions, a.batch_repeats, a.seed)
    if not a.no_budget:
        bench_budget()
    print(f"_total bench time {time.perf_counter() - t0:.1f} s_")


if __name__ == "__main__":
    main()
