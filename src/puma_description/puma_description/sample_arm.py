"""A small serial arm the suite does not ship, written as a URDF and a robot file: what the
tests use to show that nothing is tied to the shipped robots (and a template for a user's own).

``write_sample_arm(directory, joints=3)`` writes ``sample_arm.urdf`` (revolute joints about
z, y, y, ... with cylinder links and inertials, a tool link at the end) and ``sample_arm.yaml``
(all five joint limits, actuators) and returns the robot file's path.
"""
from __future__ import annotations

import pathlib

LINK_LENGTH = 0.3
LINK_MASS = 2.0


def sample_arm_urdf(joints: int = 3) -> str:
    lines = ['<?xml version="1.0"?>', '<robot name="sample_arm">',
             '  <link name="base"><inertial><mass value="1.0"/><origin xyz="0 0 0"/>'
             '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>']
    parent = "base"
    for i in range(1, joints + 1):
        axis = "0 0 1" if i == 1 else "0 1 0"
        z = 0.1 if i == 1 else LINK_LENGTH
        L, m = LINK_LENGTH, LINK_MASS / i
        ixx = m * L * L / 12.0
        lines += [
            f'  <link name="link{i}"><inertial><mass value="{m}"/><origin xyz="0 0 {L / 2}"/>'
            f'<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{ixx}" iyz="0" izz="{m * 0.0025}"/></inertial>'
            f'<visual><origin xyz="0 0 {L / 2}"/><geometry><cylinder radius="0.03" length="{L}"/></geometry>'
            '</visual></link>',
            f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="link{i}"/>'
            f'<origin xyz="0 0 {z}" rpy="0 0 0"/><axis xyz="{axis}"/>'
            '<limit lower="-2.5" upper="2.5" velocity="3.0" effort="60.0"/></joint>',
        ]
        parent = f"link{i}"
    lines += ['  <link name="tool"/>',
              f'  <joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool"/>'
              f'<origin xyz="0 0 {LINK_LENGTH}"/></joint>', '</robot>']
    return "\n".join(lines) + "\n"


def sample_arm_robot_file(joints: int = 3, urdf: str = "sample_arm.urdf") -> str:
    rows = "\n".join(
        f"  j{i}: {{has_acceleration_limits: true, max_acceleration: 10.0, has_jerk_limits: true, max_jerk: 200.0}}"
        for i in range(1, joints + 1))
    act = "\n".join(f"  j{i}: {{armature: 0.01, viscous: 0.5, coulomb: [0.2, 0.3]}}" for i in range(1, joints + 1))
    return (f"name: sample_arm\nurdf: {urdf}\nbase_link: base\ntip_link: tool\nik: numeric\n"
            f"joint_limits:\n{rows}\nactuators:\n{act}\n")


def write_sample_arm(directory, joints: int = 3) -> pathlib.Path:
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    (d / "sample_arm.urdf").write_text(sample_arm_urdf(joints))
    path = d / "sample_arm.yaml"
    path.write_text(sample_arm_robot_file(joints))
    return path
