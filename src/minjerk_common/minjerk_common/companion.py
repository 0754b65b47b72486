"""A child process that lives and dies with the process that started it.

``die_with_parent`` is the ``preexec_fn`` the bringup starts its nodes with; a loop node
(``puma_sim``, ``ct_pid_controller``) starts its front door with :class:`Companion`, so that
however the loop node is started (``./minjerk bringup``, a test, ``ros2 run``) its public
request endpoints are served by a process of their own (README, "Huge requests").
"""
from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys

_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(sig: int = signal.SIGTERM):
    """A ``preexec_fn`` for Popen: the child gets ``sig`` when its parent ends.

    Everything it touches is prepared here, before the fork (a preexec_fn must not
    allocate or take locks). If the parent died between the fork and the prctl, the
    child sends itself the signal.
    """
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    prctl.argtypes = (ctypes.c_int, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong, ctypes.c_ulong)
    parent = os.getpid()
    signum = int(sig)

    def preexec():
        if prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0) != 0:
            os._exit(126)  # cannot promise to die with the parent: do not start at all
        if os.getppid() != parent:
            os.kill(os.getpid(), signum)

    return preexec


class Companion:
    """``python -m <module> --ros-args <ros_args>`` as a child that gets SIGTERM when this
    process ends, however it ends (the kernel's parent-death signal follows the thread that
    forks: start it from the thread that runs the node). Its output goes where ours goes.
    :meth:`stop` ends it with SIGTERM (its ``spin.run`` stops between callbacks; still importing, it
    just ends, without the traceback a SIGINT would print), then SIGKILL."""

    def __init__(self, module: str, ros_args=()):
        self.argv = [sys.executable, "-m", module, "--ros-args", *ros_args]
        # own session: a terminal's Ctrl-C reaches the parent only, which stops it in order
        self.popen = subprocess.Popen(self.argv, preexec_fn=die_with_parent(), start_new_session=True)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def stop(self, timeout: float = 3.0) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(timeout)
