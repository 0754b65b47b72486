#!/usr/bin/env python
"""Beyond rest to rest, against the peers (not a test; prints markdown tables).

1. From a moving state (6 DoF, PUMA v/a limits plus a jerk limit): our
   ``min_energy`` / ``minmax_jerk`` plan (synchronised ``t_min`` under v/a/j,
   exact peaks) vs Ruckig's ``calculate()`` (time-optimal under the same
   limits): compute time per plan, duration ratio ours / Ruckig, and how
   often each succeeds. Also our batched ``t_min_batch`` per motion.
2. The shortest stop from a moving state: ``boundary.stop`` vs Ruckig's
   velocity interface to zero velocity and acceleration.
3. A 20-waypoint path: ``parameterize.time_parameterize`` (both kinds) vs
   TOPP-RA (v/a limits, jerk unbounded; its default cubic-spline
   parameteriser and the constant-acceleration one): compute time, duration,
   peak jerk, peak v/a relative to the limits.

Jerk limits: ``table.j_max`` when the PUMA table has it, else ``--jerk-ratio``
times ``a_max`` per second (stated in the header line).

Run:  source scripts/env.sh && python bench/bench_beyond_rest.py
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import ruckig
import toppra
import toppra.algorithm
import toppra.constraint

from benchlib import median_time  # bench/ is on sys.path

from minjerk_planner import boundary, parameterize
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK
from puma_description import load_table


def limits_of(table, jerk_ratio):
    j = getattr(table, "j_max", None)
    src = "table.j_max"
    if j is None:
        j = jerk_ratio * table.a_max
        src = f"{jerk_ratio:g} x a_max /s (the table has no j_max yet)"
    return boundary.limits(table.v_max, table.a_max, j, table.q_min, table.q_max), src


def ruckig_plan(x0, x1, lim):
    otg = ruckig.Ruckig(6)
    inp = ruckig.InputParameter(6)
    inp.current_position, inp.current_velocity, inp.current_acceleration = (list(x) for x in x0)
    inp.target_position, inp.target_velocity, inp.target_acceleration = (list(x) for x in x1)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(lim.v_max), list(lim.a_max), list(lim.j_max)
    out = ruckig.Trajectory(6)
    res = otg.calculate(inp, out)
    return out.duration if res == ruckig.Result.Working else np.nan


def ruckig_stop(x0, lim):
    otg = ruckig.Ruckig(6)
    inp = ruckig.InputParameter(6)
    inp.control_interface = ruckig.ControlInterface.Velocity
    inp.synchronization = ruckig.Synchronization.No
    inp.current_position, inp.current_velocity, inp.current_acceleration = (list(x) for x in x0)
    inp.target_velocity, inp.target_acceleration = [0.0] * 6, [0.0] * 6
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(lim.v_max), list(lim.a_max), list(lim.j_max)
    out = ruckig.Trajectory(6)
    res = otg.calculate(inp, out)
    return out.duration if res == ruckig.Result.Working else np.nan


def q(x, p=(50, 5, 95)):
    x = np.asarray(x)[np.isfinite(x)]
    return " / ".join(f"{v:.3f}" for v in np.percentile(x, p)) if x.size else "-"


def moving_states(rng, lim, n_cases, scale):
    mid = (lim.q_min + lim.q_max) / 2
    half = (lim.q_max - lim.q_min) / 2
    x0 = [boundary.state(mid + rng.uniform(-0.5, 0.5, 6) * half, rng.uniform(-scale, scale, 6) * lim.v_max,
                         rng.uniform(-scale, scale, 6) * lim.a_max) for _ in range(n_cases)]
    x1 = [boundary.state(mid + rng.uniform(-0.5, 0.5, 6) * half) for _ in range(n_cases)]
    return x0, x1


def section_moving(rng, lim, n_cases, repeats):
    print("\n## 1. From a moving state to a goal at rest (6 DoF)\n")
    x0s, x1s = moving_states(rng, lim, n_cases, 0.5)
    t_r = [ruckig_plan(a, b, lim) for a, b in zip(x0s, x1s)]
    print("| planner | ok | duration / Ruckig's (p50 / p5 / p95) | one plan (median) |")
    print("|---|---|---|---|")
    k = 5
    tr_time = median_time(lambda: [ruckig_plan(a, b, lim) for a, b in zip(x0s[:k], x1s[:k])], repeats) / k
    print(f"| Ruckig `calculate()` (time-optimal, v/a/j) | {np.isfinite(t_r).sum()}/{n_cases} | 1 | "
          f"{tr_time * 1e6:.0f} µs |")
    for kind in (MIN_ENERGY, MINMAX_JERK):
        ours = []
        for a, b in zip(x0s, x1s):
            try:
                ours.append(boundary.t_min(kind, a, b, lim))
            except boundary.Infeasible:
                ours.append(np.nan)
        ours = np.array(ours)
        feas = [i for i in range(n_cases) if np.isfinite(ours[i])][:k]
        one = median_time(lambda: [boundary.plan(kind, x0s[i], x1s[i], lim) for i in feas],
                          max(1, repeats // 4), warmup=1) / max(len(feas), 1)
        X0 = boundary.State(*(np.array([x[i] for x in x0s]) for i in range(3)))
        X1 = boundary.State(*(np.array([x[i] for x in x1s]) for i in range(3)))
        tb = median_time(lambda: boundary.t_min_batch(kind, X0, X1, lim), 1, warmup=0) / n_cases
        print(f"| ours `{kind}` (`plan`: t_min + profile) | {np.isfinite(ours).sum()}/{n_cases} | "
              f"{q(ours / np.array(t_r))} | {one * 1e3:.2f} ms (batched t_min: {tb * 1e3:.2f} ms per motion) |")
    print("\nRuckig is time-optimal over all jerk-limited motions, so every ratio is >= 1; ours are one "
          "quintic or bang-bang per joint synchronised to one duration. 'ok' counts motions planned "
          "within the limits (ours refuse the rest with a reason).")


def section_stop(rng, lim, n_cases, repeats):
    print("\n## 2. Shortest smooth stop from a moving state\n")
    x0s, _ = moving_states(rng, lim, n_cases, 0.8)
    ours, ref, okc, feas = [], [], 0, []
    for x in x0s:
        try:
            tr = boundary.stop(x, lim)
        except boundary.Infeasible:
            continue
        okc += 1
        feas.append(x)
        ours.append(tr.duration)
        ref.append(ruckig_stop(x, lim))
    ours, ref = np.array(ours), np.array(ref)
    t_ours = median_time(lambda: [boundary.stop(x, lim) for x in feas[:5]], repeats) / len(feas[:5])
    t_ref = median_time(lambda: [ruckig_stop(x, lim) for x in feas[:5]], repeats) / len(feas[:5])
    print("| planner | ok | duration / Ruckig's (p50 / p5 / p95), max abs diff | one stop (median) |")
    print("|---|---|---|---|")
    print(f"| Ruckig velocity interface, unsynchronised | {np.isfinite(ref).sum()}/{okc} | 1 | {t_ref * 1e6:.0f} µs |")
    print(f"| ours `boundary.stop` | {okc}/{n_cases} | {q(ours / ref)}, {np.nanmax(np.abs(ours - ref)):.2g} s | "
          f"{t_ours * 1e6:.0f} µs |")
    print("\nThe rest are refused: the shortest stop would cross a position limit, or the start "
          "acceleration carries the velocity past its limit before any jerk-limited brake can turn it.")


def toppra_time(P, lim, parametrizer):
    ss = np.linspace(0.0, 1.0, P.shape[0])
    path = toppra.SplineInterpolator(ss, P)
    cons = [toppra.constraint.JointVelocityConstraint(np.vstack([-lim.v_max, lim.v_max]).T),
            toppra.constraint.JointAccelerationConstraint(np.vstack([-lim.a_max, lim.a_max]).T)]
    inst = toppra.algorithm.TOPPRA(cons, path, parametrizer=parametrizer)
    return inst.compute_trajectory()


def sampled_peaks(f, T, m=200_001):
    t = np.linspace(0.0, T, m)
    qd, qdd = f(t, 1), f(t, 2)
    jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]  # what a controller sampling it would see
    return np.abs(qd).max(0), np.abs(qdd).max(0), np.abs(jerk).max(0)


def section_path(rng, lim, repeats):
    print("\n## 3. A 20-waypoint path: our jerk-limited timing vs TOPP-RA\n")
    mid = (lim.q_min + lim.q_max) / 2
    P = mid + np.cumsum(rng.uniform(-0.25, 0.25, (20, 6)), axis=0)
    print("| timing | compute (median) | duration (s) | duration / TOPP-RA's | peak jerk max over joints "
          "(rad/s³) | peak jerk / j_max | peak v / v_max | peak a / a_max |")
    print("|---|---|---|---|---|---|---|---|")
    ref = None
    rows = []
    for name, par in (("TOPP-RA, cubic-spline parameteriser", "ParametrizeSpline"),
                      ("TOPP-RA, constant-acceleration parameteriser", "ParametrizeConstAccel")):
        traj = toppra_time(P, lim, par)
        t_c = median_time(lambda: toppra_time(P, lim, par), repeats)
        v, a, j = sampled_peaks(traj, traj.duration)
        ref = traj.duration if ref is None else ref
        rows.append((name, t_c, traj.duration, j, v, a))
    for kind in (MIN_ENERGY, MINMAX_JERK):
        tp = parameterize.time_parameterize(P, lim, kind)
        t_c = median_time(lambda: parameterize.time_parameterize(P, lim, kind), max(1, repeats // 4), warmup=1)
        pk = tp.peaks
        rows.append((f"ours `{kind}`", t_c, tp.duration, pk.jerk, pk.velocity, pk.acceleration))
    for name, t_c, T, j, v, a in rows:
        print(f"| {name} | {t_c * 1e3:.1f} ms | {T:.3f} | {T / ref:.3f} | {j.max():.4g} | "
              f"{(j / lim.j_max).max():.3g} | {(v / lim.v_max).max():.3f} | {(a / lim.a_max).max():.4f} |")
    print("\nTOPP-RA's jerk is measured by differencing its acceleration on 200,001 samples (the "
          "constant-acceleration parameteriser's acceleration steps, so its number grows with the "
          "sampling rate: jerk unbounded). Ours are exact peaks (roots of the piece derivatives). "
          "Both pass through the same waypoints; between them the paths differ (TOPP-RA: a cubic "
          "spline in a path parameter; ours: the minimum-jerk spline in time).")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=100, help="random moving-state motions (section 1, 2)")
    ap.add_argument("--repeats", type=int, default=20, help="timing repeats")
    ap.add_argument("--seed", type=int, default=12)
    ap.add_argument("--jerk-ratio", type=float, default=5.0, help="j_max = ratio x a_max when the table has none")
    args = ap.parse_args()
    table = load_table()
    lim, src = limits_of(table, args.jerk_ratio)
    print(f"# bench_beyond_rest: PUMA v/a/position limits from the table; jerk limits: {src}")
    print(f"j_max = {np.array2string(lim.j_max, precision=3)} rad/s³; ruckig {getattr(ruckig, '__version__', '?')}")
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    section_moving(rng, lim, args.cases, args.repeats)
    section_stop(rng, lim, args.cases, args.repeats)
    section_path(rng, lim, args.repeats)
    print(f"\n(total {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
