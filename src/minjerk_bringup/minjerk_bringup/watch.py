"""Watching the controller: ``./minjerk call --execute --wait`` and ``./minjerk errors``
(the latter stands in for ``ros2 topic echo``, which no registry here provides)."""
from __future__ import annotations

import json
import sys
import time

import numpy as np
import rclpy

from minjerk_interfaces.msg import MotionSummary, TrackingError

SUMMARY_TOPIC = "/ct_pid_controller/motion_summary"
ERROR_TOPIC = "/ct_pid_controller/tracking_error"


def summary_dict(s: MotionSummary) -> dict:
    return {
        "kind": s.kind, "outcome": s.outcome, "duration": s.duration, "samples": s.samples,
        "joint_names": list(s.joint_names), "max_abs_error": list(s.max_abs_error),
        "rms_error": list(s.rms_error), "peak_effort": list(s.peak_effort),
        "saturation_count": [int(x) for x in s.saturation_count],
    }


def execute_and_wait(node, req, args) -> int:
    from .client import call

    summaries: list[MotionSummary] = []
    node.create_subscription(MotionSummary, SUMMARY_TOPIC, summaries.append, 10)
    req.execute = True
    # Give discovery a moment so the summary is not missed.
    deadline = time.monotonic() + args.timeout
    while node.count_publishers(SUMMARY_TOPIC) == 0 and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if node.count_publishers(SUMMARY_TOPIC) == 0:
        print(f"minjerk call: no {SUMMARY_TOPIC} publisher: is the controller running (./minjerk bringup)?",
              file=sys.stderr)
        return 3
    resp = call(node, req, args.timeout)
    if not resp.success:
        print(f"refused: {resp.message}", file=sys.stderr)
        return 1
    # The motion runs in sim time; allow it plenty of wall time.
    deadline = time.monotonic() + args.timeout + 20 * resp.duration
    while not summaries and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
    if not summaries:
        print("minjerk call: the motion summary never came", file=sys.stderr)
        return 3
    s = summaries[-1]
    d = summary_dict(s)
    d.update(t_min=resp.t_min, planned_duration=resp.duration, configuration=resp.configuration)
    if args.json:
        print(json.dumps(d))
    else:
        print(f"{s.kind or 'trajectory'} {s.outcome}: {s.duration:.3f} s, {s.samples} ticks "
              f"(T_min {resp.t_min:.4f} s)")
        print(f"  {'joint':<8} {'max|e| (mrad)':>14} {'RMS e (mrad)':>13} {'peak|tau| (N m)':>16} {'saturated':>10}")
        for i, n in enumerate(s.joint_names):
            print(f"  {n:<8} {1e3 * s.max_abs_error[i]:>14.4f} {1e3 * s.rms_error[i]:>13.4f} "
                  f"{s.peak_effort[i]:>16.2f} {s.saturation_count[i]:>10d}")
    return 0 if s.outcome == "completed" else 1


def run_errors(args) -> int:
    rclpy.init()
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
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
