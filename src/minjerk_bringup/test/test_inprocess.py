"""The in-process engine (no ROS): deterministic, independent of what ran before a reset,
and the node's decisions (refusals, relaxed checks) on the real plant and controller."""
import numpy as np
import pytest

from minjerk_bringup import inprocess as I
from minjerk_planner.planning import plan_joints
from puma_description import load_table

TABLE = load_table()
Q0 = np.array([0.0, -0.6, 0.4, 0.0, 0.5, 0.0])
QF = Q0 + np.array([0.3, 0.2, -0.2, 0.1, 0.1, 0.2])
DELAY = 300_000_000  # 0.3 s of hold after each reset
HOLD = 0.1


@pytest.fixture(scope="module")
def motion():
    p = plan_joints("min_energy", Q0, QF, 0.001, TABLE, duration=0.8)
    return p.time, p.q, p.qd, p.qdd


def stats(run):
    f = run.finished
    return np.concatenate([f.max_abs_error, f.rms_error, f.peak_effort, f.saturation_count, [f.samples]])


def test_a_run_is_independent_of_what_ran_before_its_reset(motion):
    """Two fresh engines, one of which first runs another motion and holds elsewhere: the
    motion after the reset gives the same statistics and streams (what lets the in-process
    run equal the graph run, whose start-up and history differ). Not bit for bit: the law
    integrates over dt = t - t_last in float seconds, so the absolute sim time of the reset
    moves the integral, hence the torque, by an ulp or so."""
    a = I.ClosedLoop("realistic")
    b = I.ClosedLoop("realistic")
    try:
        other = plan_joints("minmax_jerk", QF, Q0 + 0.1, 0.001, TABLE, duration=0.9)
        b.run_until(b.stepper.stamp_ns + 137 * b.stepper.dt_ns)  # a longer start-up
        b.execute(other.time, other.q, other.qd, other.qdd, "minmax_jerk", QF, DELAY, HOLD)
        ra = a.execute(*motion, "min_energy", Q0, DELAY, HOLD)
        rb = b.execute(*motion, "min_energy", Q0, DELAY, HOLD)
    finally:
        a.close()
        b.close()
    assert ra.finished.outcome == rb.finished.outcome == "succeeded"
    np.testing.assert_allclose(stats(ra), stats(rb), rtol=1e-12, atol=0)
    k = min(len(ra.error), len(rb.error))  # the hold's last tick is judged in float seconds
    np.testing.assert_allclose(ra.error[:k], rb.error[:k], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ra.effort[:k], rb.effort[:k], rtol=1e-12, atol=1e-12)
    # the goal ran from its stamp: the first judged tick is the start stamp, relative to the reset
    assert ra.start_ns - ra.reset_ns == rb.start_ns - rb.reset_ns == DELAY
    moving = ra.trajectory_time >= 0
    assert ra.trajectory_time[moving][0] == 0.0
    assert ra.finished.samples == moving.sum() >= 801


def test_the_hold_length_before_a_motion_changes_the_result(motion):
    """Why both runs must start a motion at the same offset from its reset: the encoder
    quantisation keeps the held arm drifting, so another start tick is another result."""
    loop = I.ClosedLoop("realistic")
    try:
        r1 = loop.execute(*motion, "min_energy", Q0, DELAY, HOLD)
        r2 = loop.execute(*motion, "min_energy", Q0, DELAY + 700_000_000, HOLD)
        r3 = loop.execute(*motion, "min_energy", Q0, DELAY, HOLD)
    finally:
        loop.close()
    rel = np.abs(stats(r1) - stats(r2)) / np.maximum(np.abs(stats(r1)), 1e-300)
    assert rel.max() > 1e-6
    np.testing.assert_allclose(stats(r1), stats(r3), rtol=1e-12, atol=0)


def test_refusals_and_relaxed_checks_as_the_node_decides(motion):
    t, q, qd, qdd = motion
    loop = I.ClosedLoop("realistic")
    try:
        fast = plan_joints("min_energy", Q0, QF, 0.001, TABLE)  # at T_min: passes (slack)
        ok = loop.execute(fast.time, fast.q, fast.qd, fast.qdd, "min_energy", Q0, DELAY, HOLD)
        assert ok.finished.outcome == "succeeded"
        # the same path squeezed into 60 % of T_min: the velocity check refuses it
        t2 = fast.time * 0.6
        with pytest.raises(I.MotionFailed) as e:
            loop.execute(t2, fast.q, fast.qd / 0.6, fast.qdd / 0.36, "min_energy", Q0, DELAY, HOLD)
        assert e.value.finished.outcome == "rejected" and e.value.finished.samples == 0
        assert "beyond its limit" in e.value.finished.reason
        # a trajectory that starts away from the held arm is refused by the supervisor
        with pytest.raises(I.MotionFailed) as e:
            loop.execute(t, q + 0.05, qd, qdd, "min_energy", Q0, DELAY, HOLD)
        assert "start_tolerance" in e.value.finished.reason
        # with only the position check it runs (what reproduce does for the baseline)
        r = loop.execute(t2, fast.q, fast.qd / 0.6, fast.qdd / 0.36, "min_energy", Q0, DELAY, HOLD,
                         checks=["position"])
        assert r.limit_checks == ["position"] and r.finished.samples > 0
    finally:
        loop.close()


def test_parameters_come_from_the_config_files():
    p = I.controller_parameters()
    assert p["natural_frequency"] == 40.0 and p["limit_slack"] == 0.01
    assert I.controller_parameters({"natural_frequency": 25.0})["natural_frequency"] == 25.0
    with pytest.raises(ValueError, match="unknown controller parameter"):
        I.controller_parameters({"natural_frequncy": 25.0})
    with pytest.raises(ValueError, match="limit_checks"):
        I.controller_parameters({"limit_checks": ["speed"]})
    assert I.sim_parameters("ideal")["profile"] == "ideal"
