"""The controller's dynamic model: a Pinocchio model of the robot's chain.

Built from the :class:`puma_description.robot.Robot` (``robot.pin_model()``: the robot
file's URDF text, the joints of its chain in ``robot.joint_names`` order, every other
movable joint fixed). The controller's model may differ from the plant, as it does on a
real arm:

* ``payload_mass`` / ``payload_com``: a payload estimate, a point mass at
  ``payload_com`` (m) expressed in the frame of the robot's ``tip_link`` (for the PUMA
  ``tool0``, which coincides with its flange, DH frame {6}); it is attached to the joint
  that carries that frame (the chain's last joint).
* ``mass_scale``: every link's mass and rotational inertia scaled by this factor
  (a crude model-error knob; the payload is not scaled).
* ``armature``: the robot's reflected rotor inertia ``robot.armature`` (for the PUMA
  ``Jm G^2``) in ``model.armature``, which Pinocchio adds in ``crba``, ``rnea`` and
  ``aba``; off means a model without rotor inertia.
* friction (joint side ``robot.viscous``, ``robot.coulomb_pos/neg``) is not part
  of the rigid-body model; :func:`puma_description.friction_torque` evaluates it and the law adds
  it (at the desired velocity) when friction compensation is on.
* the joints' elasticity (``robot.stiffness``, ``robot.damping``) is the plant's: the
  controller's model is rigid.

Functions are free functions over model and data, as in Pinocchio.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from puma_description import friction_torque  # noqa: F401 - re-exported


def tip_placement(model: pin.Model, robot) -> pin.SE3:
    """The robot's ``tip_link`` frame in the frame of the joint that carries it (the
    chain's last joint), as the model has it (where the payload is expressed)."""
    last = model.getJointId(robot.joint_names[-1])
    if not model.existFrame(robot.tip_link):
        raise ValueError(f"{robot.source}: the model has no frame {robot.tip_link!r} (the robot's tip_link)")
    frame = model.frames[model.getFrameId(robot.tip_link)]
    if frame.parentJoint != last:
        raise ValueError(f"{robot.source}: tip_link {robot.tip_link!r} is carried by joint "
                         f"{model.names[frame.parentJoint]!r}, not by the chain's last joint "
                         f"{robot.joint_names[-1]!r}")
    return pin.SE3(frame.placement)


def joint_indices(model: pin.Model, joint_names) -> np.ndarray:
    """Index in q / v of each named (1-dof) joint; raises if a name is missing."""
    idx = []
    for name in joint_names:
        if not model.existJointName(name):
            raise ValueError(f"joint {name!r} of the robot is not in the model "
                             f"(model joints: {list(model.names)[1:]})")
        jid = model.getJointId(name)
        if model.joints[jid].nv != 1 or model.joints[jid].nq != 1:
            raise ValueError(f"joint {name!r} has nq = {model.joints[jid].nq}, nv = {model.joints[jid].nv} in "
                             "Pinocchio; the controller needs one angle per joint (a continuous joint is "
                             "cos/sin in Pinocchio: make it revolute with position limits)")
        idx.append(model.joints[jid].idx_v)
    return np.asarray(idx, dtype=int)


def build_model(robot, *, payload_mass: float = 0.0, payload_com=(0.0, 0.0, 0.0), mass_scale: float = 1.0,
                armature: bool = True):
    """Pinocchio ``(model, data)`` of ``robot`` (a :class:`~puma_description.robot.Robot`,
    or a robot name / robot file path for :func:`~puma_description.robot.load_robot`)
    with the controller's model choices (module docstring).

    The model's joint order is ``robot.joint_names`` (checked), so q, v and tau arrays
    index joints as the robot's limit arrays do.
    """
    from puma_description.robot import load_robot

    robot = load_robot(robot)
    if not np.isfinite(payload_mass) or payload_mass < 0:
        raise ValueError(f"payload_mass must be a finite number >= 0 kg, got {payload_mass}")
    if not np.isfinite(mass_scale) or mass_scale <= 0:
        raise ValueError(f"mass_scale must be a finite number > 0, got {mass_scale}")
    payload_com = np.asarray(payload_com, dtype=float).reshape(-1)
    if payload_com.shape != (3,) or not np.all(np.isfinite(payload_com)):
        raise ValueError(f"payload_com must be 3 finite numbers (m, {robot.tip_link} frame), got {payload_com}")
    model = robot.pin_model()
    n = robot.n
    idx = joint_indices(model, robot.joint_names)
    if model.nq != n or model.nv != n:
        raise ValueError(f"{robot.source}: expected {n} joints, the model has nq={model.nq}, nv={model.nv}")
    if not np.array_equal(idx, np.arange(n)):
        raise ValueError(f"{robot.source}: joint order {list(model.names)[1:]} differs from the robot's "
                         f"{list(robot.joint_names)}")
    if mass_scale != 1.0:
        for jid in range(1, model.njoints):
            Y = model.inertias[jid]
            model.inertias[jid] = pin.Inertia(Y.mass * mass_scale, Y.lever.copy(),
                                              Y.inertia * mass_scale)
    if payload_mass > 0.0:
        last = model.getJointId(robot.joint_names[-1])
        com_joint = tip_placement(model, robot).act(payload_com)  # tip frame -> last joint's frame
        model.inertias[last] = model.inertias[last] + pin.Inertia(
            float(payload_mass), com_joint, np.zeros((3, 3)))
    model.armature = np.asarray(robot.armature, dtype=float).copy() if armature else np.zeros(n)
    return model, model.createData()


def inverse_dynamics(model, data, q, qd, qdd) -> np.ndarray:
    """``M(q) qdd + h(q, qd)`` (armature included), one ``rnea`` call."""
    return pin.rnea(model, data, q, qd, qdd)


def mass_matrix(model, data, q) -> np.ndarray:
    """The full symmetric joint-space inertia matrix (armature included)."""
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def nonlinear_effects(model, data, q, qd) -> np.ndarray:
    """``h(q, qd) = C(q, qd) qd + g(q)``."""
    return pin.nonLinearEffects(model, data, q, qd)


def gravity(model, data, q) -> np.ndarray:
    """``g(q)``."""
    return pin.computeGeneralizedGravity(model, data, q)
