"""``./minjerk bringup --single-process``: the three nodes in one process, the simulator
and the controller on one executor with the controller's front door
``ct_pid_controller_intake`` on the same executor instead of its own process, and
``/puma_sim/reset`` served by the simulator itself (``front_door_process:=false``: one
process is what this mode is for; a huge request then stalls it, as it would any process
that takes it); the planner on its own executor thread (it spins itself:
minjerk_planner.node). Each node reads its own section of its params file; the command
line's overrides are addressed to the simulator by name."""
from __future__ import annotations

import os

import rclpy
from rclpy.signals import SignalHandlerOptions

from .bringup import NODES, defaults, overrides
from .common import config_dir


def ros_arguments(plant=None, mode=None, robot=None) -> list[str]:
    cfg = config_dir()
    argv = ["--ros-args"]
    for _, _, _, params in NODES:
        argv += ["--params-file", str(cfg / params)]
    for name, pairs in overrides(plant, mode, robot).items():
        # "-p profile:=x" would reach every node of the process: prefix the node name.
        argv += [a if a == "-p" else f"{name}:{a}" for a in pairs]
    for name in ("puma_sim", "ct_pid_controller"):
        argv += ["-p", f"{name}:front_door_process:=false"]
    return argv


def node_factories():
    from ct_pid_controller.intake import ControllerIntakeNode
    from ct_pid_controller.node import CtPidControllerNode
    from minjerk_planner.node import PlannerNode
    from puma_sim.node import PumaSimNode

    return [PumaSimNode, CtPidControllerNode, ControllerIntakeNode, PlannerNode]


def make_nodes():
    return [make() for make in node_factories()]


def run_single_process(args) -> int:
    """The simulator and the controller on one executor (``--executor events``: rclpy's
    EventsExecutor, measured (bench_closed_loop.py) at a 24-30 us dispatch against 110-270 us
    for the SingleThreadedExecutor with the three nodes; ``single``: the latter), the planner
    on its own executor thread (it spins itself). Ctrl-C and
    SIGTERM end it between two callbacks (minjerk_common.spin), so no callback runs
    against a dead context and nothing prints a traceback."""
    from minjerk_common.spin import STARTUP_ERRORS, install_stop, make_executor, spin, spun_by_caller

    d = defaults()
    plant, mode = args.plant or d["profile"], args.mode or d["mode"]
    from .common import load_robot_arg

    rclpy.init(args=ros_arguments(plant, mode, load_robot_arg(args)), signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop()
    nodes = []
    failures = {"n": 0}
    try:
        try:
            for make in node_factories():
                nodes.append(make())
        except STARTUP_ERRORS as e:  # a node that cannot start says why; nothing is left running
            print(f"minjerk bringup: cannot start: {e}")
            return 1
        executor = make_executor(args.executor)
        spun = spun_by_caller(nodes)
        for n in spun:
            executor.add_node(n)
        own = "".join(f"; {n.get_fully_qualified_name()} on its own executor thread" for n in nodes if n not in spun)
        print(f"minjerk bringup --single-process: pid {os.getpid()}, plant {plant}, mode {mode}, one "
              f"{type(executor).__name__}, nodes {', '.join(n.get_fully_qualified_name() for n in spun)}{own}; "
              "Ctrl-C stops")

        def on_error(e):  # one bad callback must not stop the other nodes
            failures["n"] += 1
            print(f"minjerk bringup: a callback failed: {type(e).__name__}: {e}")
            if failures["n"] >= 100:
                print("minjerk bringup: 100 callback failures; stopping")
                stop.event.set()

        try:
            spin(executor, stop, on_error)
        finally:
            executor.shutdown()
    finally:
        for n in nodes:
            if hasattr(n, "close"):
                try:
                    n.close()
                except Exception:  # noqa: BLE001 - shutting down
                    pass
            n.destroy_node()
        rclpy.try_shutdown()
    print("minjerk bringup: stopped")
    return 1 if failures["n"] >= 100 else 0
