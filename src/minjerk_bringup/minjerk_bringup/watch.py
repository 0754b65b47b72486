"""Watching the controller: ``./minjerk call --execute --wait`` and ``./minjerk errors``
(the latter stands in for ``ros2 topic echo``, which no registry here provides)."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy

from minjerk_common import names
from minjerk_interfaces.msg import TrackingError

from . import actions

ERROR_TOPIC = names.TRACKING_ERROR


def execute_and_wait(node, req, args) -> int:
    """``call --execute --wait``: plan through the service without execute, then send
    the plan as our own ExecuteTrajectory goal and follow it by its goal id (an
    action client only gets feedback and results of the goals it sent). Exit status:
    0 = SUCCESSFUL, 1 = the planner or the controller refused or ended it otherwise,
    3 = no answer in time, or the action server left the graph, or the running goal sent
    no feedback for actions.FEEDBACK_SILENCE s. The goal is sent once."""
    from rclpy.action import ActionClient

    from minjerk_interfaces.action import ExecuteTrajectory

    from .client import call

    req.execute = False
    req.omit_trajectory = False
    spin = lambda t: rclpy.spin_once(node, timeout_sec=t)  # noqa: E731
    action = ActionClient(node, ExecuteTrajectory, names.EXECUTE_TRAJECTORY)
    resp = call(node, req, args.timeout)
    if not resp.success:
        print(f"refused: {resp.message}", file=sys.stderr)
        return actions.EXIT_FAILED
    progress = _Progress(resp.duration, enabled=not args.json)
    run = None
    server = actions.server_watch(action.server_is_ready, names.EXECUTE_TRAJECTORY)
    try:
        run = actions.send_goal(action, ExecuteTrajectory.Goal(trajectory=resp.trajectory, kind=resp.kind),
                                spin, args.timeout, alive=server, on_feedback=progress)
        if run.accepted_by_server:
            # The motion runs in sim time; allow it plenty of wall time, but not a server that is gone.
            actions.wait_result(run, spin, args.timeout + 20 * resp.duration,
                                alive=actions.all_of(server, actions.feedback_watch(run)))
    except actions.NoAnswer as e:
        print(f"minjerk call: {e}", file=sys.stderr)
        return actions.EXIT_NO_ANSWER
    except KeyboardInterrupt:
        if run is not None:
            progress.close()
            print(f"minjerk call: interrupted: canceling goal {run.goal_id}", file=sys.stderr)
            actions.cancel(run, spin)  # the goal is ours: do not leave it running
        raise
    finally:
        progress.close()
    if not run.accepted_by_server:
        print(f"minjerk call: {run.describe()}", file=sys.stderr)
        return actions.EXIT_FAILED
    r = run.result
    d = actions.summary_dict(r.summary)
    d.update(goal_id=run.goal_id, error_code=int(r.error_code), error_code_name=actions.error_code_name(r.error_code),
             error_string=r.error_string, t_min=resp.t_min, planned_duration=resp.duration,
             configuration=resp.configuration, feedback_messages=run.feedback_count)
    if args.json:
        print(json.dumps(d))
    else:
        s = r.summary
        print(f"{resp.kind} {actions.error_code_name(r.error_code)} (goal {run.goal_id}): {s.duration:.3f} s, "
              f"{s.samples} ticks (T_min {resp.t_min:.4f} s)" + (f": {r.error_string}" if r.error_string else ""))
        print(f"  {'joint':<8} {'max|e| (mrad)':>14} {'RMS e (mrad)':>13} {'peak|tau| (N m)':>16} {'saturated':>10}")
        for i, n in enumerate(s.joint_names):
            print(f"  {n:<8} {1e3 * s.max_abs_error[i]:>14.4f} {1e3 * s.rms_error[i]:>13.4f} "
                  f"{s.peak_effort[i]:>16.2f} {s.saturation_count[i]:>10d}")
    return actions.EXIT_SUCCESS if r.error_code == ExecuteTrajectory.Result.SUCCESSFUL else actions.EXIT_FAILED


class _Progress:
    """One progress line on stderr from the goal's feedback, at most 10 updates per second."""

    def __init__(self, duration: float, enabled: bool = True):
        self.duration, self.enabled = duration, enabled and sys.stderr.isatty()
        self._next = 0.0

    def __call__(self, fb):
        now = time.monotonic()
        if not self.enabled or now < self._next:
            return
        self._next = now + 0.1
        e = max((abs(x) for x in fb.error.positions), default=0.0)
        t = max(fb.trajectory_time, 0.0)
        sys.stderr.write(f"\r  t = {t:6.3f} / {self.duration:.3f} s   max|e| {1e3 * e:8.4f} mrad ")
        sys.stderr.flush()

    def close(self):
        if self.enabled and self._next:
            sys.stderr.write("\n")
            self._next = 0.0  # once


def run_errors(args) -> int:
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Ctrl-C as KeyboardInterrupt, not rclpy's handler (which shuts the context down under a
    # spin_once: an ExternalShutdownException traceback)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"minjerk_errors_{int(time.time() * 1e3) % 100000}")
    latest: list[TrackingError] = []
    # Keep only the newest message: we print at our own rate, not the controller's.
    node.create_subscription(TrackingError, ERROR_TOPIC, lambda m: latest.__setitem__(slice(None), [m]), 10)
    period = 1.0 / args.rate
    next_print = time.monotonic()
    printed = 0
    try:
        while args.count <= 0 or printed < args.count:
            rclpy.spin_once(node, timeout_sec=min(period, 0.05))
            if time.monotonic() < next_print or not latest:
                continue
            next_print += period
            m = latest[-1]
            e = 1e3 * np.asarray(m.position_error)
            sat = "".join("S" if s else "." for s in m.saturated)
            stamp = m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec
            if args.json:
                print(json.dumps({"stamp": stamp, "trajectory_time": m.trajectory_time,
                                  "position_error": list(m.position_error),
                                  "commanded_effort": list(m.commanded_effort), "saturated": list(m.saturated)}))
            else:
                print(f"t={stamp:9.3f} s  traj {m.trajectory_time:7.3f} s  e (mrad) "
                      + " ".join(f"{x:+9.4f}" for x in e) + f"  sat {sat}")
            sys.stdout.flush()
            printed += 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
