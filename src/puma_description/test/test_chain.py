"""``robot.kinematics`` (:class:`puma_description.chain.ChainKinematics`) against Pinocchio.

On the shipped ur5, panda and puma560 and on test_robot.py's 3-joint arm (a world root,
a rotated mount before the first joint, skew axes, a fixed tool joint): the tip pose in
base_link, the geometric Jacobian (LOCAL_WORLD_ALIGNED, expressed in base_link) and its
rate J' are Pinocchio's to 1e-12; J'' is the central difference of Pinocchio's J' along
q(s) = q + s v + s^2/2 a; batched calls are the per-point ones. Then the pose error (the
log of the rotation error, also at and near pi) and the least-norm solve.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from puma_description.chain import LOG_NEAR_PI, min_norm_solve, pose_error, pose_error_one
from puma_description.robot import load_robot
from test_robot import write_arm

N_SAMPLES = 50
TOL = 1e-12
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@pytest.fixture(scope="module", params=["ur5", "panda", "puma560", "arm3"])
def robot(request, tmp_path_factory):
    if request.param == "arm3":
        return load_robot(write_arm(tmp_path_factory.mktemp("arm3")))
    return load_robot(request.param)


@pytest.fixture(scope="module")
def samples(robot):
    """(q, v, a) of N_SAMPLES random states inside the robot's limits."""
    rng = np.random.default_rng(sum(map(ord, robot.name)))
    u = lambda: rng.uniform(-1.0, 1.0, (N_SAMPLES, robot.n))  # noqa: E731
    q = robot.q_min + 0.5 * (u() + 1.0) * (robot.q_max - robot.q_min)
    return q, u() * robot.v_max, u() * robot.a_max


class PinOracle:
    """Pinocchio's tip pose, Jacobian and J' of ``robot``, re-expressed in base_link."""

    def __init__(self, robot):
        self.model = robot.pin_model()
        self.data = self.model.createData()
        self.tip = self.model.getFrameId(robot.tip_link)
        self.base = self.model.getFrameId(robot.base_link)

    def __call__(self, q, v):
        model, data = self.model, self.data
        pin.computeJointJacobiansTimeVariation(model, data, q, v)  # FK, J and dJ
        pin.updateFramePlacements(model, data)
        oMb = data.oMf[self.base]
        T = (oMb.inverse() * data.oMf[self.tip]).homogeneous
        J = pin.getFrameJacobian(model, data, self.tip, LWA)
        dJ = pin.getFrameJacobianTimeVariation(model, data, self.tip, LWA)
        Rb = oMb.rotation.T  # world -> base_link (the base is fixed, so velocities only rotate)
        rot = lambda M: np.vstack([Rb @ M[:3], Rb @ M[3:]])  # noqa: E731
        return T, rot(J), rot(dJ)


@pytest.fixture(scope="module")
def oracle(robot):
    return PinOracle(robot)


# ------------------------------------------------------------------------------ against Pinocchio
def test_fk_jacobian_and_rate_equal_pinocchio(robot, samples, oracle):
    q, v, a = samples
    kin = robot.kinematics
    T, J, J1, J2 = kin.derivatives(q, v, a)
    assert T.shape == (N_SAMPLES, 4, 4) and J.shape == J1.shape == J2.shape == (N_SAMPLES, 6, robot.n)
    for k in range(N_SAMPLES):
        T_p, J_p, J1_p = oracle(q[k], v[k])
        np.testing.assert_allclose(T[k], T_p, rtol=0, atol=TOL, err_msg=f"{robot.name} FK at {q[k]}")
        np.testing.assert_allclose(J[k], J_p, rtol=0, atol=TOL, err_msg=f"{robot.name} J at {q[k]}")
        np.testing.assert_allclose(J1[k], J1_p, rtol=0, atol=TOL, err_msg=f"{robot.name} J' at {q[k]}, {v[k]}")
    np.testing.assert_array_equal(T[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (N_SAMPLES, 4)))


def test_second_derivative_is_the_rate_of_pinocchios_rate(robot, samples, oracle):
    """J'' = d/ds J'(q(s), q'(s)) at s = 0, q(s) = q + s v + s^2/2 a, q'(s) = v + s a."""
    q, v, a = samples
    _, _, _, J2 = robot.kinematics.derivatives(q, v, a)
    h = 1e-5
    for k in range(N_SAMPLES):
        plus = oracle(q[k] + h * v[k] + 0.5 * h * h * a[k], v[k] + h * a[k])[2]
        minus = oracle(q[k] - h * v[k] + 0.5 * h * h * a[k], v[k] - h * a[k])[2]
        fd = (plus - minus) / (2.0 * h)
        scale = max(1.0, np.abs(fd).max())
        assert np.abs(J2[k] - fd).max() <= 1e-7 * scale, (robot.name, k, np.abs(J2[k] - fd).max(), scale)


def test_rates_without_acceleration(robot, samples):
    q, v, a = samples
    kin = robot.kinematics
    T, J, J1, J2 = kin.derivatives(q, v)
    assert J2 is None
    frames = kin.frames(q)
    J1b, J2b = kin.rates(frames, v, a)
    np.testing.assert_array_equal(J1, J1b)
    np.testing.assert_array_equal(J2b, kin.derivatives(q, v, a)[3])
    np.testing.assert_array_equal(T, kin.fkine(q))
    np.testing.assert_array_equal(J, kin.jacobian(q))


def test_frames_axes_and_points(robot, samples, oracle):
    """``frames``' joint axes and points are Pinocchio's joint frames' (z of a revolute joint
    frame about its axis, origin), in base_link."""
    q = samples[0][:5]
    kin = robot.kinematics
    _, z, p = kin.frames(q)
    model, data = oracle.model, oracle.data
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k])
        pin.updateFramePlacements(model, data)
        bMo = data.oMf[oracle.base].inverse()
        for i, joint in enumerate(robot.chain):
            oMi = bMo * data.oMi[i + 1]
            np.testing.assert_allclose(p[k, i], oMi.translation, rtol=0, atol=TOL)
            np.testing.assert_allclose(z[k, i], oMi.rotation @ joint.axis, rtol=0, atol=TOL)


def test_jacobian_is_the_first_order_pose_change(robot, samples):
    """``pose_error(fk(q + dq), fk(q)) = J dq + O(|dq|^2)``: the Jacobian and the pose error
    speak the same twist, [v; w] in base_link."""
    q = samples[0][:10]
    kin = robot.kinematics
    rng = np.random.default_rng(7)
    dq = rng.normal(size=q.shape)
    dq /= np.linalg.norm(dq, axis=-1, keepdims=True)
    J = kin.jacobian(q)
    for eps in (1e-4, 1e-5):
        e = pose_error(kin.fkine(q + eps * dq), kin.fkine(q))
        lin = eps * np.einsum("kij,kj->ki", J, dq)
        assert np.abs(e - lin).max() < 20.0 * eps * eps


# ------------------------------------------------------------------------------ batches
def test_batched_calls_equal_per_point_calls(robot, samples):
    q, v, a = samples
    kin = robot.kinematics
    M, N = 5, 10
    for shape in ((N_SAMPLES,), (M, N)):
        qs, vs, as_ = (x.reshape(shape + (robot.n,)) for x in (q, v, a))
        T, J, J1, J2 = kin.derivatives(qs, vs, as_)
        z, p = kin.frames(qs)[1:]
        assert T.shape == shape + (4, 4) and J.shape == shape + (6, robot.n)
        assert z.shape == p.shape == shape + (robot.n, 3)
        for idx in np.ndindex(*shape):
            one = kin.derivatives(qs[idx], vs[idx], as_[idx])
            assert one[0].shape == (4, 4) and one[1].shape == (6, robot.n)
            for got, want in zip((T[idx], J[idx], J1[idx], J2[idx]), one):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)
            np.testing.assert_allclose(kin.fkine(qs[idx]), T[idx], rtol=0, atol=1e-14)
            np.testing.assert_allclose(kin.jacobian(qs[idx]), J[idx], rtol=0, atol=1e-14)
    # rates of a trajectory at one configuration: v and a broadcast over q's leading axes
    T, J, J1, J2 = kin.derivatives(q[0], v[:3], a[:3])
    assert J1.shape == (3, 6, robot.n)
    for k in range(3):
        np.testing.assert_allclose(J1[k], kin.derivatives(q[0], v[k], a[k])[2], rtol=0, atol=1e-14)


def test_fk_jacobian_one_equals_frames(robot, samples):
    q = samples[0]
    kin = robot.kinematics
    T, J = kin.frames(q)[0], kin.jacobian(q)
    for k in range(N_SAMPLES):
        T1, J1 = kin.fk_jacobian_one(q[k])
        assert T1.shape == (4, 4) and J1.shape == (6, robot.n)
        np.testing.assert_allclose(T1, T[k], rtol=0, atol=TOL)
        np.testing.assert_allclose(J1, J[k], rtol=0, atol=TOL)


def test_wrong_joint_count_is_refused(robot):
    with pytest.raises(ValueError, match=f"need {robot.n} values"):
        robot.kinematics.frames(np.zeros(robot.n + 1))
    with pytest.raises(ValueError, match=f"need {robot.n} values"):
        robot.kinematics.jacobian(np.zeros((4, robot.n - 1)))


# ------------------------------------------------------------------------------ pose error
def _rot(axis, angle):
    axis = np.asarray(axis, dtype=float)
    return pin.exp3(angle * axis / np.linalg.norm(axis))


def _pose(R, p):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def _pose_pairs(rng, angles):
    """(T_goal, T, axis) with R_goal R^T a rotation by each of ``angles`` about a random axis."""
    goals, poses, axes = [], [], []
    for th in angles:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = _rot(rng.normal(size=3), rng.uniform(0, np.pi))
        poses.append(_pose(R, rng.normal(size=3)))
        goals.append(_pose(_rot(axis, th) @ R, rng.normal(size=3)))
        axes.append(axis)
    return np.array(goals), np.array(poses), np.array(axes)


def test_pose_error_is_the_rotation_log():
    rng = np.random.default_rng(3)
    angles = np.concatenate([rng.uniform(0, np.pi - 0.01, 40), [1e-9, 1e-6, 5e-5, 2e-4, 0.5, LOG_NEAR_PI - 1e-6,
                                                                 LOG_NEAR_PI + 1e-6, 3.1, 3.14, np.pi - 1e-7]])
    Tg, T, axes = _pose_pairs(rng, angles)
    e = pose_error(Tg, T)
    assert e.shape == (len(angles), 6)
    np.testing.assert_allclose(e[:, :3], Tg[:, :3, 3] - T[:, :3, 3], rtol=0, atol=1e-15)
    for k, th in enumerate(angles):
        oracle = pin.log3(Tg[k, :3, :3] @ T[k, :3, :3].T)
        np.testing.assert_allclose(e[k, 3:], oracle, rtol=0, atol=1e-9, err_msg=f"angle {th}")
        np.testing.assert_allclose(e[k, 3:], th * axes[k], rtol=0, atol=1e-9, err_msg=f"angle {th}")
        one = pose_error_one(Tg[k], T[k])
        assert one.shape == (6,)
        np.testing.assert_allclose(one, e[k], rtol=0, atol=1e-13, err_msg=f"angle {th}")
    # batched over two leading axes = the flat batch
    np.testing.assert_array_equal(pose_error(Tg.reshape(5, 10, 4, 4), T.reshape(5, 10, 4, 4)).reshape(-1, 6), e)
    # one goal against many poses broadcasts
    np.testing.assert_allclose(pose_error(Tg[0], T[:3]), [pose_error_one(Tg[0], T[k]) for k in range(3)],
                               rtol=0, atol=1e-13)


def test_pose_error_near_and_at_pi():
    rng = np.random.default_rng(11)
    for axis in (rng.normal(size=3), [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, -1.0, 0.5]):
        axis = np.asarray(axis) / np.linalg.norm(axis)
        T = _pose(_rot(rng.normal(size=3), 1.0), [0.1, 0.2, 0.3])
        # 3.1 rad: past the closed form's range, the general log
        Tg = _pose(_rot(axis, 3.1) @ T[:3, :3], [0.4, 0.5, 0.6])
        for e in (pose_error(Tg, T), pose_error_one(Tg, T)):
            np.testing.assert_allclose(e, np.r_[0.3, 0.3, 0.3, 3.1 * axis], rtol=0, atol=1e-12)
        # exactly pi: R = 2 k k^T - I; the log is +-pi k (both are logs of it)
        Rpi = 2.0 * np.outer(axis, axis) - np.eye(3)
        Tg = _pose(Rpi @ T[:3, :3], T[:3, 3])
        batch, one = pose_error(Tg, T), pose_error_one(Tg, T)
        for e in (batch, one):
            np.testing.assert_allclose(e[:3], 0.0, atol=1e-15)
            assert abs(np.linalg.norm(e[3:]) - np.pi) < 1e-9
            assert abs(abs(e[3:] @ axis) - np.pi) < 1e-9
            np.testing.assert_allclose(pin.exp3(e[3:]), Rpi, rtol=0, atol=1e-9)
        sign = np.sign(batch[3:] @ one[3:])
        np.testing.assert_allclose(one, np.r_[batch[:3], sign * batch[3:]], rtol=0, atol=1e-9)


def test_pose_error_zero_at_identical_poses(robot, samples):
    T = robot.kinematics.fkine(samples[0])
    np.testing.assert_allclose(pose_error(T, T), 0.0, rtol=0, atol=1e-15)
    for k in range(len(T)):
        np.testing.assert_allclose(pose_error_one(T[k], T[k]), 0.0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(pose_error_one(np.eye(4), np.eye(4)), np.zeros(6))
    np.testing.assert_array_equal(pose_error(np.eye(4), np.eye(4)), np.zeros(6))


# ------------------------------------------------------------------------------ least norm
@pytest.mark.parametrize("n", [7, 6])
def test_min_norm_solve_is_the_least_norm_solution(n):
    rng = np.random.default_rng(n)
    J = rng.normal(size=(20, 6, n))
    b = rng.normal(size=(20, 6))
    x = min_norm_solve(J, b)
    assert x.shape == (20, n)
    for k in range(20):
        np.testing.assert_allclose(x[k], np.linalg.pinv(J[k]) @ b[k], rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(J[k] @ x[k], b[k], rtol=0, atol=1e-10)
        np.testing.assert_allclose(min_norm_solve(J[k], b[k]), x[k], rtol=1e-12, atol=1e-13)
    if n > 6:  # least norm: x lies in J's row space, so adding a null-space step only grows it
        null = np.linalg.svd(J[0])[2][-1]
        assert abs(null @ x[0]) < 1e-10
        assert np.linalg.norm(x[0] + 0.1 * null) > np.linalg.norm(x[0])


def test_min_norm_solve_on_robot_jacobians(robot, samples):
    if robot.n < 6:
        pytest.skip(f"{robot.name}: {robot.n} joints, J J^T is singular (no least-norm solve of a 6-vector)")
    q = samples[0][:10]
    J = robot.kinematics.jacobian(q)
    b = np.random.default_rng(5).normal(size=(len(q), 6))
    x = min_norm_solve(J, b)
    for k in range(len(q)):
        np.testing.assert_allclose(x[k], np.linalg.pinv(J[k]) @ b[k], rtol=1e-8, atol=1e-8)
