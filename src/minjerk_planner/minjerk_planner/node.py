"""The ``minjerk_planner`` node: a thin ROS shell over :mod:`minjerk_planner.planning`.

Service ``~/plan_motion`` (minjerk_interfaces/srv/PlanMotion) plans a motion
from the request's start joints, or the latest ``/joint_states``; with
``execute`` the trajectory is also published on ``~/joint_trajectory``, after
its kind on ``~/trajectory_kind``. Bad requests get ``success = false`` and a
message; the node keeps serving.
"""
from __future__ import annotations

import traceback

import numpy as np
import rclpy
from builtin_interfaces.msg import Duration
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from minjerk_interfaces.srv import PlanMotion
from puma_description import load_table

from .planning import KINDS, MotionPlan, MotionRequest, PlanningError, goal_pose_of, plan

PARAMETERS = {
    "joint_names": ([""], "Joint names of the trajectory, in the PUMA table's order; [''] = the table's names."),
    "limits_file": ("", "Path to the PUMA table (config/puma560.yaml): kinematics and joint limits; '' = the installed one."),
    "default_kind": ("minmax_jerk", f"Profile used when a request leaves kind empty; one of {', '.join(KINDS)}."),
    "sample_period": (0.01, "Sample period (s) of returned trajectories when a request gives 0. The controller "
                            "interpolates between samples with quintic Hermite splines."),
}


def to_joint_trajectory(p: MotionPlan, joint_names) -> JointTrajectory:
    msg = JointTrajectory()
    msg.joint_names = list(joint_names)
    ns = np.round(p.time * 1e9).astype(np.int64)
    sec, nsec = np.divmod(ns, 1_000_000_000)
    # One constructor call per point is the floor with the public message API;
    # tolist() and zip keep the rest of the loop out of numpy scalars.
    msg.points = [
        JointTrajectoryPoint(positions=q, velocities=qd, accelerations=qdd,
                             time_from_start=Duration(sec=s, nanosec=n))
        for q, qd, qdd, s, n in zip(p.q.tolist(), p.qd.tolist(), p.qdd.tolist(), sec.tolist(), nsec.tolist())
    ]
    return msg


class PlannerNode(Node):
    def __init__(self):
        super().__init__("minjerk_planner")
        for name, (default, text) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        self.table = load_table(self.get_parameter("limits_file").value or None)
        names = [n for n in self.get_parameter("joint_names").value if n]
        self.joint_names = tuple(names) if names else self.table.joint_names
        if len(self.joint_names) != self.table.n:
            raise ValueError(f"joint_names has {len(self.joint_names)} names; the arm has {self.table.n} joints")
        self.default_kind = self.get_parameter("default_kind").value
        if self.default_kind not in KINDS:
            raise ValueError(f"default_kind {self.default_kind!r} is not one of {', '.join(KINDS)}")
        self.sample_period = float(self.get_parameter("sample_period").value)
        if not self.sample_period > 0:
            raise ValueError(f"sample_period must be positive, got {self.sample_period}")
        self._latest: np.ndarray | None = None
        self.create_subscription(JointState, "/joint_states", self._on_joint_states, 10)
        self.traj_pub = self.create_publisher(JointTrajectory, "~/joint_trajectory", 10)
        self.kind_pub = self.create_publisher(String, "~/trajectory_kind", 10)
        self.create_service(PlanMotion, "~/plan_motion", self._on_plan)
        self.get_logger().info(
            f"serving {self.resolve_service_name('~/plan_motion')}; table {self.table.source}; "
            f"default kind {self.default_kind}, sample period {self.sample_period} s")

    def _on_joint_states(self, msg: JointState):
        idx = {n: i for i, n in enumerate(msg.name)}
        if all(n in idx for n in self.joint_names) and len(msg.position) == len(msg.name):
            self._latest = np.array([msg.position[idx[n]] for n in self.joint_names])

    def _request(self, req) -> MotionRequest:
        pose = goal_pose_of(req.goal_p, req.goal_n, req.goal_o, req.goal_a,
                            names=("goal_p", "goal_n", "goal_o", "goal_a"))
        if len(req.start_joints):
            start = np.asarray(req.start_joints)
        elif self._latest is not None:
            start = self._latest
        else:
            raise PlanningError("no start joints in the request and no /joint_states received yet")
        return MotionRequest(
            start_joints=start,
            kind=req.kind or self.default_kind,
            sample_period=req.sample_period or self.sample_period,
            goal_joints=np.asarray(req.goal_joints) if len(req.goal_joints) else None,
            goal_pose=None if pose is None else tuple(np.asarray(v) for v in pose),
            duration=req.duration,
            configuration=req.configuration,
        )

    def _on_plan(self, req, resp):
        try:
            p = plan(self._request(req), self.table)
        except PlanningError as e:
            resp.success, resp.message = False, str(e)
            self.get_logger().warning(f"plan refused: {e}")
            return resp
        except Exception as e:  # a bug must not take the service down
            resp.success, resp.message = False, f"internal error: {type(e).__name__}: {e}"
            self.get_logger().error(f"plan failed: {traceback.format_exc()}")
            return resp
        resp.success, resp.message, resp.kind = True, p.message, p.kind
        resp.trajectory = to_joint_trajectory(p, self.joint_names)
        resp.duration, resp.t_min = float(p.duration), float(p.t_min)
        resp.t_min_per_joint = p.t_min_per_joint.tolist()
        resp.peak_velocity = p.peak_velocity.tolist()
        resp.peak_acceleration = p.peak_acceleration.tolist()
        resp.peak_jerk = p.peak_jerk.tolist()
        resp.configuration = p.configuration
        if req.execute:
            if self.traj_pub.get_subscription_count() == 0:
                resp.success = False
                resp.message = (f"planned, but nothing subscribes to {self.traj_pub.topic_name} yet, so nothing "
                                "would execute it: is the controller running? (not published)")
                return resp
            self.kind_pub.publish(String(data=p.kind))
            self.traj_pub.publish(resp.trajectory)
            resp.message += "; published for execution"
        return resp


def main(args=None):
    rclpy.init(args=args)
    node = None
    try:
        node = PlannerNode()
        executor = EventsExecutor()
        executor.add_node(node)
        # spin_once in a loop: EventsExecutor.spin() (rclpy 7.1) does not return on SIGINT.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


if __name__ == "__main__":
    main()
