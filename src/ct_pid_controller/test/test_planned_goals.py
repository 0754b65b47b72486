"""Every joint-space plan of the planner passes the controller's limit check as it travels.

The times go through a message as whole nanoseconds; the controller interpolates
(q, q', q'') at those times with quintic Hermite segments and checks v/a/j on the
resampled curve. A plan at its T_min must pass within 1e-4 relative: the rounded knot times leave a few 1e-6 of
round-off in the jerk of the shortest (jerk-limited) moves.
"""
import numpy as np
import pytest

from ct_pid_controller.feasibility import GoalRefused, Limits, check_trajectory
from minjerk_planner.planning import MotionRequest, plan
from puma_description.robot import load_robot

ROBOT = load_robot("puma560")


@pytest.mark.parametrize("kind", ["minmax_jerk", "min_energy"])
def test_plans_at_t_min_pass_the_controller_check_after_ns_rounding(kind):
    rng = np.random.default_rng(3)
    lim = Limits.from_robot(ROBOT)
    refused = []
    for _ in range(60):
        q0 = rng.uniform(-0.4, 0.4, 6) + np.array([0, 0.6, -1.0, 0, 0, 0])
        qf = q0 + rng.uniform(-0.5, 0.5, 6) * rng.choice([0.01, 1.0])
        p = plan(MotionRequest(start_joints=q0, goal_joints=qf, kind=kind, sample_period=0.01), ROBOT)
        times = np.round(p.time * 1e9) / 1e9  # what a JointTrajectory carries
        try:
            check_trajectory(ROBOT.joint_names, ROBOT.joint_names, times, p.q, p.qd, p.qdd, lim, slack=1e-4)
        except GoalRefused as e:
            refused.append(str(e))
    assert refused == []
