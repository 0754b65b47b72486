#!/usr/bin/env python
"""Run every ``bench/bench_*.py`` in turn (``make bench``); exit non-zero if any failed.

Each script runs as a subprocess of this interpreter, with this environment
(``source scripts/env.sh`` first: it keeps DDS discovery on loopback), from the
workspace root. Its output is printed as it comes; a final line sums up.

    source scripts/env.sh && python bench/run_all.py [--only NAME ...] [--timeout S]
"""
from __future__ import annotations

import argparse
import os
import pathlib
import signal
import subprocess
import sys
import time

BENCH = pathlib.Path(__file__).resolve().parent
ROOT = BENCH.parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="*", default=None,
                    help="run only these scripts (names like bench_planner or bench_planner.py)")
    ap.add_argument("--timeout", type=float, default=600.0, help="per-script timeout, s (default 600)")
    a = ap.parse_args()
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        print("run_all.py: run `source scripts/env.sh` first (keeps DDS discovery on loopback)",
              file=sys.stderr)
        return 2
    scripts = sorted(BENCH.glob("bench_*.py"))
    if a.only is not None:
        want = {n if n.endswith(".py") else f"{n}.py" for n in a.only}
        missing = want - {s.name for s in scripts}
        if missing:
            print(f"run_all.py: no such bench: {', '.join(sorted(missing))}", file=sys.stderr)
            return 2
        scripts = [s for s in scripts if s.name in want]
    if not scripts:
        print("run_all.py: no bench/bench_*.py scripts found", file=sys.stderr)
        return 2

    results = []  # (name, return code or None on timeout, seconds)
    t_all = time.perf_counter()
    for s in scripts:
        print(f"\n==> {s.relative_to(ROOT)}", flush=True)
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, str(s)], cwd=ROOT, env=os.environ.copy())
        try:
            rc = proc.wait(a.timeout)
        except (subprocess.TimeoutExpired, KeyboardInterrupt) as e:
            # SIGINT first, so that the script stops the processes it started.
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            if isinstance(e, KeyboardInterrupt):
                raise
            rc = None
        dt = time.perf_counter() - t0
        results.append((s.name, rc, dt))
        state = "ok" if rc == 0 else ("TIMEOUT" if rc is None else f"FAILED (exit {rc})")
        print(f"<== {s.name}: {state} in {dt:.1f} s", flush=True)

    failed = [n for n, rc, _ in results if rc != 0]
    summary = ", ".join(f"{n} {'ok' if rc == 0 else 'timeout' if rc is None else f'exit {rc}'} "
                        f"({dt:.0f} s)" for n, rc, dt in results)
    print(f"\nbench: {len(results) - len(failed)}/{len(results)} ok in "
          f"{time.perf_counter() - t_all:.0f} s; {summary}"
          + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
