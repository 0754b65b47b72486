"""The planner's resource budget and sample rules: the sample cap (refused with the cap in the
message, before any work), bounded memory of the largest allowed request (measured in a child
process), the sample-count rule, huge sample periods, and messages with plain, true numbers."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from minjerk_planner import kinematics as kin
from minjerk_planner.planning import (BREAK_MERGE, KINDS, MAX_SAMPLES, SAMPLE_EPS, SECTION5_INTERVALS, SECTION5_KINDS,
                                      MotionRequest, PlanningError, plan, sample_count, sample_times)
from puma_description import load_table

N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
P0, P1 = (0.0, 0.4, 0.2), (0.4, 0.4, -0.2)
MEMORY_GOAL_MB = 500


@pytest.fixture(scope="module")
def table():
    return load_table()


@pytest.fixture(scope="module")
def q0(table):
    return kin.ikine(kin.pose_from_pnoa(P0, N, O, A), table, "right up flip")[0]


def request(q0, kind, duration=1.8, dt=0.01, **kw):
    return MotionRequest(start_joints=q0, kind=kind, sample_period=dt, goal_pose=(P1, N, O, A),
                         duration=duration, **kw)


@pytest.mark.parametrize("kind", KINDS)
def test_over_the_cap_is_refused_with_the_cap(table, q0, kind):
    dt = 1.8 / MAX_SAMPLES  # MAX_SAMPLES + 1 samples
    with pytest.raises(PlanningError, match=rf"{MAX_SAMPLES + 1} samples; the cap is {MAX_SAMPLES} samples"):
        plan(request(q0, kind, dt=dt), table)
    with pytest.raises(PlanningError, match=rf"1\.8e\+12 samples; the cap is {MAX_SAMPLES}"):
        plan(request(q0, kind, dt=1e-12), table)
    # T = T_min (not known before the path is solved) is refused the same way.
    with pytest.raises(PlanningError, match=f"the cap is {MAX_SAMPLES} samples"):
        plan(request(q0, kind, duration=0.0, dt=1e-9), table)


def test_at_the_cap_is_planned(table, q0):
    # minmax_jerk adds its two switch times to the samples: they count.
    p = plan(request(q0, "minmax_jerk", dt=1.8 / (MAX_SAMPLES - 3)), table)
    assert p.time.size == MAX_SAMPLES
    with pytest.raises(PlanningError, match=f"{MAX_SAMPLES + 1} samples"):
        plan(request(q0, "minmax_jerk", dt=1.8 / (MAX_SAMPLES - 2)), table)


MEMORY_CHILD = r"""
import json, resource, sys
from minjerk_planner import kinematics as kin
from minjerk_planner.planning import MAX_SAMPLES, MotionRequest, plan
from puma_description import load_table

def peak_rss_kB():
    # VmHWM: this process image's peak RSS (ru_maxrss would carry the parent's peak across fork + exec).
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss

kind = sys.argv[1]
table = load_table()
N, O, A = (0, 0, -1), (-1, 0, 0), (0, 1, 0)
q0 = kin.ikine(kin.pose_from_pnoa((0.0, 0.4, 0.2), N, O, A), table, "right up flip")[0]
req = MotionRequest(start_joints=q0, kind=kind, sample_period=1.8 / (MAX_SAMPLES - 3),
                    goal_pose=((0.4, 0.4, -0.2), N, O, A), duration=1.8)
base = peak_rss_kB()
p = plan(req, table)
print(json.dumps({"samples": int(p.time.size), "base_kB": base,
                  "peak_kB": peak_rss_kB()}))
"""


@pytest.mark.parametrize("kind", ["minmax_jerk", "cartesian_triangular"])
def test_largest_allowed_request_stays_within_memory(kind):
    r = subprocess.run([sys.executable, "-c", MEMORY_CHILD, kind], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["samples"] >= MAX_SAMPLES - 2
    print(f"{kind}: {d['samples']} samples, peak RSS {d['peak_kB'] / 1024:.0f} MB "
          f"(after imports {d['base_kB'] / 1024:.0f} MB)")
    assert d["peak_kB"] / 1024 <= MEMORY_GOAL_MB


@pytest.mark.parametrize("T,dt", [(1.8, 0.001), (1.8, 0.01), (1.8, 0.007), (1.3533388, 0.01), (0.5, 0.3),
                                  (2.0, 1.0), (1e-3, 1.0)])
def test_sample_count_rule(T, dt):
    t = sample_times(T, dt)
    n = max(math.ceil(T / dt - SAMPLE_EPS), 1) + 1
    assert t.size == n == sample_count(T, dt)
    assert t[0] == 0.0 and t[-1] == T
    np.testing.assert_allclose(np.diff(t)[:-1], dt, rtol=1e-12)
    last = t[-1] - t[-2]
    assert SAMPLE_EPS * dt * (1 - 1e-9) <= last <= dt * (1 + SAMPLE_EPS) * (1 + 1e-9) or t.size == 2
    # Durations that differ by rounding give the same count (the old rule gave one more sample,
    # 1e-12 s after the previous one).
    for T2 in (T * (1 + 1e-12), T * (1 - 1e-12), T + 1e-9 * dt):
        assert sample_times(T2, dt).size == n


@pytest.mark.parametrize("kind", KINDS)
def test_same_duration_same_count(table, q0, kind):
    plans = [plan(request(q0, kind, duration=T, dt=0.001), table)
             for T in (1.8, 1.8 * (1 + 1e-12), 1.8 + 1e-13, 1.8 - 1e-13)]
    counts = {p.time.size for p in plans}
    if kind in SECTION5_KINDS:
        # The solver's N - 1 inner knots are samples too: those not within BREAK_MERGE dt of a
        # 1 ms sample are inserted (the others move that sample onto them).
        knots = plans[0].trajectory.law.source.knots[1:-1]
        assert knots.size == SECTION5_INTERVALS - 1
        off = np.abs(knots * 1000 - np.round(knots * 1000)) > BREAK_MERGE
        assert np.diff(plans[0].time)[:-1].min() >= BREAK_MERGE * 0.001 * (1 - 1e-9)
        assert counts == {1801 + int(off.sum())}
    else:
        assert counts == {1801}  # minmax_jerk: T/4 and 3T/4 fall on samples (moved onto them)


def test_switch_times_are_knots_without_near_duplicates(table, q0):
    for dt in (0.001, 0.007, 0.0045, 0.45 / 450.0004):
        p = plan(request(q0, "minmax_jerk", dt=dt), table)
        T = p.duration
        for b in (T / 4, 3 * T / 4):
            assert np.min(np.abs(p.time - b)) == 0.0
        assert np.diff(p.time)[:-1].min() >= BREAK_MERGE * dt * (1 - 1e-9)
        assert p.time.size == sample_count(T, dt) + sum(
            np.min(np.abs(sample_times(T, dt)[1:-1] - b)) > BREAK_MERGE * dt for b in (T / 4, 3 * T / 4))


@pytest.mark.parametrize("kind", KINDS)
def test_huge_sample_period_keeps_both_ends(table, q0, kind):
    p = plan(request(q0, kind, dt=1e300), table)
    assert p.time[0] == 0.0 and p.time[-1] == p.duration
    np.testing.assert_allclose(p.q[0], q0, atol=1e-12)
    np.testing.assert_allclose(kin.fkine(p.q[-1], table)[:3, 3], P1, atol=1e-9)
    if kind == "minmax_jerk":
        assert p.time.tolist() == [0.0, 0.45, 1.35, 1.8]
    elif kind in SECTION5_KINDS:  # the ends and the solver's knots
        assert p.time.size == SECTION5_INTERVALS + 1
    else:
        assert p.time.size == 2


def test_messages_show_plain_and_true_numbers(table, q0):
    with pytest.raises(PlanningError) as e:
        plan(MotionRequest(start_joints=q0, kind="min_energy", sample_period=0.01,
                           goal_joints=[np.nan, 0, 0, np.inf, 0, 0]), table)
    assert "element(s) [1, 4]" in str(e.value) and "np." not in str(e.value)
    q = np.zeros(6)
    q[0] = table.q_min[0] - 1e-6
    with pytest.raises(PlanningError) as e:
        plan(MotionRequest(start_joints=q, kind="min_energy", sample_period=0.01, goal_joints=np.zeros(6)), table)
    msg = str(e.value)
    lo = np.rad2deg(table.q_min[0])
    value = float(msg.split("joint 1 = ")[1].split(" deg")[0])
    assert value < lo, msg  # the printed number is itself outside the printed limit
    assert f"[{lo:.0f}, {np.rad2deg(table.q_max[0]):.0f}]" in msg and "np." not in msg
    print(msg)
    for bad in (MotionRequest(start_joints=q0, kind="warp", sample_period=0.01, goal_joints=q0),
                request(q0, "cartesian_triangular", dt=1.8 / MAX_SAMPLES)):
        with pytest.raises(PlanningError) as e:
            plan(bad, table)
        assert "np." not in str(e.value)
