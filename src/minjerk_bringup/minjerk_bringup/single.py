"""``./minjerk bringup --single-process``: the three nodes in one process, on one
executor. Each node reads its own section of its params file; the command
line's overrides are addressed to the simulator by name."""
from __future__ import annotations

import os

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

from .bringup import NODES, overrides
from .common import config_dir


def ros_arguments(plant=None, mode=None) -> list[str]:
    cfg = config_dir()
    argv = ["--ros-args"]
    for _, _, _, params in NODES:
        argv += ["--params-file", str(cfg / params)]
    for name, pairs in overrides(plant, mode).items():
        # "-p profile:=x" would reach every node of the process: prefix the node name.
        argv += [a if a == "-p" else f"{name}:{a}" for a in pairs]
    return argv


def make_nodes():
    from ct_pid_controller.node import CtPidControllerNode
    from minjerk_planner.node import PlannerNode
    from puma_sim.node import PumaSimNode

    return [PumaSimNode(), CtPidControllerNode(), PlannerNode()]


def make_executor(kind: str):
    """``events``: rclpy's experimental EventsExecutor, measured (bench_closed_loop.py)
    at a 24-30 us dispatch against 110-270 us for the SingleThreadedExecutor with
    these three nodes; ``single``: the SingleThreadedExecutor."""
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def run_single_process(args) -> int:
    rclpy.init(args=ros_arguments(args.plant, args.mode))
    nodes = []
    try:
        nodes = make_nodes()
    except Exception as e:  # a node that cannot start says why; nothing is left running
        print(f"minjerk bringup: cannot start: {type(e).__name__}: {e}")
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
        return 1
    executor = make_executor(args.executor)
    for n in nodes:
        executor.add_node(n)
    print(f"minjerk bringup --single-process: pid {os.getpid()}, one {type(executor).__name__}, "
          f"nodes {', '.join(n.get_fully_qualified_name() for n in nodes)}; Ctrl-C stops")
    rc, failures = 0, 0
    try:
        while rclpy.ok():
            try:
                # spin_once in a loop, not spin(): EventsExecutor.spin() (rclpy 7.1) ignores SIGINT.
                executor.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                break
            except Exception as e:  # one bad callback must not stop the other nodes
                failures += 1
                print(f"minjerk bringup: a callback failed: {type(e).__name__}: {e}")
                if failures >= 100:
                    print("minjerk bringup: 100 callback failures; stopping")
                    rc = 1
                    break
    finally:
        executor.shutdown()
        for n in nodes:
            if hasattr(n, "close"):
                n.close()
            n.destroy_node()
        rclpy.try_shutdown()
    print("minjerk bringup: stopped")
    return rc
