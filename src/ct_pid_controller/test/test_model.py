"""The controller's model of the PUMA (its robot file + the model choices), checked against RTB's
Puma560 and physics. Other robots: test_robots.py."""
import warnings

import numpy as np
import pinocchio as pin
import pytest

from puma_description.robot import RobotFileError

from ct_pid_controller.model import build_model, friction_torque, mass_matrix, tip_placement

RNG = np.random.default_rng(7)
STATES = [(RNG.uniform(-1.5, 1.5, 6), RNG.normal(size=6), RNG.normal(size=6)) for _ in range(5)]


@pytest.fixture(scope="module")
def rtb_puma(robot):
    """roboticstoolbox-python's Puma560 (Corke 1994) brought to the suite's table:
    no pedestal, and the table's [V] link-3 Izz (see config/puma560.yaml)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import roboticstoolbox as rtb

        rtb_robot = rtb.models.DH.Puma560()
    rtb_robot.links[0].d = 0.0
    rtb_robot.links[2].I = np.diag(robot.table.inertia[2])
    return rtb_robot


def test_matches_rtb_with_armature_and_friction(robot, rtb_puma):
    # RTB's rne includes the motor inertia Jm G^2 and the joint-side friction.
    model, data = build_model(robot, armature=True)
    for q, qd, qdd in STATES:
        ours = pin.rnea(model, data, q, qd, qdd) + friction_torque(
            qd, robot.viscous, robot.coulomb_pos, robot.coulomb_neg)
        np.testing.assert_allclose(ours, rtb_puma.rne(q, qd, qdd), rtol=0, atol=1e-9)
        np.testing.assert_allclose(mass_matrix(model, data, q), rtb_puma.inertia(q), rtol=0, atol=1e-9)
        np.testing.assert_allclose(pin.computeGeneralizedGravity(model, data, q), rtb_puma.gravload(q),
                                   rtol=0, atol=1e-9)


def test_armature_on_off(robot):
    on, don = build_model(robot, armature=True)
    off, doff = build_model(robot, armature=False)
    np.testing.assert_array_equal(on.armature, robot.armature)
    np.testing.assert_array_equal(off.armature, 0.0)
    q = STATES[0][0]
    np.testing.assert_allclose(mass_matrix(on, don, q) - mass_matrix(off, doff, q), np.diag(robot.armature),
                               atol=1e-12)


def test_mass_scale_scales_the_links(robot):
    ref, dref = build_model(robot, armature=False)
    big, dbig = build_model(robot, armature=False, mass_scale=1.3)
    assert pin.computeTotalMass(big) == pytest.approx(1.3 * pin.computeTotalMass(ref))
    for q, qd, qdd in STATES:
        np.testing.assert_allclose(pin.rnea(big, dbig, q, qd, qdd), 1.3 * pin.rnea(ref, dref, q, qd, qdd),
                                   rtol=1e-12, atol=1e-10)


def test_payload_is_a_point_mass_at_the_flange(robot):
    m, com = 2.5, np.array([0.01, -0.02, 0.08])
    ref, dref = build_model(robot)
    pay, dpay = build_model(robot, payload_mass=m, payload_com=com)
    assert pin.computeTotalMass(pay) == pytest.approx(pin.computeTotalMass(ref) + m)
    flange = tip_placement(pay, robot)  # the PUMA's tool0 = its flange, DH frame {6}
    assert flange.isIdentity()
    j6 = pay.getJointId(robot.joint_names[-1])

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


def test_refuses_bad_model_choices(robot):
    with pytest.raises(ValueError, match="payload_mass"):
        build_model(robot, payload_mass=-1.0)
    with pytest.raises(ValueError, match="mass_scale"):
        build_model(robot, mass_scale=0.0)
    with pytest.raises(ValueError, match="payload_com"):
        build_model(robot, payload_com=(0.0, np.nan, 0.0))
    with pytest.raises(TypeError):  # the robot is the one argument: the URDF and limits come from it
        build_model(robot.urdf_path, robot)
    with pytest.raises(RobotFileError, match="no such file"):
        build_model(robot.urdf_path.parent / "nope.yaml")


def test_friction_torque_signs_and_smoothing(robot):
    v = np.array([1.0, -1.0, 0.0, 1e-6, -1e-6, 0.3])
    f = friction_torque(v, robot.viscous, robot.coulomb_pos, robot.coulomb_neg)
    np.testing.assert_allclose(f[[0, 5]], robot.viscous[[0, 5]] * v[[0, 5]] + robot.coulomb_pos[[0, 5]])
    assert f[1] == pytest.approx(-robot.viscous[1] - robot.coulomb_neg[1])
    assert f[2] == 0.0
    smooth = friction_torque(v, robot.viscous, robot.coulomb_pos, robot.coulomb_neg, 0.01)
    assert abs(smooth[3]) < 1e-3 * robot.coulomb_pos[3]  # no chatter near rest
    assert smooth[0] == pytest.approx(f[0], rel=1e-12)   # unchanged away from rest
