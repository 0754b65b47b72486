"""The controller's model: URDF + table choices, checked against RTB's Puma560 and physics."""
import warnings

import numpy as np
import pinocchio as pin
import pytest

from ct_pid_controller.model import build_model, flange_placement, friction_torque, mass_matrix

RNG = np.random.default_rng(7)
STATES = [(RNG.uniform(-1.5, 1.5, 6), RNG.normal(size=6), RNG.normal(size=6)) for _ in range(5)]


@pytest.fixture(scope="module")
def rtb_puma(table):
    """roboticstoolbox-python's Puma560 (Corke 1994) brought to the suite's table:
    no pedestal, and the table's [V] link-3 Izz (see config/puma560.yaml)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb

        robot = rtb.models.DH.Puma560()
    robot.links[0].d = 0.0
    robot.links[2].I = np.diag(table.inertia[2])
    return robot


def test_matches_rtb_with_armature_and_friction(urdf_path, table, rtb_puma):
    # RTB's rne includes the motor inertia Jm G^2 and the joint-side friction.
    model, data = build_model(urdf_path, table, armature=True)
    for q, qd, qdd in STATES:
        ours = pin.rnea(model, data, q, qd, qdd) + friction_torque(
            qd, table.viscous, table.coulomb_pos, table.coulomb_neg)
        np.testing.assert_allclose(ours, rtb_puma.rne(q, qd, qdd), rtol=0, atol=1e-9)
        np.testing.assert_allclose(mass_matrix(model, data, q), rtb_puma.inertia(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, q), rtb_puma.gravload(q),
                                   rtol=0, atol=1e-9)


def test_armature_on_off(urdf_path, table):
    on, don = build_model(urdf_path, table, armature=True)
    off, doff = build_model(urdf_path, table, armature=False)
    np.testing.assert_array_equal(on.armature, table.armature)
    np.testing.assert_array_equal(off.armature, 0.0)
    q = STATES[0][0]
    np.testing.assert_allclose(mass_matrix(on, don, q) - mass_matrix(off, doff, q), np.diag(table.armature),
                               atol=1e-12)


def test_mass_scale_scales_the_links(urdf_path, table):
    ref, dref = build_model(urdf_path, table, armature=False)
    big, dbig = build_model(urdf_path, table, armature=False, mass_scale=1.3)
    assert pin.computeTotalMass(big) == pytest.approx(1.3 * pin.computeTotalMass(ref))
    for q, qd, qdd in STATES:
        np.testing.assert_allclose(pin.rnea(big, dbig, q, qd, qdd), 1.3 * pin.rnea(ref, dref, q, qd, qdd),
                                   rtol=1e-12, atol=1e-10)


def test_payload_is_a_point_mass_at_the_flange(urdf_path, table):
    m, com = 2.5, np.array([0.01, -0.02, 0.08])
    ref, dref = build_model(urdf_path, table)
    pay, dpay = build_model(urdf_path, table, payload_mass=m, payload_com=com)
    assert pin.computeTotalMass(pay) == pytest.approx(pin.computeTotalMass(ref) + m)
    flange = flange_placement(pay, table)
    j6 = pay.getJointId(table.joint_names[-1])

    def height(q):  # world z of the payload point
        pin.forwardKinematics(pay, dpay, q)
        return dpay.oMi[j6].act(flange.act(com))[2]

    g0 = np.linalg.norm(pay.gravity.linear)
    for q, _, _ in STATES:
        h = 1e-6
        grad = np.array([(height(q + h * np.eye(6)[i]) - height(q - h * np.eye(6)[i])) / (2 * h)
                         for i in range(6)])
        extra = pin.computeGeneralizedGravity(pay, dpay, q) - pin.computeGeneralizedGravity(ref, dref, q)
        np.testing.assert_allclose(extra, m * g0 * grad, rtol=0, atol=1e-7)


def test_refuses_bad_model_choices(urdf_path, table):
    with pytest.raises(ValueError, match="payload_mass"):
        build_model(urdf_path, table, payload_mass=-1.0)
    with pytest.raises(ValueError, match="mass_scale"):
        build_model(urdf_path, table, mass_scale=0.0)
    with pytest.raises(ValueError, match="payload_com"):
        build_model(urdf_path, table, payload_com=(0.0, np.nan, 0.0))
    with pytest.raises(FileNotFoundError):
        build_model(urdf_path.parent / "nope.urdf", table)


def test_friction_torque_signs_and_smoothing(table):
    v = np.array([1.0, -1.0, 0.0, 1e-6, -1e-6, 0.3])
    f = friction_torque(v, table.viscous, table.coulomb_pos, table.coulomb_neg)
    np.testing.assert_allclose(f[[0, 5]], table.viscous[[0, 5]] * v[[0, 5]] + table.coulomb_pos[[0, 5]])
    assert f[1] == pytest.approx(-table.viscous[1] - table.coulomb_neg[1])
    assert f[2] == 0.0
    smooth = friction_torque(v, table.viscous, table.coulomb_pos, table.coulomb_neg, 0.01)
    assert abs(smooth[3]) < 1e-3 * table.coulomb_pos[3]  # no chatter near rest
    assert smooth[0] == pytest.approx(f[0], rel=1e-12)   # unchanged away from rest
