"""Pinocchio on the URDF against peers: roboticstoolbox-python's DH Puma560 and PyBullet.

RTB is set up as the same rigid body: pedestal ``d1 = 0``, the table's [V]
corrections (link 1 mass/inertia, link 3 Izz) applied, rotor inertia ``Jm = 0``
and friction 0 (those belong to the simulator's profiles). Everything else is
RTB's own number, and a test checks that the table agrees with it.
"""
import numpy as np
import pinocchio as pin
import pytest

from puma_description import load_table
from puma_description.generate_urdf import URDF_FILE

rtb = pytest.importorskip("roboticstoolbox")

TABLE = load_table()
N_SAMPLES = 120
TOL = 1e-8


def rtb_puma(corrected=True, rigid=True):
    robot = rtb.models.DH.Puma560()
    robot.links[0].d = 0.0  # the table's base frame is at the shoulder
    if corrected:  # the table's [V] values
        robot.links[0].m = TABLE.mass[0]
        robot.links[0].I = np.diag(TABLE.inertia[0])
        robot.links[2].I = np.diag(TABLE.inertia[2])
    if rigid:
        for link in robot.links:
            link.Jm = 0.0
            link.B = 0.0
            link.Tc = [0.0, 0.0]
    robot.tool = np.block([[np.eye(3), TABLE.tool_xyz[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
    return robot


@pytest.fixture(scope="module")
def pin_model():
    model = pin.buildModelFromUrdf(str(URDF_FILE))
    return model, model.createData()


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(560)
    q = rng.uniform(TABLE.q_min, TABLE.q_max, (N_SAMPLES, 6))
    qd = rng.uniform(-1, 1, (N_SAMPLES, 6)) * TABLE.v_max
    qdd = rng.uniform(-1, 1, (N_SAMPLES, 6)) * TABLE.a_max
    return q, qd, qdd


def _sym(M):
    return np.triu(M) + np.triu(M, 1).T


def test_table_agrees_with_rtb_except_stated_corrections():
    robot = rtb.models.DH.Puma560()
    for i, L in enumerate(robot.links):
        assert L.a == TABLE.a[i] and L.alpha == TABLE.alpha[i] and L.offset == TABLE.offset[i]
        assert L.d == (TABLE.d[i] if i else L.d)  # d1: RTB's pedestal, left out by the table
        np.testing.assert_array_equal(L.r, TABLE.com[i])
        assert L.Jm == TABLE.Jm[i] and L.G == TABLE.G[i] and L.B == TABLE.B[i]
        assert tuple(L.Tc) == (TABLE.Tc_pos[i], TABLE.Tc_neg[i])
        np.testing.assert_array_equal(L.qlim, [TABLE.q_min[i], TABLE.q_max[i]])
        if i not in (0, 2):
            assert L.m == TABLE.mass[i]
            np.testing.assert_array_equal(L.I, np.diag(TABLE.inertia[i]))
    assert robot.links[2].m == TABLE.mass[2]
    np.testing.assert_array_equal(np.diag(robot.links[2].I)[:2], TABLE.inertia[2][:2])
    np.testing.assert_allclose(TABLE.armature, [0.784, 2.325, 0.577, 0.191, 0.171, 0.194], atol=1e-3)


def test_corrections_leave_joint_torques_unchanged(samples):
    """[V] link 1 changes no torque; link 3's Izz changes only M11, by <= 0.0075 kg m^2."""
    orig, corr = rtb_puma(corrected=False), rtb_puma(corrected=True)
    q, qd, qdd = samples
    only_link1 = rtb_puma(corrected=False)
    only_link1.links[0].m = TABLE.mass[0]
    only_link1.links[0].I = np.diag(TABLE.inertia[0])
    for k in range(0, N_SAMPLES, 4):
        np.testing.assert_allclose(only_link1.rne(q[k], qd[k], qdd[k]), orig.rne(q[k], qd[k], qdd[k]), atol=1e-10)
        dM = corr.inertia(q[k]) - orig.inertia(q[k])
        assert 0 <= dM[0, 0] <= 0.0075 + 1e-12
        dM[0, 0] = 0.0
        np.testing.assert_allclose(dM, 0.0, atol=1e-10)


def test_rne_matches_rtb(pin_model, samples):
    model, data = pin_model
    robot = rtb_puma()
    q, qd, qdd = samples
    err = max(np.abs(pin.rnea(model, data, q[k], qd[k], qdd[k]) - robot.rne(q[k], qd[k], qdd[k])).max()
              for k in range(N_SAMPLES))
    print(f"rnea vs RTB rne: max |err| = {err:.3g} N m")
    assert err < TOL


def test_inertia_matches_rtb(pin_model, samples):
    model, data = pin_model
    robot = rtb_puma()
    q = samples[0]
    err = max(np.abs(_sym(pin.crba(model, data, q[k])) - robot.inertia(q[k])).max() for k in range(N_SAMPLES))
    print(f"crba vs RTB inertia: max |err| = {err:.3g} kg m^2")
    assert err < TOL


def test_gravload_matches_rtb(pin_model, samples):
    model, data = pin_model
    robot = rtb_puma()
    q = samples[0]
    err = max(np.abs(pin.computeGeneralizedGravity(model, data, q[k]) - robot.gravload(q[k])).max()
              for k in range(N_SAMPLES))
    print(f"gravity vs RTB gravload: max |err| = {err:.3g} N m")
    assert err < TOL


def test_armature_matches_rtb_motor_inertia(pin_model, samples):
    """With model.armature = table.armature, Pinocchio = RTB with its Jm G^2 (friction still 0)."""
    model, _ = pin_model
    m = model.copy()
    m.armature = TABLE.armature.copy()
    d = m.createData()
    robot = rtb_puma()
    for i, L in enumerate(robot.links):
        L.Jm = TABLE.Jm[i]
    q, qd, qdd = samples
    err = max(np.abs(pin.rnea(m, d, q[k], qd[k], qdd[k]) - robot.rne(q[k], qd[k], qdd[k])).max()
              for k in range(0, N_SAMPLES, 2))
    assert err < TOL
    errM = max(np.abs(_sym(pin.crba(m, d, q[k])) - robot.inertia(q[k])).max() for k in range(0, N_SAMPLES, 2))
    assert errM < TOL


def test_fkine_matches_rtb(pin_model, samples):
    model, data = pin_model
    robot = rtb_puma()
    fid = model.getFrameId("tool0")
    err = 0.0
    for q in samples[0]:
        pin.framesForwardKinematics(model, data, q)
        err = max(err, np.abs(data.oMf[fid].homogeneous - robot.fkine(q).A).max())
    print(f"tool0 vs RTB fkine: max |err| = {err:.3g}")
    assert err < TOL


def test_pybullet_inverse_dynamics_matches_rnea(pin_model, samples):
    import pybullet as pb

    model, data = pin_model
    cid = pb.connect(pb.DIRECT)
    try:
        body = pb.loadURDF(str(URDF_FILE), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE,
                           physicsClientId=cid)
        pb.setGravity(0, 0, -9.81, physicsClientId=cid)
        names = [pb.getJointInfo(body, j, physicsClientId=cid)[1].decode()
                 for j in range(pb.getNumJoints(body, physicsClientId=cid))]
        assert names[:6] == list(TABLE.joint_names)  # movable joints first, in table order
        for j in range(pb.getNumJoints(body, physicsClientId=cid)):
            info = pb.getDynamicsInfo(body, j, physicsClientId=cid)
            if j < 6:  # PyBullet kept the file's inertia (no "Bad inertia tensor" zeroing)
                assert info[0] == TABLE.mass[j]
                np.testing.assert_allclose(info[2], TABLE.inertia[j], rtol=1e-12)
            else:
                assert info[0] == 0.0
        q, qd, qdd = samples
        err = 0.0
        for k in range(N_SAMPLES):
            tb = pb.calculateInverseDynamics(body, q[k].tolist(), qd[k].tolist(), qdd[k].tolist(),
                                             physicsClientId=cid)
            err = max(err, np.abs(np.array(tb) - pin.rnea(model, data, q[k], qd[k], qdd[k])).max())
    finally:
        pb.disconnect(physicsClientId=cid)
    print(f"PyBullet calculateInverseDynamics vs rnea: max |err| = {err:.3g} N m")
    assert err < TOL
