"""Shared fixtures for the launch-less integration tests.

Every test that starts a ROS graph gets its own ``ROS_DOMAIN_ID`` (so that
parallel runs never cross-talk) and keeps DDS discovery on loopback. Nodes run
as real processes from the colcon install space, exactly as ``ros2 run`` would
start them.
"""
from __future__ import annotations

import os
import pathlib
import random
import signal
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config"
INSTALL = ROOT / "install"

# The one rule: discovery never leaves loopback, for this process and its children.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(CONFIG / "fastdds_localhost.xml"))

_domains = list(range(1, 101))
random.Random(os.getpid() ^ int(time.time())).shuffle(_domains)


def executable(package: str, name: str) -> pathlib.Path:
    """The node's executable in ``install/<pkg>/lib/<pkg>/``, as ``ros2 run`` finds it."""
    from ament_index_python.packages import get_package_prefix

    path = pathlib.Path(get_package_prefix(package)) / "lib" / package / name
    if not path.exists():
        raise FileNotFoundError(f"{path} missing: run `make setup`")
    return path


class Proc:
    """A node started as its own process; stopped with SIGINT, then harder."""

    def __init__(self, argv, env, name):
        self.name = name
        self.log = open(f"/tmp/minjerk-test-{name}-{os.getpid()}-{time.time_ns()}.log", "w+")
        self.popen = subprocess.Popen(argv, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                      start_new_session=True)

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout=5.0) -> int | None:
        if self.alive():
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout)
        return self.popen.returncode

    def kill(self):
        if self.alive():
            self.popen.kill()
            self.popen.wait(5)


def _claim_domain():
    """A domain no other test run on this machine holds: an flock per domain id."""
    import fcntl

    for domain in _domains:
        f = open(f"/tmp/minjerk-ros-domain-{domain}.lock", "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _domains.remove(domain)
        _domains.append(domain)  # reuse last: DDS needs a moment to forget a domain
        return domain, f
    raise RuntimeError("all ROS domains 1..100 are held by other test runs")


@pytest.fixture
def ros_domain(monkeypatch):
    """A private ROS domain for this test; sets ROS_DOMAIN_ID for us and our children."""
    domain, lock = _claim_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    yield domain
    lock.close()


@pytest.fixture
def launch(ros_domain):
    """``launch(package, executable, params_file=None, args=())`` starts a node process."""
    procs: list[Proc] = []

    def _launch(package, name, params_file=None, args=(), ros_args=()):
        argv = [str(executable(package, name)), *args, "--ros-args", *ros_args]
        if params_file:
            argv += ["--params-file", str(params_file)]
        p = Proc(argv, dict(os.environ), name)
        procs.append(p)
        return p

    yield _launch
    for p in procs:
        p.stop()
        if p.popen.returncode not in (0, -2, 130, None):
            sys.stderr.write(f"--- {p.name} exited {p.popen.returncode}:\n{p.output()[-4000:]}\n")


@pytest.fixture
def rclpy_node(ros_domain):
    """An rclpy context and node in this test process, on the test's domain."""
    import rclpy

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(f"test_client_{os.getpid()}", context=ctx)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def spin_until(node, predicate, timeout=10.0, step=0.02):
    """Spin ``node`` until ``predicate()`` is true; returns whether it became true."""
    import rclpy

    executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            executor.spin_once(timeout_sec=step)
        return bool(predicate())
    finally:
        executor.remove_node(node)


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a long run (the full experiment); make test still runs it")
