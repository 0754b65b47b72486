"""``./minjerk call``: call the running planner's service (stands in for
``ros2 service call``, which no registry here provides) and print the answer."""
from __future__ import annotations

import json
import sys
import time

import rclpy

from minjerk_interfaces.srv import PlanMotion

from .common import goal_pose
from .offline import print_summary

SERVICE = "/minjerk_planner/plan_motion"
TRANSIENT = ("no /joint_states received yet", "nothing subscribes")


def build_request(args) -> PlanMotion.Request:
    req = PlanMotion.Request()
    pose = goal_pose(args)
    if pose is not None:
        req.goal_p, req.goal_n, req.goal_o, req.goal_a = (v.tolist() for v in pose)
    if args.goal_joints is not None:
        req.goal_joints = args.goal_joints.tolist()
    if args.start_joints is not None:
        req.start_joints = args.start_joints.tolist()
    req.kind, req.duration, req.sample_period = args.kind, args.duration, args.dt
    req.configuration = args.configuration
    req.execute = bool(getattr(args, "execute", False))
    return req


def call(node, req, timeout: float):
    cli = node.create_client(PlanMotion, SERVICE)
    if not cli.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"no service {SERVICE} after {timeout} s: is the planner running (./minjerk planner)?")
    deadline = time.monotonic() + timeout
    while True:
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=max(0.1, min(5.0, deadline - time.monotonic())))
        if not fut.done():
            cli.remove_pending_request(fut)  # a response lost to discovery: ask again
            if time.monotonic() > deadline:
                raise TimeoutError(f"{SERVICE} did not answer within {timeout} s")
            continue
        resp = fut.result()
        # Right after a bringup the graph is still forming: these refusals pass by themselves.
        if resp.success or not any(m in resp.message for m in TRANSIENT) or time.monotonic() > deadline:
            return resp
        time.sleep(0.2)


def response_dict(resp) -> dict:
    return {
        "success": resp.success, "message": resp.message, "kind": resp.kind,
        "duration": resp.duration, "t_min": resp.t_min, "t_min_per_joint": list(resp.t_min_per_joint),
        "peak_velocity": list(resp.peak_velocity), "peak_acceleration": list(resp.peak_acceleration),
        "peak_jerk": list(resp.peak_jerk), "configuration": resp.configuration,
        "joint_names": list(resp.trajectory.joint_names), "points": len(resp.trajectory.points),
    }


def run(args) -> int:
    try:
        req = build_request(args)
    except ValueError as e:
        print(f"minjerk call: {e}", file=sys.stderr)
        return 2
    rclpy.init()
    node = rclpy.create_node(f"minjerk_call_{int(time.time() * 1e3) % 100000}")
    try:
        if getattr(args, "wait", False):
            from .watch import execute_and_wait

            return execute_and_wait(node, req, args)
        resp = call(node, req, args.timeout)
    except TimeoutError as e:
        print(f"minjerk call: {e}", file=sys.stderr)
        return 3
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        print(json.dumps(response_dict(resp)))
    elif resp.success:
        print_summary(resp.kind, resp.duration, resp.t_min, resp.t_min_per_joint, resp.peak_velocity,
                      resp.peak_acceleration, resp.peak_jerk, resp.trajectory.joint_names,
                      resp.configuration, resp.message)
    else:
        print(f"refused: {resp.message}", file=sys.stderr)
    return 0 if resp.success else 1
