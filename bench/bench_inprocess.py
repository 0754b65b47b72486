#!/usr/bin/env python
"""The paper's experiment in-process (``reproduce --in-process``): real-time factor.

Runs ``minjerk_bringup.inprocess.run_experiment`` on the four default kinds (T = 1.8 s,
realistic plant, dt = 1 ms, hold 0.5 s, each motion stamped 2 s after its reset), as
``./minjerk reproduce --in-process`` does, ``--repeats`` times. The real-time factor is
the simulated time of the four motions and their holds (from the first reset to the end
of the last hold) over the wall time of that part (planning, goal checks and ticks);
start-up (plant, models) is reported apart. Also reported: the same over this process's
CPU time (what a machine shared with other jobs hides), and where a tick's CPU time goes
(one extra run with the Supervisor, the law, the sim stepper and the plant timed).

``--baseline DIR`` (e.g. ``/work/main``, another checkout with its own ``make setup``)
measures that tree too, in the same session: every run is a fresh process (a warm-up
experiment, then the measured one), this tree's and the baseline's alternating, so that
both see the same machine; the table then has both columns and their ratio.

    source scripts/env.sh && python bench/bench_inprocess.py [--repeats 3] [--kinds ...] [--baseline DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import shlex
import subprocess
import sys
import time

import numpy as np


def timed(obj, name, acc):
    f = getattr(obj, name)

    def wrapper(*a, **k):
        t0 = time.process_time()
        try:
            return f(*a, **k)
        finally:
            acc[0] += 1
            acc[1] += time.process_time() - t0

    setattr(obj, name, wrapper)


def breakdown(kinds):
    """CPU time per tick of each core, from one run with wrapped calls."""
    from ct_pid_controller import law, supervisor
    from puma_sim import plant, stepping

    acc = {k: [0, 0.0] for k in ("Supervisor.tick (incl. law)", "  Controller.step (law)",
                                 "SimStepper.command (incl. plant)", "  Plant.step")}
    originals = [(supervisor.Supervisor, "tick"), (law.Controller, "step"), (stepping.SimStepper, "command"),
                 (plant.Plant, "step")]
    saved = [(c, n, getattr(c, n)) for c, n in originals]
    for (c, n), key in zip(originals, acc):
        timed(c, n, acc[key])
    try:
        from minjerk_bringup.inprocess import run_experiment

        r = run_experiment(kinds)
    finally:
        for c, n, f in saved:
            setattr(c, n, f)
    ticks = r["timing"]["ticks"]
    return {k: 1e6 * v[1] / max(ticks, 1) for k, v in acc.items()}, r["timing"]


#: one measured run in a fresh process: a warm-up experiment (imports, first-touch costs), then
#: the measured one; prints its timing as JSON (the same code for this tree and a baseline's)
_CHILD = """
import json, sys
from minjerk_bringup.inprocess import run_experiment
kinds = sys.argv[1].split(",")
run_experiment(kinds[:1])
print("TIMING " + json.dumps(run_experiment(kinds)["timing"]))
"""

ROWS = (("simulated_s", "simulated time (4 motions + holds), s", "{:.3f}"),
        ("ticks", "ticks", "{:.0f}"),
        ("startup_wall_s", "start-up (plant, models), wall s", "{:.2f}"),
        ("run_wall_s", "run, wall s", "{:.2f}"),
        ("planning_wall_s", "  of which planning, wall s", "{:.2f}"),
        ("realtime_factor", "**real-time factor (wall)**", "{:.2f}x"),
        ("realtime_factor_closed_loop", "real-time factor, closed loop only (wall, planning excluded)", "{:.2f}x"),
        ("run_cpu_s", "run, CPU s (this process)", "{:.2f}"),
        ("realtime_factor_cpu", "real-time factor over CPU time", "{:.2f}x"),
        ("us_per_tick_cpu", "CPU per tick (planning excluded), us", "{:.1f}"))


def child_run(tree: pathlib.Path, kinds) -> dict:
    """One measured run of ``tree``'s engine in a fresh process with that tree's environment."""
    cmd = (f"source {shlex.quote(str(tree / 'scripts' / 'env.sh'))} && "
           f"exec python -c {shlex.quote(_CHILD)} {shlex.quote(','.join(kinds))}")
    out = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, check=False)
    line = [x for x in out.stdout.splitlines() if x.startswith("TIMING ")]
    if out.returncode != 0 or not line:
        raise RuntimeError(f"the run in {tree} failed (exit {out.returncode}):\n{out.stderr[-2000:]}")
    return json.loads(line[-1][len("TIMING "):])


def compare(kinds, repeats: int, baseline: pathlib.Path) -> None:
    here = pathlib.Path(__file__).resolve().parents[1]
    trees = {"baseline": baseline.resolve(), "this tree": here}
    rows = {k: [] for k in trees}
    for i in range(repeats):
        for name, tree in trees.items():
            t = child_run(tree, kinds)
            rows[name].append(t)
            print(f"run {i + 1}, {name} ({tree}): {t['run_wall_s']:.2f} s wall, {t['run_cpu_s']:.2f} s CPU, "
                  f"{t['us_per_tick_cpu']:.1f} us CPU per tick", flush=True)
    med = {name: {k: float(np.median([r[k] for r in rs])) for k in rs[0]} for name, rs in rows.items()}
    print(f"\n| quantity (median of {repeats} runs each, alternating) | baseline | this tree | this / baseline |")
    print("|---|---|---|---|")
    for key, label, fmt in ROWS:
        b, h = med["baseline"][key], med["this tree"][key]
        print(f"| {label} | {fmt.format(b)} | {fmt.format(h)} | {h / b if b else float('nan'):.3f} |")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kinds", default="minmax_jerk,min_energy,cartesian_triangular,cartesian_constant_velocity")
    ap.add_argument("--baseline", type=pathlib.Path, default=None,
                    help="another checkout (its own make setup) to measure alternately in the same session")
    a = ap.parse_args()
    kinds = a.kinds.split(",")
    from minjerk_bringup.inprocess import run_experiment

    print(f"# bench_inprocess: {', '.join(kinds)}, T = 1.8 s, realistic plant, lockstep dt = 1 ms\n")
    print(f"{platform.python_implementation()} {platform.python_version()}, {os.cpu_count()} CPUs, "
          f"load average {', '.join(f'{x:.1f}' for x in os.getloadavg())} at start\n")
    if a.baseline is not None:
        if not (a.baseline / "scripts" / "env.sh").is_file():
            ap.error(f"--baseline {a.baseline}: no scripts/env.sh there (a checkout of this project?)")
        compare(kinds, a.repeats, a.baseline)
        print(f"\nload average {', '.join(f'{x:.1f}' for x in os.getloadavg())} at the end of the comparison\n")
    rows = []
    for i in range(a.repeats):
        t = run_experiment(kinds)["timing"]
        rows.append(t)
        print(f"run {i + 1}: {t['simulated_s']:.3f} s simulated in {t['run_wall_s']:.2f} s wall "
              f"({t['run_cpu_s']:.2f} s CPU), start-up {t['startup_wall_s']:.2f} s", flush=True)
    med = {k: float(np.median([r[k] for r in rows])) for k in rows[0]}
    print("\n| quantity (median of %d runs, this tree, one process) | value |" % a.repeats)
    print("|---|---|")
    for key, label, fmt in ROWS:
        print(f"| {label} | {fmt.format(med[key])} |")
    parts, t = breakdown(kinds)
    print(f"\nWhere a tick's CPU time goes (one more run with the calls timed; {t['us_per_tick_cpu']:.1f} us "
          "per tick in that run, timing overhead included):\n")
    print("| call | CPU us per tick |")
    print("|---|---|")
    for k, v in parts.items():
        print(f"| {k} | {v:.1f} |")
    print(f"\nload average {', '.join(f'{x:.1f}' for x in os.getloadavg())} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
