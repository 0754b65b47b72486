"""The computed-torque PID law on a Pinocchio-simulated PUMA (aba, 1 kHz, semi-implicit Euler)."""
import numpy as np
import pinocchio as pin
import pytest

from ct_pid_controller.law import (Controller, Friction, NonFiniteStateError, TrackingStats,
                                   closed_loop_poles, gains_from_natural_frequency, make_gains)
from ct_pid_controller.model import build_model, friction_torque
from ct_pid_controller.sampling import Trajectory
from minjerk_planner import profiles, timing
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

DT = 1e-3
OMEGA = 40.0  # config/controller.yaml's natural_frequency
Q0 = np.array([0.2, 0.6, -0.5, 0.3, 0.4, -0.2])
S = np.array([1.0, -0.6, 0.8, 1.2, -0.9, 1.5])
PAYLOAD = dict(payload_mass=2.0, payload_com=(0.0, 0.03, 0.06))


def move(kind, robot):
    T = float(timing.t_min(kind, S, robot.v_max, robot.a_max))
    t = np.arange(int(np.floor(T / DT)) + 1) * DT
    r = profiles.evaluate(kind, S, T, t)
    return Trajectory(t, Q0 + r.q, r.qd, r.qdd)


def simulate(controller, plant, traj, q0, duration, plant_friction=None):
    """Lockstep loop: state at t_k -> command -> aba -> semi-implicit Euler step."""
    model, data = plant
    n = int(round(duration / DT)) + 1
    t = np.arange(n) * DT
    des = traj.sample(t) if traj is not None else None
    q, v = np.array(q0, float), np.zeros(6)
    out = {k: np.empty((n, 6)) for k in ("e", "tau", "q", "integral")}
    out["sat"] = np.empty((n, 6), bool)
    controller.reset(q)
    for k in range(n):
        d = None if des is None else (des.q[k], des.qd[k], des.qdd[k])
        tau, sat, e, _ = controller.step(t[k], q, v, d)
        out["e"][k], out["tau"][k], out["sat"][k], out["q"][k] = e, tau, sat, q
        out["integral"][k] = controller.integral
        applied = tau if plant_friction is None else tau - friction_torque(v, *plant_friction)
        v = v + DT * pin.aba(model, data, q, v, applied)
        q = q + DT * v
    out["t"] = t
    return out


@pytest.fixture(scope="module")
def plant(robot):
    return build_model(robot, armature=True)


def controller(robot, gains=None, friction=None, **model_kw):
    model, data = build_model(robot, **model_kw)
    return Controller(model, data, gains or gains_from_natural_frequency(OMEGA, robot.n), robot.tau_max,
                      integral_limit=0.005, friction=friction)


# ------------------------------------------------------------------- gains

@pytest.mark.parametrize("omega", [5.0, 40.0, 120.0])
def test_gains_from_omega_place_a_triple_pole(omega):
    g = gains_from_natural_frequency(omega, 6)
    np.testing.assert_allclose(g.kv, 3 * omega)
    np.testing.assert_allclose(g.kp, 3 * omega**2)
    np.testing.assert_allclose(g.ki, omega**3)
    poles = closed_loop_poles(g)
    assert poles.shape == (6, 3)
    # a triple root is found to about cbrt(machine eps) relative accuracy
    np.testing.assert_allclose(poles, -omega, rtol=1e-4)
    np.testing.assert_allclose(np.poly(np.full(3, -omega)), [1.0, g.kv[0], g.kp[0], g.ki[0]], rtol=1e-12)


def test_gain_overrides():
    g = make_gains(10.0, 6, kp=[-1.0], kv=[1, 2, 3, 4, 5, -1], ki=[0.0])
    np.testing.assert_allclose(g.kp, 300.0)
    np.testing.assert_allclose(g.kv, [1, 2, 3, 4, 5, 30])
    np.testing.assert_allclose(g.ki, 0.0)
    with pytest.raises(ValueError, match="kv override"):
        make_gains(10.0, 6, kv=[1.0, 2.0])
    with pytest.raises(ValueError, match="natural frequency"):
        gains_from_natural_frequency(0.0, 6)
    with pytest.raises(ValueError, match="one per joint"):
        gains_from_natural_frequency([10.0, 20.0], 6)


# ---------------------------------------------------------------- tracking

@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_perfect_model_tracks_within_1e4_rad(kind, robot, plant):
    traj = move(kind, robot)
    c = controller(robot)
    r = simulate(c, plant, traj, Q0, traj.duration + 0.2)
    assert np.abs(r["e"]).max() < 1e-4
    assert not r["sat"].any()
    np.testing.assert_allclose(r["q"][-1], traj.positions[-1], atol=1e-6)


def test_payload_mismatch_converges_with_integral_action(robot):
    # The plant carries a 2 kg payload the controller does not know about.
    plant = build_model(robot, armature=True, **PAYLOAD)
    traj = move(MIN_ENERGY, robot)
    hold = 0.5
    pid = simulate(controller(robot), plant, traj, Q0, traj.duration + hold)
    g = gains_from_natural_frequency(OMEGA, robot.n)
    pd = simulate(controller(robot, gains=g._replace(ki=np.zeros(6))), plant, traj, Q0,
                  traj.duration + hold)
    during = pid["t"] <= traj.duration
    assert np.abs(pid["e"][during]).max() > 1e-4   # the mismatch shows during the motion
    assert np.abs(pid["e"][-1]).max() < 1e-4        # ... and is gone 0.5 s into the hold
    assert np.abs(pd["e"][-1]).max() > 1e-4         # without Ki a static error stays
    assert np.abs(pid["e"][-1]).max() < 0.1 * np.abs(pd["e"][-1]).max()


def test_friction_compensation_on_a_plant_with_friction(robot):
    fr = Friction.from_robot(robot, velocity_epsilon=0.01)
    plant = build_model(robot, armature=True)
    plant_friction = (robot.viscous, robot.coulomb_pos, robot.coulomb_neg)
    traj = move(MIN_ENERGY, robot)
    with_fc = simulate(controller(robot, friction=fr), plant, traj, Q0, traj.duration + 0.5,
                       plant_friction)
    without = simulate(controller(robot), plant, traj, Q0, traj.duration + 0.5, plant_friction)
    assert np.abs(with_fc["e"]).max() < 0.2 * np.abs(without["e"]).max()
    assert np.abs(with_fc["e"][-1]).max() < 1e-4


# ------------------------------------------------- saturation, anti-windup

def step_response(robot, plant, gains, anti_windup=True, step=0.3, n=3000):
    """A 0.3 rad step on every joint: asks for far more than tau_max. The integral
    clamp is set out of the way (1 rad s) so that only conditional integration acts."""
    model, data = build_model(robot)
    c = Controller(model, data, gains, robot.tau_max, integral_limit=1.0, anti_windup=anti_windup)
    c.reset(Q0)
    c.hold(Q0 + step)
    q, v = Q0.copy(), np.zeros(6)
    r = {k: np.empty((n, 6)) for k in ("tau", "e", "integral")}
    r["sat"] = np.empty((n, 6), bool)
    for k in range(n):
        r["tau"][k], r["sat"][k], r["e"][k], _ = c.step(k * DT, q, v)
        r["integral"][k] = c.integral
        v = v + DT * pin.aba(plant[0], plant[1], q, v, r["tau"][k])
        q = q + DT * v
    r["overshoot"] = np.max(-r["e"] * np.sign(step), axis=0)  # e < 0: past the target
    return r


def test_saturation_with_conditional_integration(robot, plant):
    g = gains_from_natural_frequency(OMEGA, robot.n)
    r = step_response(robot, plant, g)
    assert np.all(np.abs(r["tau"]) <= robot.tau_max)
    np.testing.assert_array_equal(r["sat"], np.abs(r["tau"]) == robot.tau_max)
    assert r["sat"][:10].all()  # saturated at first on every joint
    # While a joint is saturated with e pushing the same way, its integrator does not move.
    pushing = r["sat"][1:] & (np.sign(r["e"][1:]) == np.sign(r["tau"][1:]))
    assert pushing.sum() > 500
    np.testing.assert_array_equal(np.diff(r["integral"], axis=0)[pushing], 0.0)
    np.testing.assert_array_equal(r["integral"][:10], 0.0)
    # No wind-up: the integrator stays small, the step overshoots about as much as
    # with PD alone (the overshoot is the saturation's), and the error converges.
    pd = step_response(robot, plant, g._replace(ki=np.zeros(6)))
    assert np.abs(r["integral"]).max() < 0.01
    assert np.all(r["overshoot"] < pd["overshoot"] + 0.03)
    assert np.abs(r["e"][-1]).max() < 1e-4
    # The same step with naive integration winds up to the clamp and goes wild.
    naive = step_response(robot, plant, g, anti_windup=False, n=1500)
    assert np.abs(naive["integral"]).max() > 0.5
    assert naive["overshoot"].max() > 1.0


def test_integrator_unit_behaviour(robot):
    c = controller(robot, gains=gains_from_natural_frequency(OMEGA, robot.n))
    q = Q0.copy()
    c.reset(q)
    # Not saturated: integrates e dt.
    c.hold(q + 1e-4)
    c.step(0.0, q, np.zeros(6))
    c.step(DT, q, np.zeros(6))
    np.testing.assert_allclose(c.integral, 1e-4 * DT)
    # Saturated the way e pushes: frozen.
    c.reset(q)
    c.hold(q + 0.5)
    for k in range(10):
        _, sat, _, _ = c.step(k * DT, q, np.zeros(6))
        assert sat.all()
    np.testing.assert_array_equal(c.integral, 0.0)
    # Clamped at integral_limit; long gaps are not integrated.
    c = Controller(c.model, c.data, make_gains(OMEGA, 6, kp=[0.0], kv=[0.0], ki=[1e-6]), robot.tau_max,
                   integral_limit=0.005, max_dt=0.01)
    c.reset(q)
    c.hold(q + 1.0)
    for k in range(20):
        c.step(k * 0.01, q, np.zeros(6))
    np.testing.assert_allclose(c.integral, 0.005)
    c.reset(q)
    c.hold(q + 1.0)
    c.step(0.0, q, np.zeros(6))
    c.step(100.0, q, np.zeros(6))
    np.testing.assert_allclose(c.integral, 0.005)  # 1 rad x capped 0.01 s, then clamped
    # integral_limit changed at run time (the node's parameter) clamps from the next tick on
    c.integral_limit = 0.002
    c.step(100.01, q, np.zeros(6))
    np.testing.assert_allclose(c.integral, 0.002)
    with pytest.raises(ValueError, match="integral_limit"):
        c.integral_limit = -1.0
    assert c.integral_limit == 0.002


def test_saturation_flags_at_the_limit_exactly(robot):
    """saturated is |tau_raw| > tau_max: a raw torque exactly at the limit passes as it is."""
    model, data = build_model(robot)
    d = (Q0 + 2e-3, np.full(6, 0.1), np.full(6, 0.5))

    def one_step(tau_max):
        c = Controller(model, data, gains_from_natural_frequency(OMEGA, robot.n), tau_max, integral_limit=0.005)
        c.reset(Q0)
        return c.step(0.0, Q0, np.zeros(6), d)

    raw = one_step(np.full(6, 1e9)).tau  # nothing saturates: the raw torque
    at = one_step(np.abs(raw))
    assert not at.saturated.any() and at.tau.tobytes() == raw.tobytes()
    below = one_step(np.abs(raw) * (1 - 1e-12))
    assert below.saturated.all() and np.array_equal(np.abs(below.tau), np.abs(raw) * (1 - 1e-12))
    assert np.array_equal(np.sign(below.tau), np.sign(raw))


# ------------------------------------------------------------ bad input

def test_non_finite_state_raises_and_changes_nothing(robot):
    c = controller(robot)
    c.reset(Q0)
    c.hold(Q0 + 1e-3)
    for k in range(3):
        tau, _, _, _ = c.step(k * DT, Q0, np.zeros(6))
    integ, last, t_last = c.integral.copy(), c.last_command.copy(), c.last_time
    for q, qd, t in ((np.where(np.arange(6) == 2, np.nan, Q0), np.zeros(6), 3 * DT),
                     (Q0, np.full(6, np.inf), 3 * DT), (Q0, np.zeros(6), np.nan)):
        with pytest.raises(NonFiniteStateError, match="non-finite joint state"):
            c.step(t, q, qd)
        np.testing.assert_array_equal(c.integral, integ)
        np.testing.assert_array_equal(c.last_command, last)
        assert c.last_time == t_last
    np.testing.assert_array_equal(last, tau)
    with pytest.raises(NonFiniteStateError, match="non-finite desired"):
        c.step(3 * DT, Q0, np.zeros(6), (np.full(6, np.nan), np.zeros(6), np.zeros(6)))


# ---------------------------------------------------------------- stats

def test_tracking_stats_batch_equals_ticks():
    rng = np.random.default_rng(1)
    e, tau = rng.normal(size=(50, 6)), rng.normal(size=(50, 6)) * 10
    sat = np.abs(tau) > 12
    one, batch = TrackingStats(6), TrackingStats(6)
    for k in range(50):
        one.add(e[k], tau[k], sat[k])
    batch.add(e[:20], tau[:20], sat[:20])
    batch.add(e[20:], tau[20:], sat[20:])
    for s in (one, batch):
        assert s.samples == 50
        np.testing.assert_allclose(s.max_abs_error, np.abs(e).max(0))
        np.testing.assert_allclose(s.rms_error, np.sqrt((e**2).mean(0)))
        np.testing.assert_allclose(s.peak_effort, np.abs(tau).max(0))
        np.testing.assert_array_equal(s.saturation_count, sat.sum(0))
    one.reset()
    assert one.samples == 0 and not one.rms_error.any()
