#!/usr/bin/env python3
"""Plant steps per second, in-process, for each profile of config/sim.yaml.

    source scripts/env.sh && PYTHONPATH=src/puma_sim:$PYTHONPATH python bench/bench_sim.py

Each profile: the arm at a nominal pose under its gravity torques plus a small
sinusoidal excitation (so the state moves), ``--steps`` steps at dt = 1 ms,
best of ``--repeats`` runs. Also times ``brake()``. Prints a table; the
real-time factor is (steps * dt) / wall time. Finishes in a few seconds.
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
for p in (ROOT / "src" / "puma_sim", ROOT / "src" / "puma_description"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

import pinocchio as pin  # noqa: E402

from puma_description.robot import load_robot  # noqa: E402
from puma_sim.plant import PROFILES, Plant, default_positions, load_sim_config  # noqa: E402

DT = 1e-3
PUMA_Q0 = np.array([0.0, 0.8, -1.2, 0.3, 0.6, 0.2])


def run(plant: Plant, steps: int, mode: str, Q0) -> float:
    data = plant.model.createData()
    g = pin.computeGeneralizedGravity(plant.model, data, Q0).copy()
    amp = 0.05 * plant.tau_max
    excite = np.sin(2 * np.pi * 2.0 * DT * np.arange(steps))[:, None] * amp  # precomputed
    plant.reset(Q0, tau=g)
    t0 = time.perf_counter()
    if mode == "brake":
        for _ in range(steps):
            plant.brake()
    else:
        for k in range(steps):
            plant.step(g + excite[k])
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--robot", default="puma560", help="a robot name of config/robots or a robot file")
    args = ap.parse_args(argv)
    robot = load_robot(args.robot)
    q0 = PUMA_Q0 if robot.name == "puma560" else np.asarray(default_positions(robot), float)
    rows = []
    for profile in PROFILES:
        with Plant(robot, load_sim_config(profile=profile), dt=DT) as plant:
            for mode in ("step", "brake"):
                wall = min(run(plant, args.steps, mode, q0) for _ in range(args.repeats))
                rate = args.steps / wall
                rows.append((profile, mode, rate, 1e6 / rate, rate * DT))
    print(f"puma_sim plant ({robot.name}), dt = {DT * 1e3:g} ms, {args.steps} steps, best of {args.repeats}")
    print(f"{'profile':<10} {'call':<6} {'steps/s':>10} {'us/step':>9} {'x real time':>12}")
    for profile, mode, rate, us, rtf in rows:
        print(f"{profile:<10} {mode:<6} {rate:>10.0f} {us:>9.1f} {rtf:>12.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
