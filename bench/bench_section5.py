#!/usr/bin/env python
"""Speed of the Section 5 solvers and of the exact dynamic T_min (not a test).

Prints markdown tables (goals: issue 11, bench/README.md):

1. Dynamic T_min of a joint kind (``dynamic_timing.joint_t_min``) on the paper's
   Section 6 move, for the issue's ``dynamic`` limits (v, a, torque), the torque
   alone and all four limit kinds; goal <= 2 ms.
2. Section 5 solve time per kind, cold and warm, on the Section 6 line with the
   table's velocity, acceleration, jerk and torque limits, against TOPP-RA's
   time-optimal parameterisation on the same path (velocity, acceleration and torque
   limits; TOPP-RA has no jerk limit) in the same run; goal <= 20x TOPP-RA.
3. The first Section 5 ``planning.plan()`` request of a fresh process, with and
   without ``planning.prebuild_section5`` first.

Run:  source scripts/env.sh && python bench/bench_section5.py
"""
from __future__ import annotations

import argparse
import platform
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import toppra
import toppra.algorithm
import toppra.constraint

from benchlib import median_time  # bench/ is on sys.path

from minjerk_planner import dynamic_timing as dt, kinematics as kin, profiles
from minjerk_planner import section5 as s5
from minjerk_planner.dynamics import build_torque_model
from puma_description import load_table

N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
CONF = "right up flip"
T_PAPER = 1.8
T_NEIGHBOUR = 1.7  # the warm start comes from the solution at this neighbouring duration


def fmt_t(s):
    return f"{s * 1e3:.2f} ms" if s < 1 else f"{s:.2f} s"


def bench_dynamic_t_min(table, tm, q0, qf, repeats):
    print("### 1. Dynamic T_min of a joint kind (Section 6 move, 101 samples + zoom)\n")
    print("| kind | limits | T_min [s] | binds | time per call |")
    print("|---|---|---:|---|---:|")
    for kind in profiles.JOINT_KINDS:
        for name, limits in (("dynamic (v, a, torque)", dt.DYNAMIC_LIMITS), ("torque only", (dt.EFFORT,)),
                             ("v, a, jerk, torque", dt.LIMIT_KINDS)):
            b = dt.joint_t_min(kind, q0, qf, table, tm, limits=limits)
            tt = median_time(lambda: dt.joint_t_min(kind, q0, qf, table, tm, limits=limits), repeats)
            print(f"| `{kind}` | {name} | {b.t_min:.6f} | {b.limit} of {table.joint_names[b.joint]} at "
                  f"t/T = {b.s:.4f} | {fmt_t(tt)} |")
    print("\nGoal (issue 11): <= 2 ms for a joint kind.\n")


def toppra_solve(path, table, tm, grid):
    """TOPP-RA with v, a and torque limits; the torque model as TOPP-RA can take it:
    rigid body + armature (inv_dyn) and Coulomb as its static friction; viscous friction
    (a term in s' alone) has no place in its a s'' + b s'^2 + c form and is left out."""
    s = np.linspace(0.0, 1.0, 401)
    geom = toppra.SplineInterpolator(s, path(s, 0))

    def inv_dyn(q, qd, qdd):
        return pin.rnea(tm.model, tm.data, np.asarray(q, float), np.asarray(qd, float), np.asarray(qdd, float))

    cons = [toppra.constraint.JointVelocityConstraint(np.column_stack([-table.v_max, table.v_max])),
            toppra.constraint.JointAccelerationConstraint(np.column_stack([-table.a_max, table.a_max])),
            toppra.constraint.JointTorqueConstraint(inv_dyn, np.column_stack([-tm.tau_max, tm.tau_max]),
                                                    np.maximum(tm.coulomb_pos, tm.coulomb_neg))]
    inst = toppra.algorithm.TOPPRA(cons, geom, gridpoints=np.linspace(0.0, 1.0, grid),
                                   parametrizer="ParametrizeConstAccel")
    return inst.compute_trajectory()


def bench_section5(table, tm, T0, T1, q0, grids, toppra_grid, repeats):
    t_path = time.perf_counter()
    path = s5.CartesianLinePath(T0, T1, q0, table, CONF)
    t_path = time.perf_counter() - t_path
    t_top = median_time(lambda: toppra_solve(path, table, tm, toppra_grid), repeats * 3, warmup=1)
    top = toppra_solve(path, table, tm, toppra_grid)
    tt = np.linspace(0.0, top.duration, 4001)
    top_jerk = np.abs(np.diff(top(tt, 2), axis=0) / np.diff(tt)[:, None]).max(0)
    tri = dt.path_t_min(path, table, tm)
    print("### 2. Section 5 solve time vs TOPP-RA on the Section 6 line\n")
    print(f"Path: the Section 6 line by IK on 2001 sigma points + quintic spline "
          f"(built in {fmt_t(t_path)}, not counted). TOPP-RA: {toppra_grid} grid points, v + a + torque "
          f"limits, T = {top.duration:.4f} s, peak |jerk| (finite differences, 4001 samples) "
          f"{np.round(top_jerk, 0).tolist()} rad/s^3 against j_max {table.j_max.tolist()}; "
          f"**{fmt_t(t_top)}** per solve (median). Triangular T_min under all limits "
          f"(dynamic_timing.path_t_min): {tri.t_min:.4f} s ({tri.limit} of {table.joint_names[tri.joint]}).\n")
    print("- *cold*: a new path and a new `Section5Problem` on it (the path's functions at the grid's points and "
          "the path check; the process-wide NLP is already built, see below) and `solve()` from the triangular "
          "profile;")
    print("- *IPOPT cold*: IPOPT's own time in that solve (from the triangular profile);")
    print(f"- *warm*: `solve(kind, {T_PAPER}, warm=...)` on a built problem from the solution at "
          f"T = {T_NEIGHBOUR} s (primal and multipliers), wall time of the call;")
    print("- the minimum-time row is `solve(kind, 0)`: the time-optimal NLP from the triangular profile "
          "at its T_min, plus the back-off re-solves.\n")
    print("| N | kind | T [s] | cost | IPOPT iters (cold / warm) | cold | IPOPT cold | warm | "
          "cold / TOPP-RA | warm / TOPP-RA |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    builds = {}
    for n in grids:
        # The process-wide NLPs (one per kind and structure, shared by every path): built once.
        t0 = time.perf_counter()
        s5.prebuild(n_joints=table.n, n_intervals=n, torque=True)
        builds[n] = time.perf_counter() - t0
        for kind in s5.SECTION5_KINDS:
            colds, ipopts = [], []
            for _ in range(repeats):
                fresh = s5.CartesianLinePath(T0, T1, q0, table, CONF)  # a new path: no cached evaluations
                t0 = time.perf_counter()
                prob = s5.Section5Problem(fresh, table, tm, n_intervals=n)
                traj = prob.solve(kind, T_PAPER)
                colds.append(time.perf_counter() - t0)
                ipopts.append(traj.solve_time)
            near = prob.solve(kind, T_NEIGHBOUR)
            warms, wit = [], 0
            for _ in range(repeats):
                t0 = time.perf_counter()
                w = prob.solve(kind, T_PAPER, warm=near)
                warms.append(time.perf_counter() - t0)
                wit = w.iterations
            c, i, wm = np.median(colds), np.median(ipopts), np.median(warms)
            print(f"| {n} | `{kind}` | {T_PAPER} | {traj.cost:.4g} | {traj.iterations} / {wit} | {fmt_t(c)} | "
                  f"{fmt_t(i)} | {fmt_t(wm)} | {c / t_top:.0f}x | {wm / t_top:.0f}x |")
        colds = []
        for _ in range(repeats):
            fresh = s5.CartesianLinePath(T0, T1, q0, table, CONF)
            t0 = time.perf_counter()
            prob = s5.Section5Problem(fresh, table, tm, n_intervals=n)
            best = prob.solve(s5.CARTESIAN_MIN_ENERGY, 0.0)
            colds.append(time.perf_counter() - t0)
        c = np.median(colds)
        print(f"| {n} | minimum time (duration 0) | {best.duration:.4f} | — | {best.iterations} "
              f"({best.backoffs} back-off) / — | {fmt_t(c)} | {fmt_t(best.solve_time)} | — | "
              f"{c / t_top:.0f}x | — |")
    print("\nNLP build, once per process (`section5.prebuild`: minimum time and both kinds, cold and "
          "warm-start solvers): " + ", ".join(f"N = {n}: {fmt_t(b)}" for n, b in builds.items()) + ".")
    print(f"\nOrdering on this line: TOPP-RA {top.duration:.4f} s <= Section 5 minimum "
          f"{best.duration:.4f} s (N = {grids[-1]}) <= triangular {tri.t_min:.4f} s. "
          "Goal (issue 11): <= 20x TOPP-RA's time.\n")


# A planner's first Section 5 request: a fresh interpreter, imports not counted.
FIRST_REQUEST = """
import sys, time
if sys.argv[4]:
    sys.path.insert(0, sys.argv[4])
import numpy as np
from minjerk_planner import planning
from puma_description import load_table
table = load_table()
kind, mode, q0 = sys.argv[1], sys.argv[2], np.array([float(x) for x in sys.argv[3].split(",")])
pre = 0.0
if mode == "prebuild":
    t0 = time.perf_counter()
    pre = planning.prebuild_section5(table, kinds=(kind,))
req = planning.MotionRequest(start_joints=q0, goal_pose=((0.4, 0.4, -0.2), (0, 0, -1), (-1, 0, 0), (0, 1, 0)),
                             kind=kind, sample_period=0.01, duration=0.0)
t0 = time.perf_counter()
p = planning.plan(req, table)
print(time.perf_counter() - t0, pre, p.duration)
"""


def bench_first_request(q0, package_root, modes):
    print("### 3. The first Section 5 request of a process (`planning.plan`, duration 0, N = "
          "planning.SECTION5_INTERVALS)\n")
    print("A fresh interpreter per row; imports and the table not counted. *prebuild*: "
          "`planning.prebuild_section5(table, kinds=(kind,))` first (what a planner would run at start-up), "
          "then the request.\n")
    print("| kind | mode | prebuild | first plan() | T |")
    print("|---|---|---:|---:|---:|")
    for kind in s5.SECTION5_KINDS:
        for mode in modes:
            out = subprocess.run([sys.executable, "-c", FIRST_REQUEST, kind, mode, ",".join(repr(float(x)) for x in q0),
                                  package_root or ""], capture_output=True, text=True, check=True)
            t_plan, pre, T = (float(x) for x in out.stdout.split())
            print(f"| `{kind}` | {mode} | {fmt_t(pre) if mode == 'prebuild' else '—'} | {fmt_t(t_plan)} | {T:.4f} |")
    print()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="repeats per Section 5 case (median)")
    ap.add_argument("--t-min-repeats", type=int, default=200, help="repeats per dynamic T_min case")
    ap.add_argument("--grids", type=int, nargs="+", default=[32, 48, 64],
                    help="Section 5 intervals N (48: the planner's default)")
    ap.add_argument("--toppra-grid", type=int, default=101, help="TOPP-RA grid points")
    ap.add_argument("--first-request", nargs="*", default=["plain", "prebuild"], choices=["plain", "prebuild"],
                    help="first-request modes to measure (none: skip)")
    ap.add_argument("--package-root", default="", help="measure the first request with the minjerk_planner "
                    "under this directory (e.g. another checkout's src/minjerk_planner) instead of the installed one")
    args = ap.parse_args()
    table = load_table()
    tm = build_torque_model(table)
    T0 = kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A)
    T1 = kin.pose_from_pnoa((0.4, 0.4, -0.2), N, O, A)
    q0, _ = kin.ikine(T0, table, CONF)
    qf, _ = kin.ikine(T1, table, CONF)
    print(f"## bench_section5 ({platform.python_implementation()} {platform.python_version()}, "
          f"pinocchio {pin.__version__}, casadi {s5.ca.__version__})\n")
    bench_dynamic_t_min(table, tm, q0, qf, args.t_min_repeats)
    bench_section5(table, tm, T0, T1, q0, args.grids, args.toppra_grid, args.repeats)
    if args.first_request:
        bench_first_request(q0, args.package_root, args.first_request)


if __name__ == "__main__":
    main()
