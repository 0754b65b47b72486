"""Section 6 Cartesian baselines: the line is followed, derivatives are consistent, t_min binds."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from minjerk_planner import cartesian as cart
from minjerk_planner import kinematics as kin
from minjerk_planner.cartesian import CARTESIAN_KINDS
from puma_description import load_table

N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
CONF = "right up flip"  # within limits along the whole Section 6 line (see test_kinematics)
T_PAPER = 1.8


@pytest.fixture(scope="module")
def table():
    return load_table()


@pytest.fixture(scope="module")
def move(table):
    T0 = kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A)
    T1 = kin.pose_from_pnoa((0.4, 0.4, -0.2), N, O, A)
    q0, _ = kin.ikine(T0, table, CONF)
    return T0, T1, q0


def rotated_goal(T1):
    # A goal with a different orientation, to exercise the slerp.
    T2 = T1.copy()
    T2[:3, :3] = T1[:3, :3] @ Rotation.from_rotvec([0.3, -0.4, 0.5]).as_matrix()
    return T2


def grid(T, m):
    return np.linspace(0.0, T, m)


def test_path_parameter_triangular():
    t = grid(T_PAPER, 801)
    s, sd, sdd, sddd = cart.path_parameter("cartesian_triangular", T_PAPER, t)
    assert (s[0], s[-1]) == (0.0, pytest.approx(1.0, abs=1e-14))
    for d in (sd, sdd):
        assert d[0] == pytest.approx(0, abs=1e-14) and d[-1] == pytest.approx(0, abs=1e-12)
    assert np.all(np.diff(s) >= 0)
    # Bang-bang jerk on S = 1: peaks 2/T, 8/T^2 (at T/4), 32/T^3 (ERRATA).
    assert sd.max() == pytest.approx(2 / T_PAPER) and sdd[200] == pytest.approx(8 / T_PAPER**2)
    np.testing.assert_allclose(np.abs(sddd), 32 / T_PAPER**3)
    # Outside [0, T] at rest.
    s, sd, sdd, sddd = cart.path_parameter("cartesian_triangular", T_PAPER, [-0.1, T_PAPER + 0.1])
    np.testing.assert_array_equal(s, [0, 1])
    assert not np.any(sd) and not np.any(sdd) and not np.any(sddd)


def test_path_parameter_constant_velocity():
    t = grid(T_PAPER, 181)
    dt = t[1] - t[0]
    s, sd, sdd, sddd = cart.path_parameter("cartesian_constant_velocity", T_PAPER, t)
    np.testing.assert_allclose(s, t / T_PAPER, atol=1e-15)
    # At rest on the t = 0 and t = T samples, 1/T strictly between.
    assert sd[0] == 0 and sd[-1] == 0 and np.all(sd[1:-1] == 1 / T_PAPER)
    # The velocity steps as one-sample-period impulses of area 1/T (backward differences).
    expect = np.zeros_like(t)
    expect[1], expect[-1] = 1 / (T_PAPER * dt), -1 / (T_PAPER * dt)
    np.testing.assert_allclose(sdd, expect, rtol=1e-12)
    assert sdd[1] * dt == pytest.approx(1 / T_PAPER) and np.sum(sdd[1:] * dt) == pytest.approx(0, abs=1e-12)
    nz = np.flatnonzero(sddd)
    assert list(nz) == [1, 2, len(t) - 1] and sddd[1] > 0 > sddd[2]
    with pytest.raises(ValueError, match="strictly increasing"):
        cart.path_parameter("cartesian_constant_velocity", T_PAPER, [0.0, 1.0, 0.5])
    with pytest.raises(ValueError, match="unknown Cartesian kind 'cartesian_wobbly'"):
        cart.path_parameter("cartesian_wobbly", T_PAPER, t)
    with pytest.raises(ValueError, match="positive"):
        cart.path_parameter("cartesian_triangular", 0.0, t)


@pytest.mark.parametrize("kind", CARTESIAN_KINDS)
@pytest.mark.parametrize("rotate", [False, True])
def test_tool_follows_the_line_and_slerp(table, move, kind, rotate):
    T0, T1, q0 = move
    if rotate:
        T1 = rotated_goal(T1)
    t = grid(T_PAPER, 361)
    smp = cart.cartesian_samples(kind, T0, T1, q0, T_PAPER, t, table)
    assert smp.q.shape == smp.qd.shape == smp.qdd.shape == smp.qddd.shape == (361, 6)
    sigma = cart.path_parameter(kind, T_PAPER, t)[0]
    Tq = kin.fkine(smp.q, table)
    p0, p1 = T0[:3, 3], T1[:3, 3]
    np.testing.assert_allclose(Tq[:, :3, 3], p0 + sigma[:, None] * (p1 - p0), atol=1e-9)
    slerp = Slerp([0, 1], Rotation.from_matrix([T0[:3, :3], T1[:3, :3]]))
    np.testing.assert_allclose(Tq[:, :3, :3], slerp(sigma).as_matrix(), atol=1e-9)
    assert np.all(kin.within_limits(smp.q, table))
    assert np.all(kin.configuration_index(smp.q, table) == kin.CONFIGURATIONS.index(CONF))
    np.testing.assert_allclose(smp.q[0], q0, atol=1e-12)  # absolute angles, from q_start


def _assert_close_to_gradient(lo, hi, t, mask, rtol):
    num = np.gradient(lo, t, axis=0)
    np.testing.assert_allclose(num[mask], hi[mask], atol=rtol * np.abs(hi[mask]).max())


def test_triangular_derivatives_match_numerical(table, move):
    T0, T1, q0 = move
    t = grid(T_PAPER, 3601)
    smp = cart.cartesian_samples("cartesian_triangular", T0, rotated_goal(T1), q0, T_PAPER, t, table)
    dt = t[1] - t[0]
    mask = np.ones(len(t), bool)
    mask[[0, -1]] = False
    _assert_close_to_gradient(smp.q, smp.qd, t, mask, 1e-5)
    for frac in (0.0, 0.25, 0.75, 1.0):  # the path jerk jumps there (acceleration kinks)
        mask &= np.abs(t - frac * T_PAPER) > 1.5 * dt
    _assert_close_to_gradient(smp.qd, smp.qdd, t, mask, 1e-5)
    _assert_close_to_gradient(smp.qdd, smp.qddd, t, mask, 1e-4)
    # Starts and ends at rest.
    for d in (smp.qd, smp.qdd):
        np.testing.assert_allclose(d[[0, -1]], 0.0, atol=1e-12)


def test_constant_velocity_derivatives_and_speed(table, move):
    T0, T1, q0 = move
    t = grid(T_PAPER, 3601)
    dt = t[1] - t[0]
    smp = cart.cartesian_samples("cartesian_constant_velocity", T0, T1, q0, T_PAPER, t, table)
    inside = (t > 3 * dt) & (t < T_PAPER - 3 * dt)
    for lo, hi in ((smp.q, smp.qd), (smp.qd, smp.qdd), (smp.qdd, smp.qddd)):
        _assert_close_to_gradient(lo, hi, t, inside, 1e-4)
    # Cartesian speed L/T inside (tool velocity = d/de FK(q + e qd)), rest at both end samples.
    L = np.linalg.norm(T1[:3, 3] - T0[:3, 3])
    eps = 1e-6
    pdot = (kin.fkine(smp.q + eps * smp.qd, table)[:, :3, 3]
            - kin.fkine(smp.q - eps * smp.qd, table)[:, :3, 3]) / (2 * eps)
    speed = np.linalg.norm(pdot, axis=1)
    np.testing.assert_allclose(speed[1:-1], L / T_PAPER, rtol=1e-7)
    np.testing.assert_allclose(pdot[1:-1], np.tile((T1[:3, 3] - T0[:3, 3]) / T_PAPER, (len(t) - 2, 1)),
                               atol=1e-7)
    assert speed[0] == 0 and speed[-1] == 0
    # The velocity jump appears as a one-sample acceleration impulse of the right area.
    # (up to the smooth part g'' s'^2 dt).
    smooth = dt * np.abs(smp.qdd[inside]).max()
    np.testing.assert_allclose(smp.qdd[1] * dt, smp.qd[1] - smp.qd[0], atol=smooth)
    np.testing.assert_allclose(smp.qdd[-1] * dt, smp.qd[-1] - smp.qd[-2], atol=smooth)
    assert np.abs(smp.qdd[1]).max() > 100 * np.abs(smp.qdd[inside]).max()


def test_triangular_cartesian_speed(table, move):
    T0, T1, q0 = move
    t = grid(T_PAPER, 181)
    smp = cart.cartesian_samples("cartesian_triangular", T0, T1, q0, T_PAPER, t, table)
    sd = cart.path_parameter("cartesian_triangular", T_PAPER, t)[1]
    eps = 1e-6
    pdot = (kin.fkine(smp.q + eps * smp.qd, table)[:, :3, 3]
            - kin.fkine(smp.q - eps * smp.qd, table)[:, :3, 3]) / (2 * eps)
    np.testing.assert_allclose(pdot, sd[:, None] * (T1[:3, 3] - T0[:3, 3]), atol=1e-8)


@pytest.mark.parametrize("kind", CARTESIAN_KINDS)
def test_t_min_meets_binding_limit(table, move, kind):
    T0, T1, q0 = move
    t_min, per_joint = cart.cartesian_t_min(kind, T0, T1, q0, table)
    assert per_joint.shape == (6,) and t_min == per_joint.max()
    smp = cart.cartesian_samples(kind, T0, T1, q0, t_min, grid(t_min, 2999), table)
    ratio = np.abs(smp.qd).max(0) / table.v_max
    if kind == "cartesian_triangular":
        ratio = np.maximum(ratio, np.abs(smp.qdd).max(0) / table.a_max)
    # (constant velocity: its acceleration is an impulse for any T, only velocity limits count)
    binding = int(np.argmax(per_joint))
    print(f"{kind}: t_min = {t_min:.4f} s, per joint {np.round(per_joint, 4)}, "
          f"binding joint {binding + 1}, ratios at t_min {np.round(ratio, 4)}")
    assert ratio[binding] == pytest.approx(1.0, abs=1e-3)
    assert np.all(ratio <= 1 + 1e-5)
    # Exact time scaling: at 1.25 t_min the ratios fall as 1/T (velocity) or 1/T^2.
    slow = cart.cartesian_samples(kind, T0, T1, q0, 1.25 * t_min, grid(1.25 * t_min, 2999), table)
    np.testing.assert_allclose(np.abs(slow.qd).max(0), np.abs(smp.qd).max(0) / 1.25, rtol=1e-9)
    if kind == "cartesian_triangular":
        np.testing.assert_allclose(np.abs(slow.qdd).max(0), np.abs(smp.qdd).max(0) / 1.25**2, rtol=1e-9)


@pytest.mark.parametrize("kind", CARTESIAN_KINDS)
def test_section6_move_at_1p8_s(table, move, kind):
    T0, T1, q0 = move
    t = grid(T_PAPER, 1801)
    smp = cart.cartesian_samples(kind, T0, T1, q0, T_PAPER, t, table)
    e = kin.fkine(smp.q[-1], table) - T1
    assert np.abs(e).max() < 1e-9
    q_goal, _ = kin.ikine(T1, table, CONF, q_near=smp.q[-1])
    np.testing.assert_allclose(smp.q[-1], q_goal, atol=1e-9)
    print(f"{kind}, T = 1.8 s, {CONF}: joint 2 moves {np.rad2deg(smp.q[-1, 1] - q0[1]):.2f} deg; "
          f"peak |qd| {np.round(np.abs(smp.qd[1:-1]).max(0), 3)} rad/s")
    if kind == "cartesian_triangular":  # 1.8 s > t_min: within the velocity and acceleration limits
        assert np.all(np.abs(smp.qd).max(0) <= table.v_max) and np.all(np.abs(smp.qdd).max(0) <= table.a_max)
    for conf in ("left up noflip", "left up flip"):  # the other configurations feasible at both ends
        q0c, _ = kin.ikine(T0, table, conf)
        s = cart.cartesian_samples(kind, T0, T1, q0c, T_PAPER, t, table)
        assert np.abs(kin.fkine(s.q, table)[-1] - T1).max() < 1e-9


def test_errors(table, move):
    T0, T1, q0 = move
    t = grid(T_PAPER, 181)
    # Through the cylinder of radius d3 around the joint-1 axis.
    far = kin.pose_from_pnoa((0.0, -0.4, 0.2), N, O, A)
    with pytest.raises(kin.IKError, match=r"sigma = 0\.3.*from the joint-1 axis, inside the 0\.1500 m"):
        cart.cartesian_samples("cartesian_triangular", T0, far, q0, T_PAPER, t, table)
    # Feasible at the start, but the line leaves the limits in this configuration.
    q_rd, _ = kin.ikine(T0, table, "right down noflip")
    with pytest.raises(kin.IKError, match=r"configuration right down noflip leaves the joint limits: joint"):
        cart.cartesian_samples("cartesian_triangular", T0, T1, q_rd, T_PAPER, t, table)
    # A pure rotation about the joint-5 axis from q5 = -0.3 to +0.3 in "noflip": through q5 = 0.
    qa = np.array([0.3, 0.5, -1.2, 0.7, -0.3, 0.2])
    qb = qa + [0, 0, 0, 0, 0.6, 0]
    with pytest.raises(kin.IKError, match="passes a wrist singularity"):
        cart.cartesian_samples("cartesian_constant_velocity", kin.fkine(qa, table), kin.fkine(qb, table),
                               qa, T_PAPER, t, table)
    with pytest.raises(ValueError, match="q_start does not reach T_start"):
        cart.cartesian_samples("cartesian_triangular", T0, T1, q0 + 0.01, T_PAPER, t, table)
    q_luf, _ = kin.ikine(T0, table, "left up flip")
    with pytest.raises(ValueError, match="configuration left up flip, not the requested right up flip"):
        cart.cartesian_samples("cartesian_triangular", T0, T1, q_luf, T_PAPER, t, table, configuration=CONF)
    with pytest.raises(ValueError, match="unknown Cartesian kind"):
        cart.cartesian_t_min("straight", T0, T1, q0, table)
    with pytest.raises(ValueError, match="T_goal is not a rigid transform"):
        cart.cartesian_samples("cartesian_triangular", T0, 2 * T1, q0, T_PAPER, t, table)
