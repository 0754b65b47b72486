"""The robot's IK behind one interface: the PUMA's closed form or numeric IK by continuation.

``for_robot(robot)`` gives an object with ``fkine(q)``, ``ikine(T, configuration, q_near) ->
(q, configuration, note)``, ``configuration_of(q)`` and ``parse_configuration(c)``; planning
asks it, never a particular arm's kinematics. A PUMA table (the closed form's own input) or a
robot file with ``ik: puma560`` gets the closed form (eight named configurations); ``ik:
numeric`` gets :mod:`continuation` (no named configurations: '' or 'nearest').
"""
from __future__ import annotations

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
