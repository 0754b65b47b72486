"""The controller's dynamic model: a Pinocchio model built from the PUMA URDF.

The controller's model may differ from the plant, as it does on a real arm:

* ``payload_mass`` / ``payload_com``: a payload estimate, a point mass at
  ``payload_com`` (m) expressed in the flange frame, DH frame {6} (the URDF
  ``flange`` frame, which for the PUMA coincides with ``link_6``); it is attached
  to joint 6.
* ``mass_scale``: every link's mass and rotational inertia scaled by this factor
  (a crude model-error knob; the payload is not scaled).
* ``armature``: the reflected rotor inertia ``table.armature`` (``Jm G^2``) in
  ``model.armature``, which Pinocchio adds in ``crba``, ``rnea`` and ``aba``;
  off means a model without rotor inertia.
* friction (joint side ``table.viscous``, ``table.coulomb_pos/neg``) is not part
  of the rigid-body model; :func:`puma_description.friction_torque` evaluates it and the law adds
  it (at the desired velocity) when friction compensation is on.

Functions are free functions over model and data, as in Pinocchio.
"""
from __future__ import annotations

import pathlib

import numpy as np
import pinocchio as pin

from puma_description import friction_torque, urdf_path  # noqa: F401 - re-exported


def default_urdf_path() -> pathlib.Path:
    """The suite's URDF (``puma_description.urdf_path``: one lookup rule for every node)."""
    return urdf_path()


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


FLANGE_FRAME = "flange"


def flange_placement(model: pin.Model, table) -> pin.SE3:
    """The flange, DH frame {6}, in the frame of joint 6 (URDF ``link_6``).

    The URDF's ``flange`` frame when the model has one on joint 6; otherwise from the
    table: URDF link i's frame is DH frame {i-1} rotated by q_i, so frame {6} sits at
    ``Tz(d6) Tx(a6) Rx(alpha6)`` from it (identity for the PUMA).
    """
    j6 = model.getJointId(table.joint_names[-1])
    if model.existFrame(FLANGE_FRAME):
        frame = model.frames[model.getFrameId(FLANGE_FRAME)]
        if frame.parentJoint == j6:
            return pin.SE3(frame.placement)
    return pin.SE3(_rot_x(float(table.alpha[-1])),
                   np.array([float(table.a[-1]), 0.0, float(table.d[-1])]))


def joint_indices(model: pin.Model, joint_names) -> np.ndarray:
    """Index in q / v of each named (1-dof) joint; raises if a name is missing."""
    idx = []
    for name in joint_names:
        if not model.existJointName(name):
            raise ValueError(f"joint {name!r} of the PUMA table is not in the URDF model "
                             f"(model joints: {list(model.names)[1:]})")
        jid = model.getJointId(name)
        if model.joints[jid].nv != 1:
            raise ValueError(f"joint {name!r} must have one degree of freedom")
        idx.append(model.joints[jid].idx_v)
    return np.asarray(idx, dtype=int)


def build_model(urdf_path=None, table=None, payload_mass: float = 0.0,
                payload_com=(0.0, 0.0, 0.0), mass_scale: float = 1.0,
                armature: bool = True):
    """Pinocchio ``(model, data)`` of the PUMA from ``urdf_path`` (default
    :func:`default_urdf_path`) with the controller's model choices (module docstring).

    ``table`` defaults to ``puma_description.load_table()``. The model's joint
    order must be the table's ``joint_names`` order (checked), so q, v and tau
    arrays index joints as the table does.
    """
    if table is None:
        from puma_description import load_table

        table = load_table()
    if not np.isfinite(payload_mass) or payload_mass < 0:
        raise ValueError(f"payload_mass must be a finite number >= 0 kg, got {payload_mass}")
    if not np.isfinite(mass_scale) or mass_scale <= 0:
        raise ValueError(f"mass_scale must be a finite number > 0, got {mass_scale}")
    payload_com = np.asarray(payload_com, dtype=float).reshape(-1)
    if payload_com.shape != (3,) or not np.all(np.isfinite(payload_com)):
        raise ValueError(f"payload_com must be 3 finite numbers (m, flange frame), got {payload_com}")
    path = pathlib.Path(urdf_path) if urdf_path else default_urdf_path()
    if not path.exists():
        raise FileNotFoundError(f"URDF {path} does not exist")
    model = pin.buildModelFromUrdf(str(path))
    n = table.n
    if model.nq != n or model.nv != n:
        raise ValueError(f"{path}: expected {n} joints, the model has nq={model.nq}, nv={model.nv}")
    idx = joint_indices(model, table.joint_names)
    if not np.array_equal(idx, np.arange(n)):
        raise ValueError(f"{path}: joint order {list(model.names)[1:]} differs from the table's "
                         f"{list(table.joint_names)}")
    if mass_scale != 1.0:
        for jid in range(1, model.njoints):
            Y = model.inertias[jid]
            model.inertias[jid] = pin.Inertia(Y.mass * mass_scale, Y.lever.copy(),
                                              Y.inertia * mass_scale)
    if payload_mass > 0.0:
        j6 = model.getJointId(table.joint_names[-1])
        flange = flange_placement(model, table)
        com_joint = flange.act(payload_com)  # flange frame -> joint-6 frame
        model.inertias[j6] = model.inertias[j6] + pin.Inertia(
            float(payload_mass), com_joint, np.zeros((3, 3)))
    model.armature = np.asarray(table.armature, dtype=float).copy() if armature else np.zeros(n)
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
