"""Exact dynamic T_min of fixed-shape profiles (issue 11, section 2).

Oracles: the paper's closed forms (3.15)/(4.8) for the kinematic limits, the
Cartesian module's own t_min, and for the torque an independent Pinocchio model
built here from the URDF, evaluated with rnea on trajectories sampled from
``profiles.evaluate`` (not through dynamics.py or the a/b/c decomposition).
"""
import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from minjerk_planner import cartesian, dynamic_timing as dt, kinematics as kin, profiles, timing
from minjerk_planner.dynamics import build_torque_model, default_urdf_path
from minjerk_planner.path import CartesianPath
from minjerk_planner.section5 import JointLinePath
from puma_description import load_table

TABLE = load_table()
TM = build_torque_model(TABLE)
N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
CONF = "right up flip"
KINDS = profiles.JOINT_KINDS


@pytest.fixture(scope="module")
def oracle_model():
    model = pin.buildModelFromUrdf(str(default_urdf_path()))
    model.armature = TABLE.Jm * TABLE.G**2
    return model, model.createData()


@pytest.fixture(scope="module")
def section6():
    T0 = kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A)
    T1 = kin.pose_from_pnoa((0.4, 0.4, -0.2), N, O, A)
    q0, _ = kin.ikine(T0, TABLE, CONF)
    qf, _ = kin.ikine(T1, TABLE, CONF)
    return T0, T1, q0, qf


def random_motions(k, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = TABLE.q_min * 0.8, TABLE.q_max * 0.8
    return rng.uniform(lo, hi, (k, 6)), rng.uniform(lo, hi, (k, 6))


def oracle_effort_ratio(model_data, kind, q0, qf, T, m=20001):
    """max_t |tau_i(t)| / tau_max_i over joints, by rnea on the sampled profile."""
    model, data = model_data
    S = qf - q0
    t = np.linspace(0.0, T, m)
    r = profiles.evaluate(kind, S, T, t)
    tau = np.array([pin.rnea(model, data, q0 + q, qd, qdd) for q, qd, qdd in zip(r.q, r.qd, r.qdd)])
    sgn = np.sign(S)  # Coulomb in the direction of motion (the limit from inside at the ends)
    tau += TABLE.B * TABLE.G**2 * r.qd + np.where(sgn > 0, TABLE.coulomb_pos, TABLE.coulomb_neg) * sgn
    return (np.abs(tau) / TABLE.tau_max).max(axis=0)


@pytest.mark.parametrize("kind", KINDS)
def test_kinematic_limits_give_the_papers_t_min(kind):
    q0s, qfs = random_motions(10)
    for q0, qf in zip(q0s, qfs):
        b = dt.joint_t_min(kind, q0, qf, TABLE, TM, limits=(dt.VELOCITY, dt.ACCELERATION))
        ref = timing.t_min_per_joint(kind, qf - q0, TABLE.v_max, TABLE.a_max)
        assert b.t_min == pytest.approx(ref.max(), rel=1e-9)
        np.testing.assert_allclose(b.t_min_per_joint, ref, rtol=1e-9)
        assert b.joint == int(np.argmax(ref))


@pytest.mark.parametrize("kind", KINDS)
def test_torque_t_min_is_exact_against_rnea(kind, oracle_model, section6):
    _, _, q0s_, qfs_ = section6
    q0s, qfs = random_motions(3, seed=1)
    for q0, qf in [(q0s_, qfs_)] + list(zip(q0s, qfs)):
        b = dt.joint_t_min(kind, q0, qf, TABLE, TM, limits=(dt.EFFORT,))
        assert b.limit == dt.EFFORT
        at = oracle_effort_ratio(oracle_model, kind, q0, qf, b.t_min)
        # One torque limit active to 1e-6 (the binding joint), none exceeded.
        assert at.max() == pytest.approx(1.0, abs=1e-6)
        assert int(np.argmax(at)) == b.joint
        assert oracle_effort_ratio(oracle_model, kind, q0, qf, 0.99 * b.t_min).max() > 1.0 + 1e-4
        # The other joints' peaks are on the samples only (coarse + zoomed): ~1e-4.
        np.testing.assert_allclose(b.peak_effort / TABLE.tau_max, at, atol=2e-4)


def test_binding_point_is_where_the_torque_peaks(oracle_model, section6):
    _, _, q0, qf = section6
    b = dt.joint_t_min(profiles.MIN_ENERGY, q0, qf, TABLE, TM, limits=(dt.EFFORT,))
    model, data = oracle_model
    r = profiles.evaluate(profiles.MIN_ENERGY, qf - q0, b.t_min, np.array([b.s * b.t_min]))
    tau = pin.rnea(model, data, q0 + r.q[0], r.qd[0], r.qdd[0])
    sgn = np.sign(qf - q0)[b.joint]
    tau_j = (tau[b.joint] + TABLE.B[b.joint] * TABLE.G[b.joint] ** 2 * r.qd[0, b.joint]
             + (TABLE.coulomb_pos if sgn > 0 else TABLE.coulomb_neg)[b.joint] * sgn)
    assert abs(tau_j) == pytest.approx(TABLE.tau_max[b.joint], rel=1e-8)


@pytest.mark.parametrize("kind", KINDS)
def test_coarse_grid_with_zoom_matches_brute_force(kind):
    # The between-samples argument (module docstring): 101 samples plus zoom against
    # a grid of 20001 samples, on every limit kind together and on the torque alone.
    q0s, qfs = random_motions(12, seed=2)
    for q0, qf in zip(q0s, qfs):
        for limits in (dt.LIMIT_KINDS, (dt.EFFORT,)):
            fast = dt.joint_t_min(kind, q0, qf, TABLE, TM, limits=limits)
            brute = dt.joint_t_min(kind, q0, qf, TABLE, TM, limits=limits, n_samples=20001)
            assert fast.t_min == pytest.approx(brute.t_min, rel=5e-8)


def test_dynamic_timing_is_the_largest_of_its_limits(section6):
    _, _, q0, qf = section6
    b = dt.joint_t_min(profiles.MINMAX_JERK, q0, qf, TABLE, TM)
    assert set(b.t_min_per_limit) == set(dt.DYNAMIC_LIMITS)
    assert b.t_min == pytest.approx(max(b.t_min_per_limit.values()), rel=1e-12)
    # On the Section 6 move the acceleration of joint 4 binds, at the end of phase I (s = 1/4).
    assert (b.limit, b.joint) == (dt.ACCELERATION, 3) and b.s == pytest.approx(0.25, abs=1e-9)
    assert "acceleration limit of joint_4" in b.describe(TABLE.joint_names)


def test_triangular_on_the_section6_line_matches_cartesian_t_min(section6):
    T0, T1, q0, _ = section6
    path = CartesianPath(T0, T1, q0, TABLE, CONF)
    b = dt.path_t_min(path, TABLE, None, limits=(dt.VELOCITY, dt.ACCELERATION))
    ref, per_joint = cartesian.cartesian_t_min("cartesian_triangular", T0, T1, q0, TABLE, CONF)
    assert b.t_min == pytest.approx(ref, rel=1e-6)
    np.testing.assert_allclose(b.t_min_per_joint, per_joint, rtol=1e-5)
    full = dt.path_t_min(path, TABLE, TM)
    assert full.t_min >= b.t_min * (1 - 1e-12)


def test_path_form_on_a_joint_line_equals_the_joint_form(section6):
    _, _, q0, qf = section6
    for limits in (dt.LIMIT_KINDS, (dt.EFFORT,)):
        a = dt.path_t_min(JointLinePath(q0, qf), TABLE, TM, limits=limits)
        b = dt.joint_t_min(profiles.MINMAX_JERK, q0, qf, TABLE, TM, limits=limits)
        assert a.t_min == pytest.approx(b.t_min, rel=1e-9) and (a.joint, a.limit) == (b.joint, b.limit)


def test_jerk_limit_of_the_bang_bang():
    q0 = np.zeros(6)
    qf = np.array([0.0, 1.0, 0, 0, 0, 0])
    b = dt.joint_t_min(profiles.MINMAX_JERK, q0, qf, TABLE, TM, limits=(dt.JERK,))
    assert b.t_min == pytest.approx((32 * 1.0 / TABLE.j_max[1]) ** (1 / 3), rel=1e-12)


def test_torque_exceeded_at_rest_is_refused(section6):
    _, _, q0, qf = section6
    weak = build_torque_model(dataclasses.replace(TABLE, tau_max=np.full(6, 5.0)))
    with pytest.raises(dt.InfeasibleAtRest, match="no duration keeps it within its torque limit"):
        dt.joint_t_min(profiles.MIN_ENERGY, q0, qf, TABLE, weak)


def test_bad_arguments_refused(section6):
    _, _, q0, qf = section6
    with pytest.raises(ValueError, match="unknown limit kinds"):
        dt.joint_t_min(profiles.MIN_ENERGY, q0, qf, TABLE, TM, limits=("torque",))
    with pytest.raises(ValueError, match="unknown joint profile"):
        dt.joint_t_min("cartesian_triangular", q0, qf, TABLE, TM)
    with pytest.raises(ValueError, match="no limit bounds"):
        dt.joint_t_min(profiles.MIN_ENERGY, q0, q0, TABLE, TM, limits=(dt.VELOCITY,))


# ---------------------------------------------------------------- the torque model


def test_inverse_dynamics_inverts_pinocchio_aba(oracle_model):
    # ABA (a different algorithm) on the oracle model: the torque minus friction
    # accelerates the arm by exactly the requested qdd, armature included.
    from minjerk_planner.dynamics import friction_torque, inverse_dynamics

    model, data = oracle_model
    rng = np.random.default_rng(3)
    q = rng.uniform(TABLE.q_min, TABLE.q_max, (20, 6))
    qd = rng.uniform(-1, 1, (20, 6)) * TABLE.v_max
    qdd = rng.uniform(-1, 1, (20, 6)) * TABLE.a_max
    tau = inverse_dynamics(TM, q, qd, qdd)
    fr = friction_torque(TM, qd)
    np.testing.assert_allclose(fr, TABLE.B * TABLE.G**2 * qd + np.where(qd > 0, TABLE.coulomb_pos,
                                                                         -TABLE.coulomb_neg), rtol=1e-12)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(pin.aba(model, data, q[k], qd[k], tau[k] - fr[k]), qdd[k], atol=1e-9)


def test_path_form_reproduces_inverse_dynamics(section6):
    from minjerk_planner.dynamics import inverse_dynamics, path_coefficients

    T0, T1, q0, _ = section6
    path = CartesianPath(T0, T1, q0, TABLE, CONF)
    rng = np.random.default_rng(4)
    s = rng.uniform(0, 1, 25)
    sd, sdd = rng.uniform(0, 2, (25, 1)), rng.uniform(-5, 5, (25, 1))
    g0, g1, g2 = path(s, 0), path(s, 1), path(s, 2)
    m, c, d, e = path_coefficients(TM, g0, g1, g2)
    tau = inverse_dynamics(TM, g0, g1 * sd, g1 * sdd + g2 * sd**2)
    np.testing.assert_allclose(m * sdd + c * sd**2 + d * sd + e, tau, atol=1e-9)
