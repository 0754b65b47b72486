"""Pieces the bench scripts share: the loopback check, a free ROS domain, child processes."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time


def require_loopback(script: str) -> None:
    """The one rule (scripts/env.sh): discovery stays on this machine, for us and our children."""
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST" or not os.environ.get(
            "FASTRTPS_DEFAULT_PROFILES_FILE"):
        sys.exit(f"{script}: run `source scripts/env.sh` first (keeps DDS discovery on loopback)")


def pick_domain(rclpy, first, name, script, tries=8, listen=1.0, keep=True):
    """Init rclpy on the first domain from ``first`` on which no other node shows up within
    ``listen`` s. Returns (domain, context, node, executor), or with ``keep=False`` just the
    domain (the probe is shut down)."""
    from rclpy.executors import SingleThreadedExecutor

    for domain in range(first, first + tries):
        ctx = rclpy.context.Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node(f"{name}_{os.getpid()}", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + listen
        while time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        others = [n for n in node.get_node_names() if n != node.get_name()]
        if not others and keep:
            return domain, ctx, node, ex
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        if not others:
            return domain
        print(f"(domain {domain} is in use by {sorted(set(others))[:4]}; trying {domain + 1})", file=sys.stderr)
    sys.exit(f"{script}: no free ROS domain in {first}..{first + tries - 1}")


class Child:
    """A process of the bench, in its own session, output to a temp log; SIGINT, then harder."""

    def __init__(self, name, argv, env, cwd=None):
        self.name = name
        self.log = tempfile.NamedTemporaryFile("w+", prefix=f"minjerk-bench-{name}-", suffix=".log",
                                               delete=False)
        self.popen = subprocess.Popen(argv, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                      start_new_session=True, cwd=cwd)

    def output(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def stop(self):
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(5)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5)
        self.log.close()
        os.unlink(self.log.name)


def timed(fn, acc, after=None):
    """``fn`` adding one call and its wall time (s) to ``acc = [calls, seconds]``; then ``after()``."""
    pc = time.perf_counter

    def wrapper(*a, **k):
        t0 = pc()
        try:
            return fn(*a, **k)
        finally:
            acc[0] += 1
            acc[1] += pc() - t0
            if after is not None:
                after()
    return wrapper


def median_time(fn, repeats, warmup=3) -> float:
    """Median wall time (s) of ``fn()`` over ``repeats`` calls after ``warmup`` calls."""
    import numpy as np

    for _ in range(warmup):
        fn()
    ts = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t0
    return float(np.median(ts))
