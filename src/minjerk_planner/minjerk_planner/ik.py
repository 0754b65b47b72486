"""The robot's IK behind one interface: the PUMA's closed form or numeric IK by continuation.

``for_robot(robot)`` gives an object with ``fkine(q)``, ``ikine(T, configuration, q_near) ->
(q, configuration, note)``, ``configuration_of(q)`` and ``parse_configuration(c)``; planning
asks it, never a particular arm's kinematics. A PUMA table (the closed form's own input) or a
robot file with ``ik: puma560`` gets the closed form (eight named configurations); ``ik:
numeric`` gets :mod:`continuation` (no named configurations: '' or 'nearest').
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import continuation, kinematics
from .path import uses_closed_form


class ClosedFormIK:
    numeric = False

    def __init__(self, robot):
        self.robot = robot

    def fkine(self, q):
        return kinematics.fkine(q, self.robot)

    def ikine(self, T, configuration=None, q_near=None):
        q, conf = kinematics.ikine(T, self.robot, configuration=configuration or None, q_near=q_near)
        return q, conf, ""

    def configuration_of(self, q):
        return kinematics.configuration_of(q, self.robot)

    def parse_configuration(self, c):
        return kinematics.parse_configuration(c) if c else ""


class NumericIK:
    numeric = True

    def __init__(self, robot):
        self.robot = robot

    def fkine(self, q):
        return self.robot.kinematics.fkine(q)

    def ikine(self, T, configuration=None, q_near=None):
        r = self.robot
        q_near = 0.5 * (r.q_min + r.q_max) if q_near is None else np.asarray(q_near, dtype=float)
        return continuation.ikine(r, T, q_near, configuration)

    def configuration_of(self, q):
        return ""

    def parse_configuration(self, c):
        return continuation.parse_configuration(c)


def for_robot(robot):
    return ClosedFormIK(robot) if uses_closed_form(robot) else NumericIK(robot)


@dataclass(frozen=True)
class DemoMove:
    """A robot file's ``demo``: the move ``./minjerk reproduce --robot NAME`` runs."""

    start_joints: np.ndarray
    goal_pose: tuple | None  # (p, n, o, a)
    goal_joints: np.ndarray | None
    configuration: str
    duration: float
    start_pose: tuple | None = None


def _pnoa(d, where):
    try:
        return tuple(np.asarray(d[k], dtype=float).reshape(3) for k in "pnoa")
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{where} needs p, n, o, a (3 numbers each)") from None


def demo_move(robot) -> DemoMove:
    """The robot's demo move; its start is ``start_joints`` or the IK of ``start_pose``."""
    d = getattr(robot, "demo", None) or {}
    where = f"{getattr(robot, 'source', 'the robot file')}: demo"
    if not d:
        raise ValueError(f"{where} is missing: the robot file names no demo move (start_joints, goal_pose, duration)")
    conf = str(d.get("configuration", "") or "")
    solver = for_robot(robot)
    start_pose = _pnoa(d["start_pose"], f"{where}.start_pose") if "start_pose" in d else None
    if "start_joints" in d:
        q0 = np.asarray(d["start_joints"], dtype=float).reshape(-1)
        if q0.size != robot.n:
            raise ValueError(f"{where}.start_joints needs {robot.n} values, got {q0.size}")
    elif start_pose is not None:
        q0, _, _ = solver.ikine(kinematics.pose_from_pnoa(*start_pose), configuration=conf or None)
    else:
        raise ValueError(f"{where} needs start_joints or start_pose")
    goal_pose = _pnoa(d["goal_pose"], f"{where}.goal_pose") if "goal_pose" in d else None
    goal_joints = np.asarray(d["goal_joints"], dtype=float).reshape(-1) if "goal_joints" in d else None
    if (goal_pose is None) == (goal_joints is None):
        raise ValueError(f"{where} needs goal_pose or goal_joints (one of them)")
    return DemoMove(q0, goal_pose, goal_joints, conf, float(d.get("duration", 1.8)), start_pose)
