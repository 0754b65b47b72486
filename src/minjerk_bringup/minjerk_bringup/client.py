"""``./minjerk call``: call the running planner's service (stands in for
``ros2 service call``, which no registry here provides) and print the answer."""
from __future__ import annotations

import json
import sys
import time

import rclpy

from minjerk_common import names
from minjerk_common.stamps import to_seconds
from minjerk_interfaces.srv import PlanMotion

from . import actions
from .common import goal_pose
from .offline import print_summary

SERVICE = names.PLAN_MOTION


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
    req.omit_trajectory = bool(getattr(args, "omit_trajectory", False))
    req.timing = getattr(args, "timing", "") or ""
    for field, value in (("start_velocities", getattr(args, "start_velocities", None)),
                         ("start_accelerations", getattr(args, "start_accelerations", None)),
                         ("cost_weights", getattr(args, "cost_weights", None))):
        if value is not None:
            setattr(req, field, [float(x) for x in value])
    vias = getattr(args, "via", None) or []
    req.via_joints = [float(x) for v in vias for x in v]
    return req


def call(node, req, timeout: float):
    """One PlanMotion request and one wait for it (issue 9 §5: never resent). The
    response path is proven first with a probe that is safe to repeat."""
    cli = actions.service_client(node, PlanMotion, SERVICE)
    spin = lambda t: rclpy.spin_once(node, timeout_sec=t)  # noqa: E731
    deadline = time.monotonic() + timeout
    server = actions.server_watch(cli.service_is_ready, SERVICE)
    try:
        actions.await_service(spin, cli, timeout, probe=actions.plan_probe(), alive=server)
    except actions.NoAnswer as e:
        raise TimeoutError(f"{e}: is the planner running (./minjerk planner)?") from None
    try:
        return actions.call_once(spin, cli, req, max(0.1, deadline - time.monotonic()), alive=server)
    except actions.NoAnswer as e:
        raise TimeoutError(f"{e} (not sent again)") from None


def response_dict(resp) -> dict:
    return {
        "success": resp.success, "message": resp.message, "kind": resp.kind,
        "duration": resp.duration, "t_min": resp.t_min, "t_min_per_joint": list(resp.t_min_per_joint),
        "peak_velocity": list(resp.peak_velocity), "peak_acceleration": list(resp.peak_acceleration),
        "peak_jerk": list(resp.peak_jerk), "configuration": resp.configuration,
        "joint_names": list(resp.trajectory.joint_names), "points": len(resp.trajectory.points),
        "goal_id": resp.goal_id, "start_stamp": to_seconds(resp.start_stamp),
        "via_times": list(resp.via_times), "jerk_limits": list(resp.jerk_limits),
        "effort_limits": list(resp.effort_limits), "peak_effort": list(resp.peak_effort),
        "binding_limit": resp.binding_limit,
    }


def planner_robot(node, timeout: float) -> str | None:
    """The running planner's ``robot`` parameter (rcl_interfaces GetParameters), None if no answer."""
    from rcl_interfaces.srv import GetParameters

    cli = node.create_client(GetParameters, f"/{names.PLANNER_NODE}/get_parameters")
    try:
        if not cli.wait_for_service(timeout_sec=timeout):
            return None
        fut = cli.call_async(GetParameters.Request(names=["robot"]))
        deadline = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        if not fut.done() or not fut.result().values:
            return None
        return fut.result().values[0].string_value
    finally:
        node.destroy_client(cli)


def check_robot(node, args) -> str:
    """'' if ``--robot`` is unset or is what the running planner plans for, else the refusal."""
    if not getattr(args, "robot", None):
        return ""
    from puma_description.robot import load_robot

    want = load_robot(args.robot)
    running = planner_robot(node, args.timeout)
    if running is None:
        return ""  # the call itself says the planner does not answer
    try:
        same = load_robot(running).source == want.source
    except ValueError:
        same = False
    return "" if same else (f"the running planner plans for robot {running!r}, not {args.robot!r} "
                            "(start the bringup with --robot, or leave --robot out)")


def run(args) -> int:
    try:
        req = build_request(args)
    except ValueError as e:
        print(f"minjerk call: {e}", file=sys.stderr)
        return 2
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    # Ctrl-C as KeyboardInterrupt, not rclpy's handler (which shuts the context down under a
    # spin_once: an ExternalShutdownException traceback)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"minjerk_call_{int(time.time() * 1e3) % 100000}")
    try:
        refused = check_robot(node, args)
        if refused:
            print(f"minjerk call: {refused}", file=sys.stderr)
            return 2
        if getattr(args, "wait", False):
            from .watch import execute_and_wait

            return execute_and_wait(node, req, args)
        resp = call(node, req, args.timeout)
    except TimeoutError as e:
        print(f"minjerk call: {e}", file=sys.stderr)
        return actions.EXIT_NO_ANSWER
    except (KeyboardInterrupt, ExternalShutdownException):
        print("minjerk call: interrupted", file=sys.stderr)
        return actions.EXIT_INTERRUPTED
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
