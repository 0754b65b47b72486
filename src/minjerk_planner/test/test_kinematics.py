"""Closed-form PUMA 560 kinematics: round trips, the RTB peer, configurations, errors."""
import numpy as np
import pytest
import roboticstoolbox as rtb

from minjerk_planner import kinematics as kin
from minjerk_planner.kinematics import CONFIGURATIONS, IKError
from puma_description import load_table

# Section 6 (p is the wrist centre; n, o, a the rotation's columns).
N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
P_START, P_GOAL = (0.0, 0.4, 0.2), (0.4, 0.4, -0.2)
LETTERS = {"right": "r", "left": "l", "up": "u", "down": "d", "noflip": "n", "flip": "f"}


@pytest.fixture(scope="module")
def table():
    return load_table()


@pytest.fixture(scope="module")
def puma():
    robot = rtb.models.DH.Puma560()
    robot.links[0].d = 0.0  # our base frame is at the shoulder (no pedestal)
    return robot


def random_q(table, n, seed, margin=0.05, in_limits=True):
    """Random joint angles kept away from the shoulder, elbow and wrist singularities."""
    rng = np.random.default_rng(seed)
    lo, hi = (table.q_min, table.q_max) if in_limits else (-np.pi, np.pi)
    q = rng.uniform(lo, hi, size=(n, 6))
    return q[kin.singularity_margins(q, table).min(-1) > margin]


def pose_error(Ta, Tb):
    """Position error (m) and rotation angle (rad) between poses, per pose."""
    e_p = np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1)
    Rd = np.swapaxes(Ta[..., :3, :3], -1, -2) @ Tb[..., :3, :3]
    skew = np.stack([Rd[..., 2, 1] - Rd[..., 1, 2], Rd[..., 0, 2] - Rd[..., 2, 0],
                     Rd[..., 1, 0] - Rd[..., 0, 1]], -1)
    e_R = np.arctan2(np.linalg.norm(skew, axis=-1) / 2, (np.trace(Rd, axis1=-2, axis2=-1) - 1) / 2)
    return e_p, np.abs(e_R)


def rtb_code(conf):
    return "".join(LETTERS[w] for w in conf.split())


def test_fkine_matches_roboticstoolbox(table, puma):
    q = np.random.default_rng(1).uniform(-np.pi, np.pi, size=(300, 6))
    ours = kin.fkine(q, table)
    theirs = np.array(puma.fkine(q).A)
    err = np.abs(ours - theirs).max()
    print(f"FK vs RTB Puma560 (d1 = 0), 300 random q: max |dT| = {err:.2e}")
    assert err < 1e-12


def test_ik_round_trip_all_configurations(table):
    q = random_q(table, 2400, seed=2, in_limits=False)
    assert len(q) >= 1000
    T = kin.fkine(q, table)
    q_all, reach = kin.ikine_all(T, table)
    assert q_all.shape == (len(q), 8, 6) and reach.all()
    e_p, e_R = pose_error(kin.fkine(q_all, table), T[:, None])
    print(f"IK o FK over {len(q)} poses x 8 configurations: max position error {e_p.max():.2e} m, "
          f"max rotation error {e_R.max():.2e} rad")
    assert e_p.max() < 1e-9 and e_R.max() < 1e-9
    # Each column really is its configuration, and all 8 are distinct solutions.
    for i in range(8):
        assert np.all(kin.configuration_index(q_all[:, i], table) == i)
    assert np.all(np.abs(kin.wrap_angle(q_all[:, :, None] - q_all[:, None])).max(-1)
                  [:, ~np.eye(8, dtype=bool)] > 1e-3)


def test_configuration_of_is_consistent_with_ikine_all(table):
    q = random_q(table, 3000, seed=3)
    idx = kin.configuration_index(q, table)
    assert set(idx) == set(range(8))  # every configuration was exercised
    q_all, _ = kin.ikine_all(kin.fkine(q, table), table)
    back = q_all[np.arange(len(q)), idx]
    assert np.abs(kin.wrap_angle(back - q)).max() < 1e-9
    assert kin.configuration_of(q[0], table) == CONFIGURATIONS[idx[0]]
    assert list(kin.configuration_of(q[:5], table)) == [CONFIGURATIONS[i] for i in idx[:5]]


def test_configuration_labels_match_roboticstoolbox(table, puma):
    # Our words are Corke's ikine_a letters: the two solvers agree for every configuration.
    q = random_q(table, 40, seed=4)[:8]
    T = kin.fkine(q, table)
    q_all, _ = kin.ikine_all(T, table)
    for k in range(len(q)):
        for i, conf in enumerate(CONFIGURATIONS):
            sol = puma.ikine_a(T[k], rtb_code(conf))
            assert sol.success
            assert np.abs(kin.wrap_angle(sol.q - q_all[k, i])).max() < 1e-9, conf


def test_vectorised_shapes(table):
    q = random_q(table, 60, seed=5)[:12].reshape(3, 4, 6)
    T = kin.fkine(q, table)
    assert T.shape == (3, 4, 4, 4)
    q_all, reach = kin.ikine_all(T, table)
    assert q_all.shape == (3, 4, 8, 6) and reach.shape == (3, 4, 8)
    np.testing.assert_array_equal(q_all[1, 2], kin.ikine_all(T[1, 2], table)[0])


def test_wrist_singularity_is_deterministic(table):
    q = np.array([0.3, 0.5, -1.2, 0.7, 0.0, 1.1])  # q5 = 0: only q4 + q6 is determined
    T = kin.fkine(q, table)
    conf = kin.configuration_of(q, table)
    assert conf.endswith("noflip")  # sin q5 = 0 counts as noflip
    i = CONFIGURATIONS.index(conf)
    for ref, q4 in ((None, 0.0), (q, 0.7), (np.full(6, -2.0), -2.0)):
        q_all, reach = kin.ikine_all(T, table, q_ref=ref)
        assert reach.all()
        assert q_all[i, 3] == pytest.approx(q4, abs=1e-12)
        assert q_all[i + 1, 3] == pytest.approx(kin.wrap_angle(q4 + np.pi), abs=1e-12)  # flip
        e_p, e_R = pose_error(kin.fkine(q_all, table), T)
        assert e_p.max() < 1e-12 and e_R.max() < 1e-9
        np.testing.assert_array_equal(q_all, kin.ikine_all(T, table, q_ref=ref)[0])
    q_back, c = kin.ikine(T, table, conf, q_near=q)  # the reference recovers q itself
    assert c == conf
    np.testing.assert_allclose(q_back, q, atol=1e-9)


def test_ikine_returns_q_near_solution(table):
    q = random_q(table, 200, seed=6)
    q = q[kin.within_limits(q, table)][:50]
    for qk in q:
        T = kin.fkine(qk, table)
        q_back, conf = kin.ikine(T, table, q_near=qk)
        np.testing.assert_allclose(q_back, qk, atol=1e-9)
        assert conf == kin.configuration_of(qk, table)
        q_c, _ = kin.ikine(T, table, configuration=conf)
        assert kin.within_limits(q_c, table)
        assert np.abs(kin.wrap_angle(q_c - qk)).max() < 1e-9


def test_unreachable_pose_says_reach(table):
    T = kin.pose_from_pnoa((0.9, 0.3, 0.2), N, O, A)
    with pytest.raises(IKError, match=r"0\.958 m from the shoulder axis.*reaches at most 0\.864 m"):
        kin.ikine(T, table)
    with pytest.raises(IKError, match="reaches at most"):
        kin.ikine(T, table, "right up noflip")
    T = kin.pose_from_pnoa((0.05, 0.05, 0.2), N, O, A)
    with pytest.raises(IKError, match=r"from the joint-1 axis, inside the 0\.1500 m shoulder offset"):
        kin.ikine(T, table)
    q_all, reach = kin.ikine_all(T, table)
    assert not reach.any() and np.isnan(q_all).all()


def test_out_of_limits_names_the_joint(table):
    T = kin.pose_from_pnoa(P_GOAL, N, O, A)
    with pytest.raises(IKError, match=r"configuration right down flip needs joint 2 = -67\.9 deg, "
                                      r"limit \[-45, 225\], joint 4 = -131\.6 deg, limit \[-110, 170\]"):
        kin.ikine(T, table, "right down flip")
    # 0.151 m from the joint-1 axis at 90 deg: both arms need |q1| > 160 deg.
    T = kin.pose_from_pnoa((0.0, 0.151, 0.3), N, O, A)
    with pytest.raises(IKError, match=r"no solution within joint limits in any configuration: "
                                      r"right up noflip needs joint 1 = 173\.6 deg, limit \[-160, 160\]"):
        kin.ikine(T, table)


def test_wrap_to_limits(table):
    q = np.zeros(6)
    q[5] = np.deg2rad(100)
    w, ok = kin.wrap_to_limits(q, table, q_ref=np.r_[np.zeros(5), np.deg2rad(-200)])
    assert ok.all() and np.rad2deg(w[5]) == pytest.approx(-260)  # joint 6 spans +-266 deg
    w, ok = kin.wrap_to_limits(q, table)
    assert np.rad2deg(w[5]) == pytest.approx(100)
    q[1] = np.deg2rad(-100)  # = 260 deg: joint 2 [-45, 225] has no equivalent
    w, ok = kin.wrap_to_limits(q, table)
    assert list(ok) == [True, False, True, True, True, True] and w[1] == q[1]
    q[1] = np.deg2rad(-170)  # = 190 deg, inside
    w, ok = kin.wrap_to_limits(q, table)
    assert ok.all() and np.rad2deg(w[1]) == pytest.approx(190)
    assert kin.within_limits(w, table) and not kin.within_limits(q, table)
    assert kin.within_limits(np.zeros((4, 6)), table).shape == (4,)


def test_parse_configuration():
    assert kin.parse_configuration("Up, RIGHT noflip") == "right up noflip"
    assert kin.parse_configuration("left_down_flip") == "left down flip"
    assert kin.parse_configuration("ldf") == "left down flip"  # Corke's letters
    assert len(set(CONFIGURATIONS)) == 8
    assert all(kin.parse_configuration(c) == c for c in CONFIGURATIONS)
    for bad in ("right up", "right left up flip", "up down", "right up noflip extra", "", None, "xyz"):
        with pytest.raises(ValueError, match="right/left, up/down, noflip/flip"):
            kin.parse_configuration(bad)


def test_ikine_path_unwraps_and_checks(table):
    # Joint 6 runs 150 -> 250 deg: across the +-180 deg branch cut, inside its +-266 deg limit.
    q0 = np.array([0.3, 0.5, -1.2, 0.7, -0.6, np.deg2rad(150)])
    path = q0 + np.linspace(0, 1, 51)[:, None] * np.r_[0.2, 0.1, -0.1, 0.3, -0.2, np.deg2rad(100)]
    conf = kin.configuration_of(q0, table)
    q = kin.ikine_path(kin.fkine(path, table), table, conf, q0)
    np.testing.assert_allclose(q, path, atol=1e-9)
    longer = q0 + np.linspace(0, 1, 51)[:, None] * np.r_[0, 0, 0, 0, 0, np.deg2rad(130)]
    with pytest.raises(IKError, match=r"path point 45: .*joint 6 = 267\.0 deg, limit \[-266, 266\]"):
        kin.ikine_path(kin.fkine(longer, table), table, conf, q0)
    # q5 through 0 while staying "noflip": the path passes the wrist singularity.
    through = q0 + np.linspace(0, 1, 41)[:, None] * np.r_[0, 0, 0, 0, 1.2, 0]
    with pytest.raises(IKError, match="wrist singularity"):
        kin.ikine_path(kin.fkine(through, table), table, conf, q0)


def test_pose_from_pnoa(table):
    T = kin.pose_from_pnoa(P_START, N, O, A)
    np.testing.assert_array_equal(T[:3, 3], P_START)
    np.testing.assert_array_equal(T[:3, :3], np.column_stack([N, O, A]))
    for got, want in zip(kin.pose_to_pnoa(T), (P_START, N, O, A)):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match=r"orthonormal.*max \|R\^T R - I\| = 0\.21, \|det R - 1\| = 0"):
        kin.pose_from_pnoa(P_START, (1, 0, 0), (0, 1.1, 0), (0, 0, 1))  # |o| = 1.1
    with pytest.raises(ValueError, match=r"\|det R - 1\| = 2"):
        kin.pose_from_pnoa(P_START, (1, 0, 0), (0, 1, 0), (0, 0, -1))  # left-handed
    with pytest.raises(ValueError, match="n must be finite"):
        kin.pose_from_pnoa(P_START, (np.nan, 0, 1), O, A)
    with pytest.raises(ValueError, match=r"p must have exactly 3 components, got shape \(2,\)"):
        kin.pose_from_pnoa((0.0, 0.4), N, O, A)
    with pytest.raises(ValueError, match="a must be 3 numbers"):
        kin.pose_from_pnoa(P_START, N, O, ("x", 1, 0))
    with pytest.raises(ValueError, match="not a rigid transform"):
        kin.ikine(np.diag([1.0, 2.0, 1.0, 1.0]), table)


def test_section6_poses_reachable_within_limits(table, puma):
    """The paper's start and goal: every configuration, and which respect the limits."""
    feasible = {}
    for name, p in (("start", P_START), ("goal", P_GOAL)):
        T = kin.pose_from_pnoa(p, N, O, A)
        q_all, reach = kin.ikine_all(T, table)
        assert reach.all()
        q_w, ok = kin.wrap_to_limits(q_all, table)
        feasible[name] = {c for c, o in zip(CONFIGURATIONS, ok.all(-1)) if o}
        print(f"\nSection 6 {name} p = {p} (deg, wrapped into the limits; * = within limits)")
        for i, conf in enumerate(CONFIGURATIONS):
            mark = "*" if ok[i].all() else " "
            print(f"  {mark} {conf:18s} " + " ".join(f"{x:8.2f}" for x in np.rad2deg(q_w[i])))
            # Peer check: Corke's ikine_a gives the same angles for the same letters.
            assert np.abs(kin.wrap_angle(puma.ikine_a(T, rtb_code(conf)).q - q_all[i])).max() < 1e-9
        e_p, e_R = pose_error(kin.fkine(q_w, table), T)
        assert e_p.max() < 1e-12 and e_R.max() < 1e-12
        q, conf = kin.ikine(T, table)
        assert conf in feasible[name] and kin.within_limits(q, table)
    both = feasible["start"] & feasible["goal"]
    print("configurations within limits at both ends:", sorted(both))
    assert both == {"right up flip", "left up noflip", "left up flip"}


def test_chain_kinematics_is_the_closed_forms_fk(table):
    """``chain_kinematics(table)`` (the Cartesian path's analytic derivatives use it) is the DH
    table's FK, and its Jacobian and rates are those of the URDF chain ``load_robot`` builds
    from the same table (held to Pinocchio by puma_description's test_chain); a tool offset and
    joint offsets, which the shipped table has at zero, are in it too."""
    import dataclasses

    from puma_description.robot import load_robot

    rng = np.random.default_rng(3)
    q, v, a = rng.uniform(-3, 3, (200, 6)), rng.normal(size=(200, 6)), rng.normal(size=(200, 6))
    k = kin.chain_kinematics(table)
    assert kin.chain_kinematics(table) is k  # built once per table
    np.testing.assert_allclose(k.fkine(q), kin.fkine(q, table), rtol=0, atol=1e-14)
    for ours, urdf in zip(k.derivatives(q, v, a), load_robot("puma560").kinematics.derivatives(q, v, a)):
        np.testing.assert_allclose(ours, urdf, rtol=0, atol=1e-13)
    other = dataclasses.replace(table, tool_xyz=np.array([0.01, -0.02, 0.05]),
                                offset=np.array([0.1, 0.0, -0.2, 0.0, 0.3, 0.0]))
    np.testing.assert_allclose(kin.chain_kinematics(other).fkine(q), kin.fkine(q, other), rtol=0, atol=1e-14)
