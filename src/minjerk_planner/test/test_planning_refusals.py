"""Enumerated request fields refuse an unknown value, list the known ones, and quote the
client's string short (issue 21 item 4); the ROS-free core, on a closed-form and a numeric-IK arm."""
import numpy as np
import pytest

from minjerk_planner.kinematics import CONFIGURATIONS
from minjerk_planner.planning import KINDS, TIMINGS, MotionRequest, PlanningError, plan, plan_waypoints
from minjerk_planner.profiles import JOINT_KINDS
from puma_description.robot import load_robot

HUGE = "z" * 10**6


def _refusal(robot, **fields):
    q = np.full(robot.n, 0.1)
    kw = {**dict(start_joints=q, goal_joints=q + 0.1, kind="min_energy", sample_period=0.01), **fields}
    with pytest.raises(PlanningError) as e:
        plan(MotionRequest(**kw), robot)
    return str(e.value)


@pytest.mark.parametrize("robot_name", ["puma560", "ur5"])
@pytest.mark.parametrize("field, known", [("kind", KINDS), ("timing", TIMINGS)])
@pytest.mark.parametrize("value", [HUGE, "\xff", "\x1b[2J", "fastest"])
def test_unknown_kind_or_timing_lists_the_known_ones(robot_name, field, known, value):
    m = _refusal(load_robot(robot_name), **{field: value})
    assert m.startswith(f"unknown {field} '") and ", ".join(known) in m, m
    assert len(m) < 400 and "\x1b" not in m and HUGE[:100] not in m


@pytest.mark.parametrize("value", [HUGE, "up", "nearest", "\x00\xff", "right right up"])
def test_the_puma_names_one_of_eight_configurations(value):
    m = _refusal(load_robot("puma560"), configuration=value)
    assert m.startswith("unknown configuration '") and all(c in m for c in CONFIGURATIONS), m
    assert len(m) < 400


@pytest.mark.parametrize("value", [HUGE, "up", "right up noflip"])
def test_a_numeric_ik_arm_takes_empty_or_nearest(value):
    robot = load_robot("ur5")
    m = _refusal(robot, configuration=value)
    assert m.startswith("unknown configuration '") and "'' and 'nearest'" in m and len(m) < 400, m
    q = np.full(robot.n, 0.1)
    assert plan(MotionRequest(start_joints=q, goal_joints=q + 0.1, kind="min_energy", sample_period=0.01,
                              configuration="nearest"), robot).configuration == ""


def test_a_waypoint_path_with_a_huge_kind():
    robot = load_robot("puma560")
    with pytest.raises(PlanningError) as e:
        plan_waypoints(np.zeros((3, 6)), robot, HUGE)
    assert ", ".join(JOINT_KINDS) in str(e.value) and len(str(e.value)) < 300
