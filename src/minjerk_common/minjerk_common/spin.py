"""The node main of the suite: clean start-up failures, the spin loop, clean shutdown.

Why our own SIGINT/SIGTERM handling: rclpy's default handler shuts the context
down from inside the signal, while a callback may still be publishing; that
callback then fails and the executor prints ``[FATAL] Exception in
'subscriptions' callback`` with a traceback. Here the signal only sets a flag; the
loop ends between two callbacks, then the executor, the nodes and the context are
torn down in that order, so nothing runs against a dead context.

Why ``spin_once`` in a loop: ``EventsExecutor.spin()`` (rclpy 7.1) does not return
on a signal. The EventsExecutor dispatches an order of magnitude faster than the
SingleThreadedExecutor (bench/bench_closed_loop.py).

A node with ``spins_itself = True`` (the planner: its coroutine services need an
executor that can defer a response) runs its own executor thread from its constructor
until its ``close()``; it is never added to the caller's executor (adding it would take
it off its own).
"""
from __future__ import annotations

import os
import signal
import threading
import traceback
from typing import Callable, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from .params import ParameterError

#: start-up errors that are the user's input, reported in one line without a traceback
STARTUP_ERRORS = (ParameterError, ParameterException, ValueError, OSError, KeyError)


class Stop:
    """Set by SIGINT/SIGTERM; the spin loop ends at the next turn."""

    def __init__(self):
        self.event = threading.Event()
        self.signal: int | None = None

    def __call__(self, signum, _frame):
        self.signal = signum
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()


def install_stop(signals=(signal.SIGINT, signal.SIGTERM)) -> Stop:
    stop = Stop()
    if threading.current_thread() is threading.main_thread():
        for s in signals:
            signal.signal(s, stop)
    return stop


def make_executor(kind: str = "events"):
    if kind == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    if kind == "single":
        return SingleThreadedExecutor()
    raise ValueError(f"executor must be 'events' or 'single', got {kind!r}")


def spun_by_caller(nodes) -> list:
    """The nodes the caller's executor spins: all but those that spin themselves."""
    return [n for n in nodes if not getattr(n, "spins_itself", False)]


def spin(executor, stop: Stop, on_error: Callable[[BaseException], None] | None = None,
         period: float = 0.1) -> None:
    """Spin until a signal or an external shutdown. Exceptions raised by the executor
    itself (not by callbacks, which guard themselves) go to ``on_error``. Without an
    executor (every node spins itself) it only waits for the signal."""
    if executor is None:
        while not stop.is_set() and rclpy.ok():
            stop.event.wait(period)
        return
    while not stop.is_set() and rclpy.ok():
        try:
            executor.spin_once(timeout_sec=period)
        except (KeyboardInterrupt, ExternalShutdownException):
            break
        except Exception as e:  # noqa: BLE001
            if stop.is_set() or not rclpy.ok():
                break
            if on_error is None:
                raise
            on_error(e)


def run(make_nodes: Callable[[], object | Sequence[object]], name: str, args=None,
        executor: str = "events", on_error: Callable[[BaseException], None] | None = None) -> int:
    """Init rclpy, build the node(s), spin, tear down. Returns the process exit code:
    0 after a signal, 2 when the node cannot start (one FATAL line with the reason)."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = install_stop()
    logger = rclpy.logging.get_logger(name)
    nodes = []
    try:
        try:
            made = make_nodes()
        except STARTUP_ERRORS as e:
            logger.fatal(f"cannot start: {e}")
            return 2
        except Exception as e:  # noqa: BLE001 - a bug: still one line, the traceback on request
            logger.fatal(f"cannot start: internal error: {type(e).__name__}: {e}")
            if os.environ.get("MINJERK_DEBUG"):
                traceback.print_exc()
            return 2
        nodes = list(made) if isinstance(made, (list, tuple)) else [made]
        spun = spun_by_caller(nodes)
        ex = make_executor(executor) if spun else None
        for n in spun:
            ex.add_node(n)
        try:
            spin(ex, stop, on_error)
        finally:
            if ex is not None:
                ex.shutdown()
        return 0
    finally:
        for n in nodes:
            close = getattr(n, "close", None)
            if close is not None:
                try:
                    close()
                except Exception:  # noqa: BLE001 - shutting down: nothing left to report to
                    pass
            n.destroy_node()
        rclpy.try_shutdown()


