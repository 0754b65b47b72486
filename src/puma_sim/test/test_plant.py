"""The PyBullet plant against Pinocchio (and roboticstoolbox's friction), per profile."""
import copy

import numpy as np
import pinocchio as pin
import pytest

from puma_description.robot import load_robot
from puma_sim.plant import Plant, PlantState, load_sim_config, urdf_with_payload

ROBOT = load_robot("puma560")
TABLE = ROBOT.table  # the PUMA's own numbers (G, ...), as the tests' oracle
URDF = ROBOT.urdf_path
DT = 1e-3
Q0 = np.array([0.3, 0.6, -0.9, 0.4, 0.5, -0.2])


def config(profile, **changes):
    """A profile with nested overrides, e.g. config('realistic', actuator_lag={'enabled': False})."""
    cfg = load_sim_config(profile=profile)
    for key, value in changes.items():
        if isinstance(value, dict):
            cfg[key].update(value)
        else:
            cfg[key] = value
    return cfg


def rigid_realistic(**changes):
    """Realistic with only the armature (friction, saturation, lag, encoder off)."""
    base = dict(friction={"viscous": False, "coulomb": False}, saturation=False,
                actuator_lag={"enabled": False}, encoder={"enabled": False})
    base.update(changes)
    return config("realistic", **base)


@pytest.fixture
def make_plant():
    plants = []

    def make(cfg, **kw):
        p = Plant(ROBOT, cfg, dt=DT, **kw)
        plants.append(p)
        return p

    yield make
    for p in plants:
        p.close()


def pin_model(armature=False):
    model = pin.buildModelFromUrdf(str(URDF))
    if armature:
        model.armature = TABLE.armature.copy()
    return model, model.createData()


def rtb_friction(qd):
    """roboticstoolbox's joint friction (joint side, sign: opposes qd)."""
    rtb = pytest.importorskip("roboticstoolbox")
    robot = rtb.models.DH.Puma560()
    return np.array([L.friction(v) for L, v in zip(robot.links, qd)])


# ---------------------------------------------------------------- config


def test_profiles_load_and_default_is_realistic():
    assert load_sim_config()["profile"] == "realistic"
    ideal, real = load_sim_config(profile="ideal"), load_sim_config(profile="realistic")
    assert not ideal["armature"] and not ideal["saturation"] and not ideal["encoder"]["enabled"]
    assert not ideal["friction"]["viscous"] and not ideal["friction"]["coulomb"]
    assert not ideal["actuator_lag"]["enabled"] and ideal["command_delay_steps"] == 0
    assert real["armature"] and real["saturation"] and real["actuator_lag"]["enabled"]
    assert real["friction"]["viscous"] and real["friction"]["coulomb"] and real["encoder"]["enabled"]
    assert ideal["gravity"] == real["gravity"] == [0.0, 0.0, -9.81]


def test_every_value_in_sim_yaml_is_tagged():
    """Each value line carries a source/assumption tag, on its line or on the comment block above."""
    lines = open(load_sim_config()["source"]).read().splitlines()
    tags = ("[C94]", "[T]", "[S]", "[P]", "[A]", "[D]")
    for i, line in enumerate(lines):
        body = line.split("#")[0].strip()
        if not body or body.endswith(":"):
            continue  # comment, blank or a section header
        j, context = i, line
        while j > 0 and lines[j - 1].strip().startswith("#"):
            j -= 1
            context += lines[j]
        assert any(t in context for t in tags), f"line {i + 1} has no source tag: {line!r}"


def test_bad_config_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no plant profile"):
        load_sim_config(profile="nonexistent")
    cfg = load_sim_config(profile="ideal")
    cfg["frictoin"] = cfg.pop("friction")
    with pytest.raises(ValueError, match="frictoin"):
        Plant(ROBOT, cfg)
    cfg = load_sim_config(profile="realistic")
    cfg["encoder"]["velocity"] = "guess"
    with pytest.raises(ValueError, match="velocity"):
        Plant(ROBOT, cfg)
    with pytest.raises(ValueError, match="dt"):
        Plant(ROBOT, load_sim_config(profile="ideal"), dt=0.0)


def test_friction_without_armature_is_refused():
    """The trap: wrist links alone are ~1e-3 kg m^2; friction on them diverges at 1 kHz."""
    with pytest.raises(ValueError, match="too stiff"):
        Plant(ROBOT, config("realistic", armature=False))


# ---------------------------------------------------------------- API basics


def test_api_and_initial_state(make_plant):
    p = make_plant(config("ideal"))
    assert p.joint_names == TABLE.joint_names and p.n == 6 and p.dt == DT
    s = p.state
    assert isinstance(s, PlantState) and s.t == 0.0
    np.testing.assert_array_equal(s.q, np.zeros(6))
    assert s.limit_hit.dtype == bool and not s.limit_hit.any()
    s = p.reset(Q0, qd=np.full(6, 0.1))
    np.testing.assert_array_equal(s.q, Q0)
    np.testing.assert_array_equal(s.qd, np.full(6, 0.1))
    for _ in range(3):
        s = p.step(np.zeros(6))
    assert s.t == pytest.approx(3 * DT, abs=1e-15)
    assert p.reset(Q0).t == s.t  # the clock keeps running over a reset
    assert p.reset(Q0, t=0.0).t == 0.0


@pytest.mark.parametrize("bad", [
    [0.0] * 5, [0.0] * 7, [[0.0] * 6], [np.nan] + [0.0] * 5, [0.0] * 5 + [np.inf], "torque", None,
])
def test_bad_tau_raises_value_error(make_plant, bad):
    p = make_plant(config("ideal"))
    before = p.state
    with pytest.raises(ValueError):
        p.step(bad)
    after = p.state
    assert after.t == before.t and np.array_equal(after.q, before.q)  # nothing happened


def test_bad_reset_raises_value_error(make_plant):
    p = make_plant(config("ideal"))
    q = Q0.copy()
    q[1] = TABLE.q_max[1] + 0.1
    with pytest.raises(ValueError, match="joint_2"):
        p.reset(q)
    with pytest.raises(ValueError):
        p.reset(Q0, qd=[np.nan] * 6)
    with pytest.raises(ValueError):
        p.reset(Q0[:5])


# ---------------------------------------------------------------- ideal: rigid body


def test_ideal_gravity_torques_hold_the_arm(make_plant):
    model, data = pin_model()
    p = make_plant(config("ideal"))
    worst = 0.0
    for q0 in (Q0, np.array([-1.0, 1.2, -0.3, -0.7, 1.1, 2.0])):
        p.reset(q0)
        g = pin.rnea(model, data, q0, np.zeros(6), np.zeros(6)).copy()
        for _ in range(2000):
            s = p.step(g)
        worst = max(worst, np.abs(s.q - q0).max())
    print(f"ideal hold, 2 s at 1 kHz: max drift = {worst:.3g} rad")
    assert worst < 1e-6


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_one_step_matches_pinocchio_aba(make_plant, profile):
    """Semi-implicit Euler on aba: qd+ = qd + dt aba, q+ = q + dt qd+ (realistic: model.armature)."""
    cfg = config("ideal") if profile == "ideal" else rigid_realistic()
    model, data = pin_model(armature=profile == "realistic")
    p = make_plant(cfg)
    rng = np.random.default_rng(7)
    err = 0.0
    for _ in range(40):
        q = rng.uniform(TABLE.q_min + 0.2, TABLE.q_max - 0.2)
        qd = rng.uniform(-1, 1, 6) * TABLE.v_max
        tau = rng.uniform(-1, 1, 6) * TABLE.tau_max
        p.reset(q, qd)
        s = p.step(tau)
        qd_next = qd + DT * pin.aba(model, data, q, qd, tau)
        q_next = q + DT * qd_next
        err = max(err, np.abs(s.qd - qd_next).max(), np.abs(s.q - q_next).max())
        np.testing.assert_array_equal(s.tau, tau)
    print(f"{profile}: one step vs aba, max |err| = {err:.3g}")
    assert err < 1e-9


def test_realistic_step_with_friction_and_lag_matches_aba(make_plant):
    """Friction (RTB's, at |qd| >> tanh width) and the first-order lag, accounted for."""
    cfg = config("realistic", saturation=False, encoder={"enabled": False})
    model, data = pin_model(armature=True)
    p = make_plant(cfg)
    gain = 1.0 - np.exp(-2 * np.pi * cfg["actuator_lag"]["bandwidth_hz"] * DT)
    rng = np.random.default_rng(8)
    for _ in range(20):
        q = rng.uniform(TABLE.q_min + 0.2, TABLE.q_max - 0.2)
        qd = rng.choice([-1, 1], 6) * rng.uniform(0.5, 1.0, 6) * TABLE.v_max
        tau0, tau = rng.uniform(-1, 1, (2, 6)) * TABLE.tau_max
        p.reset(q, qd, tau=tau0)
        s = p.step(tau)
        applied = tau0 + gain * (tau - tau0)
        qd_next = qd + DT * pin.aba(model, data, q, qd, applied + rtb_friction(qd))
        np.testing.assert_allclose(s.tau, applied, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.qd, qd_next, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s.q, q + DT * qd_next, rtol=0, atol=1e-9)
        np.testing.assert_allclose(p.friction_torque, rtb_friction(qd), rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------- realistic effects


def test_friction_matches_rtb_and_opposes_motion(make_plant):
    p = make_plant(config("realistic"))
    for v in (0.5, 1.0, 3.0):
        for sign in (1, -1):
            qd = sign * v * np.ones(6)
            np.testing.assert_allclose(-p.friction(qd), rtb_friction(qd), rtol=1e-12)
    # asymmetric Coulomb levels, chosen by the joint velocity's sign (joints 1, 3 have G < 0)
    np.testing.assert_allclose(p.friction(np.full(6, 1.0)) - TABLE.viscous, TABLE.coulomb_pos, rtol=1e-12)
    np.testing.assert_allclose(p.friction(np.full(6, -1.0)) + TABLE.viscous, -TABLE.coulomb_neg, rtol=1e-12)
    np.testing.assert_array_equal(p.friction(np.zeros(6)), np.zeros(6))
    # smooth through zero: half the Coulomb level at tanh^-1(1/2) widths
    w = p.config["friction"]["coulomb_tanh_width"]
    small = np.full(6, np.arctanh(0.5) * w)
    np.testing.assert_allclose(p.friction(small) - TABLE.viscous * small, 0.5 * TABLE.coulomb_pos, rtol=1e-12)


def test_friction_drains_kinetic_energy(make_plant):
    """Gravity compensated, arm coasting: friction opposes every joint and brakes it; without it, it coasts."""
    model, data = pin_model(armature=True)
    def coast(cfg):
        p = make_plant(cfg)
        p.reset(Q0, qd=np.array([0.8, -0.6, 0.7, -1.0, 1.0, 1.2]))
        energies = []
        for _ in range(600):
            st = p.true_state
            s = p.step(pin.computeGeneralizedGravity(model, data, st.q))
            if p.config["friction"]["coulomb"]:
                moving = np.abs(st.qd) > 1e-9
                assert np.all(p.friction_torque[moving] * st.qd[moving] < 0)
            M = pin.crba(model, data, s.q)
            M = np.triu(M) + np.triu(M, 1).T
            energies.append(0.5 * s.qd @ M @ s.qd)
        return np.array(energies), p.true_state.qd

    e_free, _ = coast(rigid_realistic())
    e_fric, qd_fric = coast(rigid_realistic(friction={"viscous": True, "coulomb": True}))
    assert abs(e_free[-1] / e_free[0] - 1) < 0.02           # no friction: coasts (energy kept)
    assert e_fric[-1] < 1e-3 * e_fric[0]                     # friction: stopped in 0.6 s
    assert np.all(np.diff(e_fric) <= 1e-9)                   # and it never pumps energy in
    assert np.abs(qd_fric).max() < 0.02


def test_saturation_clips_at_tau_max(make_plant):
    p = make_plant(rigid_realistic(saturation=True))
    p.reset(Q0)
    s = p.step(3 * TABLE.tau_max)
    np.testing.assert_array_equal(s.tau, TABLE.tau_max)
    p.reset(Q0)
    cmd = np.array([-500.0, 10.0, -1e9, 1.0, -21.0, 1e9])
    s = p.step(cmd)
    np.testing.assert_array_equal(s.tau, np.clip(cmd, -TABLE.tau_max, TABLE.tau_max))
    # with the lag: never beyond, converging onto the limit
    p = make_plant(config("realistic", encoder={"enabled": False}))
    p.reset(Q0)
    for _ in range(20):
        s = p.step(-5 * TABLE.tau_max)
        assert np.all(np.abs(s.tau) <= TABLE.tau_max)
    np.testing.assert_allclose(s.tau, -TABLE.tau_max, rtol=1e-9)
    # the ideal profile passes commands unclipped
    p = make_plant(config("ideal"))
    p.reset(Q0)
    assert np.array_equal(p.step(2 * TABLE.tau_max).tau, 2 * TABLE.tau_max)


def test_actuator_lag_is_first_order(make_plant):
    cfg = rigid_realistic(actuator_lag={"enabled": True, "bandwidth_hz": 50.0})
    p = make_plant(cfg)
    p.reset(Q0)
    cmd = np.full(6, 2.0)
    taus = np.array([p.step(cmd).tau for _ in range(10)])
    k = np.arange(1, 11)[:, None]
    np.testing.assert_allclose(taus, cmd * (1 - np.exp(-2 * np.pi * 50.0 * DT * k)), rtol=1e-12)


def test_command_delay_one_step(make_plant):
    p = make_plant(rigid_realistic(command_delay_steps=1))
    p.reset(Q0)
    a, b = np.full(6, 1.0), np.full(6, 2.0)
    np.testing.assert_array_equal(p.step(a).tau, np.zeros(6))
    np.testing.assert_array_equal(p.step(b).tau, a)
    np.testing.assert_array_equal(p.step(a).tau, b)


def test_encoder_quantisation(make_plant):
    p = make_plant(config("realistic"))
    enc = p.config["encoder"]
    res = 2 * np.pi / (enc["lines"] * enc["quadrature"] * np.abs(TABLE.G))
    np.testing.assert_allclose(p.encoder_resolution, res)
    assert np.all((res > 1e-5) & (res < 3e-5))
    p.reset(Q0 + 0.3 * res)
    for _ in range(50):
        s = p.step(np.zeros(6))
        true = p.true_state
        np.testing.assert_allclose(s.q / res, np.round(s.q / res), atol=1e-6)  # whole counts
        assert np.all(np.abs(s.q - true.q) <= res / 2 + 1e-15)
        np.testing.assert_array_equal(s.qd, true.qd)  # velocity: exact
    cfg = config("realistic", encoder={"velocity": "difference"})
    p = make_plant(cfg)
    p.reset(Q0)
    prev = p.state.q
    for _ in range(20):
        s = p.step(np.zeros(6))
        np.testing.assert_allclose(s.qd, (s.q - prev) / DT, rtol=1e-12)
        prev = s.q


def test_payload_at_the_flange(make_plant):
    """A 2 kg point payload: extra gravity torque = J(p)^T m g (Pinocchio on the bare URDF), and it holds."""
    payload = {"mass": 2.0, "com": [0.0, 0.0, 0.1], "inertia": [0.0, 0.0, 0.0]}
    p = make_plant(config("ideal", payload=payload))
    model, data = pin_model()
    q = Q0
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    fid = model.getFrameId("flange")
    model.addFrame(pin.Frame("payload_com", model.frames[fid].parentJoint, fid,
                             model.frames[fid].placement * pin.SE3(np.eye(3), np.array(payload["com"])),
                             pin.FrameType.OP_FRAME))
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, model.getFrameId("payload_com"), pin.LOCAL_WORLD_ALIGNED)[:3]
    extra = J.T @ (payload["mass"] * np.array([0.0, 0.0, 9.81]))
    g_plant = pin.computeGeneralizedGravity(p.model, p.model.createData(), q)
    np.testing.assert_allclose(g_plant - pin.computeGeneralizedGravity(model, data, q), extra, atol=1e-12)
    p.reset(q)
    for _ in range(500):
        s = p.step(g_plant)
    assert np.abs(s.q - q).max() < 1e-6
    assert "payload" in urdf_with_payload(URDF.read_text(), 1.0, [0, 0, 0], [0, 0, 0], ROBOT.tip_link)


# ---------------------------------------------------------------- limits, brake, determinism


def test_joint_limits_enforced_and_reported(make_plant):
    model, data = pin_model()
    p = make_plant(config("ideal"))
    q = Q0.copy()
    q[4] = TABLE.q_max[4] - 0.02
    p.reset(q)
    hit_steps = 0
    for _ in range(300):
        g = pin.computeGeneralizedGravity(model, data, p.true_state.q)
        s = p.step(g + np.array([0, 0, 0, 0, 0.5, 0]))
        hit_steps += bool(s.limit_hit[4])
        assert not s.limit_hit[[0, 1, 2, 3, 5]].any()
    assert hit_steps > 100
    assert s.limit_hit[4] and abs(s.q[4] - TABLE.q_max[4]) < 1e-6   # resting on the stop
    # and a reset exactly at a limit is reported as such
    q = Q0.copy()
    q[2] = TABLE.q_min[2]
    assert p.reset(q).limit_hit.tolist() == [False, False, True, False, False, False]


def test_limit_flags_at_the_tolerance_band_edges(make_plant):
    """limit_hit is q <= q_min + tol or q >= q_max - tol, to the last bit of q."""
    p = make_plant(config("ideal"))
    tol = p.config["limit_tolerance"]
    lo, hi = p.q_min + tol, p.q_max - tol
    for j in range(6):
        for value, hit in ((lo[j], True), (np.nextafter(lo[j], np.inf), False),
                           (hi[j], True), (np.nextafter(hi[j], -np.inf), False)):
            q = Q0.copy()
            q[j] = value
            st = p.reset(q)
            assert p.true_state.q[j] == value  # PyBullet keeps the double as given
            want = (st.q <= lo) | (st.q >= hi)
            assert bool(st.limit_hit[j]) == hit and st.limit_hit.tolist() == want.tolist(), (j, value)
            assert p.true_state.limit_hit.tolist() == want.tolist()


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_brake_stops_and_holds(make_plant, profile):
    p = make_plant(config(profile))
    p.reset(Q0, qd=np.array([1.0, -2.0, 1.5, 3.0, -2.5, 4.0]))
    s = p.brake()
    first = p.true_state
    np.testing.assert_allclose(first.qd, 0.0, atol=1e-9)   # stopped dead in one step
    np.testing.assert_allclose(first.q, Q0, atol=1e-12)    # where it was braked
    for _ in range(1000):
        s = p.brake()
    np.testing.assert_allclose(p.true_state.q, Q0, atol=1e-12)
    model, data = pin_model()
    np.testing.assert_allclose(s.tau, pin.computeGeneralizedGravity(model, data, p.true_state.q), atol=1e-6)
    # releasing the brake: the actuators start from the holding torque, the arm stays put
    s = p.step(s.tau)
    assert np.abs(p.true_state.q - Q0).max() < 1e-6


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_determinism_bit_identical(make_plant, profile):
    a, b = make_plant(config(profile)), make_plant(config(profile))
    rng = np.random.default_rng(11)
    taus = rng.uniform(-0.3, 0.3, (300, 6)) * TABLE.tau_max
    model, data = pin_model()
    a.reset(Q0), b.reset(Q0)
    for k, tau in enumerate(taus):
        g = pin.computeGeneralizedGravity(model, data, a.state.q)
        sa, sb = (a.brake(), b.brake()) if k % 97 == 96 else (a.step(g + tau), b.step(g + tau))
        for x, y in zip(sa, sb):
            assert np.array_equal(x, y)
    assert not np.array_equal(a.state.q, Q0)


def test_config_dict_is_not_shared(make_plant):
    cfg = config("realistic")
    saved = copy.deepcopy(cfg)
    p = make_plant(cfg)
    cfg["saturation"] = False
    assert p.config["saturation"] is True
    assert cfg.keys() == saved.keys()


@pytest.mark.parametrize("profile", ["ideal", "realistic"])
def test_checked_step_is_the_step(make_plant, profile):
    """step(tau, checked=True) (SimStepper's path, the command already validated) steps as step(tau)."""
    a, b = make_plant(config(profile)), make_plant(config(profile))
    rng = np.random.default_rng(5)
    model, data = pin_model()
    a.reset(Q0), b.reset(Q0)
    for tau in rng.uniform(-0.3, 0.3, (200, 6)) * TABLE.tau_max:
        g = pin.computeGeneralizedGravity(model, data, a.state.q)
        cmd = g + tau
        sa, sb = a.step(cmd.tolist()), b.step(cmd.copy(), checked=True)
        for x, y in zip(sa, sb):
            assert np.array_equal(x, y)
        assert np.array_equal(a.friction_torque, b.friction_torque)
    assert not np.array_equal(a.state.q, Q0)


def test_pinocchio_returns_fresh_torque_arrays():
    """The plant keeps rnea's result without copying it: Pinocchio must hand back a new array."""
    model, data = pin_model()
    q = np.zeros(6)
    first = pin.rnea(model, data, q, q, np.ones(6))
    kept = first.copy()
    second = pin.rnea(model, data, q, q, -np.ones(6))
    assert np.array_equal(first, kept) and not np.array_equal(first, second)
    assert first.flags.owndata
