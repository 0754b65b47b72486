#!/usr/bin/env python3
"""Cost of one computed-torque PID tick, in-process (no ROS).

    source scripts/env.sh && PYTHONPATH=src/ct_pid_controller:$PYTHONPATH python bench/bench_controller.py

The controller tracks a planned ``min_energy`` move (1 kHz knots) on a state that
moves along it; the parts of a node tick are timed separately and together:
``Trajectory.sample`` at one time, ``Controller.step`` (friction compensation off
and on), ``TrackingStats.add`` and the whole tick, with Pinocchio's bare ``rnea``
for reference. Median of ``--repeats`` runs of ``--ticks`` ticks each; prints a
markdown table. Finishes in a few seconds.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
for p in (ROOT / "src" / "ct_pid_controller", ROOT / "src" / "puma_description",
          ROOT / "src" / "minjerk_planner"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import pinocchio as pin  # noqa: E402

from ct_pid_controller.law import Controller, Friction, TrackingStats, gains_from_natural_frequency  # noqa: E402
from ct_pid_controller.model import build_model  # noqa: E402
from ct_pid_controller.sampling import Trajectory  # noqa: E402
from minjerk_planner import profiles, timing  # noqa: E402
from puma_description import load_table  # noqa: E402

DT = 1e-3
Q0 = np.array([0.2, 0.6, -0.5, 0.3, 0.4, -0.2])
S = np.array([1.0, -0.6, 0.8, 1.2, -0.9, 1.5])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--omega", type=float, default=40.0)
    args = ap.parse_args(argv)

    table = load_table()
    T = float(timing.t_min(profiles.MIN_ENERGY, S, table.v_max, table.a_max))
    tk = np.arange(int(np.floor(T / DT)) + 1) * DT
    r = profiles.min_energy(S, T, tk)
    traj = Trajectory(tk, Q0 + r.q, r.qd, r.qdd)
    n = args.ticks
    t = (np.arange(n) * DT) % T
    des = traj.sample(t)
    rng = np.random.default_rng(0)
    q = des.q + 1e-5 * rng.normal(size=des.q.shape)
    qd = des.qd + 1e-4 * rng.normal(size=des.q.shape)
    gains = gains_from_natural_frequency(args.omega)
    model, data = build_model(None, table)
    plain = Controller(model, data, gains, table.tau_max, max_dt=1.0)
    fric = Controller(model, data, gains, table.tau_max, friction=Friction.from_table(table), max_dt=1.0)
    stats = TrackingStats(6)
    qs, qds = list(q), list(qd)
    ds = [(des.q[k], des.qd[k], des.qdd[k]) for k in range(n)]
    times = [float(x) for x in np.arange(n) * DT]
    zero = np.zeros(6)

    def bench_rnea():
        for k in range(n):
            pin.rnea(model, data, qs[k], qds[k], zero)

    def bench_sample():
        for k in range(n):
            traj.sample(times[k] % T)

    def bench_step(c):
        def run():
            c.reset(qs[0])
            for k in range(n):
                c.step(times[k], qs[k], qds[k], ds[k])
        return run

    def bench_stats():
        e = q[0] - des.q[0]
        tau = zero
        sat = np.zeros(6, bool)
        for _ in range(n):
            stats.add(e, tau, sat)

    def bench_tick():
        fric.reset(qs[0])
        for k in range(n):
            d = traj.sample(times[k] % T)
            tau, sat, e, _ = fric.step(times[k], qs[k], qds[k], d)
            stats.add(e, tau, sat)

    cases = [
        ("pinocchio rnea (reference)", bench_rnea),
        ("Trajectory.sample (one time)", bench_sample),
        ("Controller.step, no friction compensation", bench_step(plain)),
        ("Controller.step, friction compensation", bench_step(fric)),
        ("TrackingStats.add (one tick)", bench_stats),
        ("whole tick: sample + step (friction) + stats", bench_tick),
    ]
    print(f"ct_pid_controller law, in-process, {n} ticks, median of {args.repeats} runs, "
          f"omega = {args.omega:g} rad/s, pinocchio {pin.__version__}, numpy {np.__version__}")
    print()
    print("| part | us/tick | ticks/s |")
    print("|---|---:|---:|")
    for name, fn in cases:
        walls = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            fn()
            walls.append(time.perf_counter() - t0)
        us = 1e6 * float(np.median(walls)) / n
        print(f"| {name} | {us:.1f} | {1e6 / us:,.0f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
