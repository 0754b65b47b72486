"""The controller's torque model for the planner: what the joints must deliver.

    tau = (M(q) + Ia) q'' + C(q, q') q' + g(q) + viscous q' + coulomb(sign q')

Pinocchio on puma_description's URDF (``model.armature = table.armature``, so
``rnea`` includes the reflected rotor inertia ``Ia = Jm G^2``), with the
joint-side viscous and asymmetric Coulomb friction of the PUMA table. This is
the model the computed-torque controller feeds forward (ct_pid_controller's
``model.py`` with its defaults), built here without importing the controller,
so that the planner can bound the torques its trajectories demand.

Pinocchio has no batched ``rnea`` in Python: the functions below loop over the
samples calling Pinocchio's C++ once (or twice) per sample; everything else is
numpy over samples and joints.

Coulomb friction at zero velocity: the controller applies ``sign(0) = 0``. The
planner's bounds take the limit from inside the motion instead (the sign of the
direction the joint is about to move, ``direction``), which is the larger torque
just after a start or before a stop.
"""
from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass

import numpy as np

from puma_description.friction import friction_torque as friction_law
import pinocchio as pin

URDF_FILE = "puma560.urdf"


def default_urdf_path() -> pathlib.Path:
    """puma_description's ``urdf/puma560.urdf``: ``MINJERK_URDF`` wins, then the
    installed share directory, then the source tree."""
    env = os.environ.get("MINJERK_URDF")
    if env:
        return pathlib.Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        share = pathlib.Path(get_package_share_directory("puma_description")) / "urdf" / URDF_FILE
        if share.exists():
            return share
    except Exception:  # not installed, or no ament index on this path
        pass
    for parent in pathlib.Path(__file__).resolve().parents:
        cand = parent / "src" / "puma_description" / "urdf" / URDF_FILE
        if cand.exists():
            return cand
    raise FileNotFoundError(f"cannot find {URDF_FILE} (puma_description/urdf); set MINJERK_URDF")


@dataclass(frozen=True)
class TorqueModel:
    """Pinocchio model/data plus the friction and torque limits (joint side, table order)."""

    model: pin.Model
    data: pin.Data
    viscous: np.ndarray
    coulomb_pos: np.ndarray
    coulomb_neg: np.ndarray
    tau_max: np.ndarray
    joint_names: tuple

    @property
    def n(self) -> int:
        return len(self.joint_names)


def build_torque_model(table=None, urdf_path=None, armature: bool = True,
                       friction: bool = True) -> TorqueModel:
    """The torque model of the robot ``table`` (a ``puma_description.robot.Robot``, default
    the suite's default robot; a bare PUMA table is read with the PUMA's URDF) on its URDF
    (``urdf_path`` overrides it). ``armature=False`` / ``friction=False`` drop the rotor
    inertia / the friction (the ideal plant's model)."""
    if table is None:
        from puma_description.robot import load_robot

        table = load_robot()
    if urdf_path is None and hasattr(table, "pin_model"):
        model = table.pin_model()
        path = table.urdf_path
    else:
        path = pathlib.Path(urdf_path) if urdf_path else default_urdf_path()
        if not path.exists():
            raise FileNotFoundError(f"URDF {path} does not exist")
        model = pin.buildModelFromUrdf(str(path))
    n = table.n
    names = list(model.names)[1:]
    if model.nq != n or model.nv != n or names != list(table.joint_names):
        raise ValueError(f"{path}: joints {names} (nq={model.nq}) differ from the robot's "
                         f"{list(table.joint_names)}; the torque model needs the same joints in the same order")
    model.armature = np.asarray(table.armature, float).copy() if armature else np.zeros(n)
    z = np.zeros(n)
    return TorqueModel(model, model.createData(),
                       np.asarray(table.viscous, float).copy() if friction else z,
                       np.asarray(table.coulomb_pos, float).copy() if friction else z.copy(),
                       np.asarray(table.coulomb_neg, float).copy() if friction else z.copy(),
                       np.asarray(table.tau_max, float).copy(), tuple(table.joint_names))


def _samples(tm: TorqueModel, *arrays):
    out = [np.atleast_2d(np.asarray(a, dtype=float)) for a in arrays]
    shape = out[0].shape
    for a in out:
        if a.shape != shape or a.shape[-1] != tm.n:
            raise ValueError(f"expected arrays of shape (m, {tm.n}) alike, got {[x.shape for x in out]}")
        if not np.all(np.isfinite(a)):
            raise ValueError("joint samples contain NaN or infinity")
    return out


def coulomb(tm: TorqueModel, direction) -> np.ndarray:
    """Coulomb torque for the motion direction ``direction`` (any sign array, (..., n)):
    ``+coulomb_pos`` where > 0, ``-coulomb_neg`` where < 0, 0 where 0: the suite's one
    friction law (puma_description.friction_torque) without its viscous part."""
    return friction_law(direction, 0.0, tm.coulomb_pos, tm.coulomb_neg)


def friction_torque(tm: TorqueModel, qd, direction=None) -> np.ndarray:
    """``viscous qd + coulomb(sign)``, the sign of ``direction`` where given (nonzero)
    and of ``qd`` elsewhere."""
    qd = np.asarray(qd, dtype=float)
    sgn = np.sign(qd)
    if direction is not None:
        d = np.broadcast_to(np.sign(direction), qd.shape)
        sgn = np.where(d != 0, d, sgn)
    return tm.viscous * qd + coulomb(tm, sgn)


def rigid_and_gravity(tm: TorqueModel, q, v, a):
    """Per sample ``(rnea(q, v, a) - g(q), g(q))``: the velocity/acceleration part
    ``(M + Ia) a + C(q, v) v`` and gravity, shapes (m, n)."""
    q, v, a = _samples(tm, q, v, a)
    model, data, rnea, gravity = tm.model, tm.data, pin.rnea, pin.computeGeneralizedGravity
    # One C++ call per sample and term (Pinocchio has no batched rnea).
    grav = np.array([gravity(model, data, qk) for qk in q])
    inertial = np.array([rnea(model, data, qk, vk, ak) for qk, vk, ak in zip(q, v, a)]) - grav
    return inertial, grav


def inverse_dynamics(tm: TorqueModel, q, qd, qdd, direction=None) -> np.ndarray:
    """Joint torque (m, n) demanded by samples ``q, qd, qdd`` (m, n): rigid body with
    armature plus friction (see :func:`friction_torque` for ``direction``)."""
    q, qd, qdd = _samples(tm, q, qd, qdd)
    model, data, rnea = tm.model, tm.data, pin.rnea
    tau = np.array([rnea(model, data, qk, vk, ak) for qk, vk, ak in zip(q, qd, qdd)])
    return tau + friction_torque(tm, qd, direction)


def path_coefficients(tm: TorqueModel, q, g1, g2):
    """Torque along a path q = g(sigma) in the classical form

        tau = m(sigma) sigma'' + c(sigma) sigma'^2 + d(sigma) sigma' + e(sigma)

    for ``sigma' >= 0``, from samples ``q = g, g1 = g', g2 = g''`` (m, n):
    ``m = (M + Ia) g'``, ``c = (M + Ia) g'' + C(q, g') g'``, ``d = viscous g'``,
    ``e = g(q) + coulomb(sign g')``. Returns ``(m, c, d, e)``, each (m, n).
    """
    q, g1, g2 = _samples(tm, q, g1, g2)
    model, data, rnea, gravity = tm.model, tm.data, pin.rnea, pin.computeGeneralizedGravity
    z = np.zeros(tm.n)
    grav = np.array([gravity(model, data, qk) for qk in q])
    mm = np.array([rnea(model, data, qk, z, g1k) for qk, g1k in zip(q, g1)])
    cc = np.array([rnea(model, data, qk, g1k, g2k) for qk, g1k, g2k in zip(q, g1, g2)])
    return mm - grav, cc - grav, tm.viscous * g1, grav + coulomb(tm, g1)
