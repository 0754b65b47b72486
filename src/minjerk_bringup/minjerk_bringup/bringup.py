"""Launch-less bringup: the simulator, the controller and the planner as
separate processes (or, with ``single_process``, three nodes on one executor).

Stands in for ``ros2 launch``, which no registry here provides. Ctrl-C stops
every process cleanly; if one dies, it says which and why, stops the rest and
exits non-zero.

No orphans: each node is started with a parent-death signal (Linux
``prctl(PR_SET_PDEATHSIG, SIGTERM)`` in the child before it runs the node), so the
kernel sends it SIGTERM when the process that started it ends, however that ends
(SIGKILL included); the node's main (``minjerk_common.spin.run``) then stops
cleanly. The signal follows the *thread* that forked: start the nodes from a
thread that lives as long as the bringup (``./minjerk bringup`` and ``reproduce``
use the main thread). A node that does not end on that SIGTERM (stuck in a call
that does not return to Python) is killed by the guard: a small process in its own
session (``python -m minjerk_bringup.bringup --guard``) that holds a pipe from the
bringup, and when the pipe closes with nodes still running, sends them SIGTERM
and, ``GUARD_GRACE`` s later, SIGKILL.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

from minjerk_common.companion import die_with_parent

from .common import config_dir, executable

#: s between the guard's SIGTERM and its SIGKILL of a node that outlived the bringup
GUARD_GRACE = 2.0

NODES = (
    # (name, package, executable, params file)
    ("puma_sim", "puma_sim", "puma_sim", "puma_sim.yaml"),
    ("ct_pid_controller", "ct_pid_controller", "ct_pid_controller", "controller.yaml"),
    ("minjerk_planner", "minjerk_planner", "minjerk_planner", "planner.yaml"),
)


def _start_time(pid: int) -> str | None:
    """The kernel's start time of ``pid`` (/proc/<pid>/stat field 22): tells a reused pid apart."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _running(pid: int, start: str) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except OSError:
        return False
    return fields[0] != "Z" and fields[19] == start


class Guard:
    """The bringup's side of the guard process: ``watch(pid)`` for every node started."""

    def __init__(self):
        read_end, self._fd = os.pipe()
        try:
            self._proc = subprocess.Popen([sys.executable, "-m", "minjerk_bringup.bringup", "--guard"],
                                          stdin=read_end, start_new_session=True)
        finally:
            os.close(read_end)

    def watch(self, pid: int) -> None:
        start = _start_time(pid)
        if self._fd is not None and start is not None:
            os.write(self._fd, f"{pid} {start}\n".encode())

    def close(self) -> None:
        """The nodes are stopped: let the guard go (it checks them once more)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
            try:
                self._proc.wait(GUARD_GRACE + 5.0)
            except subprocess.TimeoutExpired:
                pass


def guard_main(stream=None) -> int:
    """The guard process: read ``pid start`` lines until the bringup's pipe closes, then
    SIGTERM what still runs, and SIGKILL what still runs ``GUARD_GRACE`` s later."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    stream = stream or sys.stdin
    watched = [line.split() for line in stream if len(line.split()) == 2]
    watched = [(int(pid), start) for pid, start in watched]
    for sig, wait in ((signal.SIGTERM, GUARD_GRACE), (signal.SIGKILL, 0.0)):
        left = [(pid, start) for pid, start in watched if _running(pid, start)]
        if not left:
            return 0
        for pid, _ in left:
            try:
                os.kill(pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline and any(_running(p, s) for p, s in left):
            time.sleep(0.05)
    return 0


def defaults(cfg=None) -> dict[str, str]:
    """The simulator's ``profile`` and ``mode`` in ``config/puma_sim.yaml`` (what runs
    when the command line does not say)."""
    import yaml

    from .common import params_file_overrides

    path = (cfg or config_dir()) / "puma_sim.yaml"
    try:  # as the node reads it (/** sections too)
        p = params_file_overrides([path], "/puma_sim")
    except (OSError, ValueError, yaml.YAMLError):
        p = {}
    # the node's own defaults when the file does not set them (puma_sim.node.SCHEMA)
    return {"profile": str(p.get("profile", "realistic")), "mode": str(p.get("mode", "lockstep"))}


def overrides(plant: str | None, mode: str | None, robot=None) -> dict[str, list[str]]:
    """Per-node ``-p name:=value`` arguments for the command-line options (``robot``: a Robot;
    every node gets the same robot file)."""
    o: dict[str, list[str]] = {n[0]: [] for n in NODES}
    if robot is not None:
        for name in o:
            o[name] += ["-p", f"robot:={robot.spec}"]
    if plant:
        o["puma_sim"] += ["-p", f"profile:={plant}"]
    if plant == "ideal":
        # The ideal plant has no rotor inertia and no friction: the controller's
        # exact model has none either (compensating the realistic plant's 0.19 kg m^2
        # of wrist armature on a 1e-3 kg m^2 wrist would be 100x too much gain).
        o["ct_pid_controller"] += ["-p", "armature_compensation:=false", "-p", "friction_compensation:=false"]
    if mode:
        o["puma_sim"] += ["-p", f"mode:={mode}"]
    return o


@dataclass
class Child:
    name: str
    argv: list
    popen: subprocess.Popen
    log_path: str
    log: object = field(repr=False, default=None)

    def tail(self, n=20) -> str:
        try:
            with open(self.log_path, errors="replace") as f:
                return "".join(f.readlines()[-n:])
        except OSError:
            return ""


class Bringup:
    """Start the suite's nodes; use as a context manager or call start()/stop()."""

    def __init__(self, plant=None, mode=None, log_dir=None, echo=sys.stdout, extra=None, robot=None):
        d = defaults()
        self.robot = robot
        # the effective values (the controller's model follows the plant in force)
        self.plant, self.mode = plant or d["profile"], mode or d["mode"]
        self.log_dir = log_dir or tempfile.mkdtemp(prefix="minjerk-bringup-")
        os.makedirs(self.log_dir, exist_ok=True)
        self.echo = echo
        self.extra = extra or {}
        self.children: list[Child] = []

    def start(self):
        cfg = config_dir()
        self.guard = Guard()
        ov = overrides(self.plant, self.mode, self.robot)
        for name, pkg, exe, params in NODES:
            argv = [executable(pkg, exe), "--ros-args", "--params-file", str(cfg / params),
                    *ov[name], *self.extra.get(name, [])]
            log_path = os.path.join(self.log_dir, f"{name}.log")
            log = open(log_path, "w")
            # own session: a terminal's Ctrl-C reaches us only, and we stop the nodes in order
            popen = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, start_new_session=True,
                                     preexec_fn=die_with_parent())
            self.children.append(Child(name, argv, popen, log_path, log))
            self.guard.watch(popen.pid)
            if self.echo:
                print(f"  {name:<18} pid {popen.pid:<7} {' '.join(argv[1:])}", file=self.echo)
                print(f"  {'':<18} log {log_path}", file=self.echo)
        return self

    def dead(self) -> Child | None:
        for c in self.children:
            if c.popen.poll() is not None:
                return c
        return None

    def stop(self, timeout=5.0):
        for c in self.children:
            if c.popen.poll() is None:
                c.popen.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for c in self.children:
            try:
                c.popen.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.popen.kill()
                c.popen.wait()
            if c.log:
                c.log.close()
        guard = getattr(self, "guard", None)
        if guard is not None:
            guard.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def why(child: Child) -> str:
    rc = child.popen.returncode
    reason = f"killed by signal {signal.Signals(-rc).name}" if rc < 0 else f"exited with code {rc}"
    return f"{child.name} {reason}; last lines of {child.log_path}:\n{child.tail()}"


def wait_until_controlled(b: "Bringup", stop: dict, timeout: float = 30.0) -> bool:
    """Wait until the controller holds the arm (/puma_sim/commander names it): only then do
    goals find a controller with a current state; DDS discovery between the nodes can take
    seconds on a loaded machine. False on timeout, a dying node or a signal."""
    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from std_msgs.msg import String

    from minjerk_common import names

    ctx = rclpy.Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = rclpy.create_node("_minjerk_bringup_ready", context=ctx, start_parameter_services=False)
        holder = {"id": ""}
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        node.create_subscription(String, names.SIM_COMMANDER, lambda m: holder.update(id=m.data), qos)
        ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not stop["flag"] and b.dead() is None:
            ex.spin_once(timeout_sec=0.05)
            if holder["id"].startswith(f"/{names.CONTROLLER_NODE}#"):
                return True
        return False
    finally:
        if node is not None:  # a context shut down leaves its node on the graph until destroyed
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def run(args) -> int:
    if args.single_process:
        from .single import run_single_process

        return run_single_process(args)
    from .common import load_robot_arg

    robot = load_robot_arg(args)
    b = Bringup(plant=args.plant, mode=args.mode, robot=robot)
    src = {k: "command line" if v else "config/puma_sim.yaml" for k, v in (("plant", args.plant), ("mode", args.mode))}
    print(f"minjerk bringup: robot {robot.describe()}")
    print(f"minjerk bringup: plant {b.plant} ({src['plant']}), mode {b.mode} ({src['mode']}), "
          f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}, discovery LOCALHOST")
    stop = {"flag": False}

    def _on_signal(signum, frame):
        stop["flag"] = True

    signal.signal(signal.SIGINT, _on_signal)
    signal.signal(signal.SIGTERM, _on_signal)
    b.start()
    ready = wait_until_controlled(b, stop)
    print("running; Ctrl-C stops all" if ready else
          "running, but the controller has not claimed the arm yet (see its log); Ctrl-C stops all", flush=True)
    try:
        while not stop["flag"]:
            d = b.dead()
            if d is not None:
                print(f"minjerk bringup: {why(d)}", file=sys.stderr)
                print("stopping the others", file=sys.stderr)
                b.stop()
                return 1
            time.sleep(0.1)
    finally:
        b.stop()
    print("minjerk bringup: all stopped")
    return 0


if __name__ == "__main__":
    if sys.argv[1:] != ["--guard"]:
        sys.exit("usage: python -m minjerk_bringup.bringup --guard  (started by Bringup; reads pids on stdin)")
    sys.exit(guard_main())
