"""Hard limits, always: a property test over random boundary states, stops, vias and limits.

Every trajectory returned is resampled finely (uniformly, plus every knot,
so between the planner's own samples too) and must respect its v/a/j (and
position) limits within 1e-9 relative; every refused request must be refused
with a reason (``boundary.Infeasible``), and a refusal must be right: a dense
scan of durations finds no feasible one either.
"""
import numpy as np
import pytest

from minjerk_planner import boundary as b
from minjerk_planner import vias
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

RTOL = 1e-9
N_BOUNDARY = 450  # per kind
N_STOP = 100
N_VIAS = 40
N_LP = 10


def random_limits(rng, B, n=6):
    # Arm-like ratios: a_max / v_max in [1, 4] /s, j_max / a_max in [2, 10] /s.
    qspan = rng.uniform(1.5, 3.0, (B, n))
    v = rng.uniform(1, 10, (B, n))
    a = v * rng.uniform(1, 4, (B, n))
    return b.Limits(v, a, a * rng.uniform(2, 10, (B, n)), -qspan, qspan)


def one(lim, i):
    return b.Limits(*(x[i] for x in lim))


def random_states(rng, lim, B, n=6, scale=0.6):
    inside = lambda: rng.uniform(-0.7, 0.7, (B, n)) * lim.q_max  # noqa: E731
    x0 = b.State(inside(), rng.uniform(-scale, scale, (B, n)) * lim.v_max,
                 rng.uniform(-scale, scale, (B, n)) * lim.a_max)
    rest = rng.random((B, 1)) < 0.5
    x1 = b.State(inside(), np.where(rest, 0.0, rng.uniform(-0.5, 0.5, (B, n)) * lim.v_max),
                 np.where(rest, 0.0, rng.uniform(-0.5, 0.5, (B, n)) * lim.a_max))
    return x0, x1


def assert_within(tr, lim, what):
    t = np.union1d(np.linspace(0.0, tr.duration, 4001), tr.knots)
    d = tr.derivatives(t, 3)
    for k, cap in ((1, lim.v_max), (2, lim.a_max), (3, lim.j_max)):
        worst = np.max(np.abs(d[k]).max(0) / cap)
        assert worst <= 1 + RTOL, f"{what}: derivative {k} at {worst:.12g} of its limit"
    if lim.q_min is not None:
        assert np.all(d[0] >= lim.q_min - RTOL * (lim.q_max - lim.q_min)), f"{what}: below q_min"
        assert np.all(d[0] <= lim.q_max + RTOL * (lim.q_max - lim.q_min)), f"{what}: above q_max"


@pytest.mark.parametrize("kind", [MIN_ENERGY, MINMAX_JERK])
def test_boundary_state_plans_respect_their_limits_or_are_refused(kind):
    rng = np.random.default_rng(12 if kind == MIN_ENERGY else 13)
    lim = random_limits(rng, N_BOUNDARY)
    x0, x1 = random_states(rng, lim, N_BOUNDARY)
    T, ok = b.t_min_batch(kind, x0, x1, lim)
    # Exercised, not vacuous. (One quintic or bang-bang per joint, synchronised to one T, cannot
    # always connect moving states: the joints' feasible windows often do not overlap.)
    assert ok.sum() > N_BOUNDARY // 5
    good = np.flatnonzero(ok)
    s0, s1 = b.State(*(x[good] for x in x0)), b.State(*(x[good] for x in x1))
    breaks, coeffs = b._pieces(kind, s0, s1, T[good])  # what profile() returns, for the whole batch
    for i in good[:10]:  # (the same pieces as the public call)
        tr = b.profile(kind, b.State(*(x[i] for x in x0)), b.State(*(x[i] for x in x1)), T[i])
        j = np.flatnonzero(good == i)[0]
        np.testing.assert_allclose(tr.coeffs, coeffs[j], rtol=1e-12, atol=1e-12)
    # Fine resampling: uniform plus every knot, so between any planner samples too.
    t = np.concatenate([T[good, None] * np.linspace(0.0, 1.0, 2001), breaks.reshape(good.size, -1)], axis=1)
    d = b.evaluate_pieces(breaks, coeffs, t, 3)  # (4, B, m, n)
    lg = b.Limits(*(x[good, None, :] for x in lim))
    for k, cap in ((1, lg.v_max), (2, lg.a_max), (3, lg.j_max)):
        worst = np.abs(d[k]) / cap
        assert worst.max() <= 1 + RTOL, f"{kind}: derivative {k} at {worst.max():.12g} of its limit"
    span = lg.q_max - lg.q_min
    assert np.all(d[0] >= lg.q_min - RTOL * span) and np.all(d[0] <= lg.q_max + RTOL * span)
    end = b.evaluate_pieces(breaks, coeffs, T[good, None], 2)[:, :, 0]
    for k in range(3):
        np.testing.assert_allclose(end[k], s1[k], atol=1e-8 * max(1.0, np.abs(s1[k]).max()))
    bad = np.flatnonzero(~ok)[:80]
    # A refusal is right: no duration on a dense grid (0.01 to 1000 time scales) is feasible either.
    Ts = np.geomspace(1e-2, 1e3, 500)[:, None] * b._time_scale(b.State(*(x[bad] for x in x0)),
                                                              b.State(*(x[bad] for x in x1)),
                                                              b.Limits(*(x[bad] for x in lim)))
    G = Ts.shape[0]
    feas = b._margin(kind, b.State(*(np.broadcast_to(x[bad], (G,) + x[bad].shape) for x in x0)),
                     b.State(*(np.broadcast_to(x[bad], (G,) + x[bad].shape) for x in x1)), Ts,
                     b.Limits(*(x[bad] for x in lim))) <= b.LIMIT_RTOL
    assert not feas.any(), f"refused but feasible on the dense grid: cases {bad[feas.any(0)]}"
    for i in bad[:5]:  # the public call refuses too, with the reason (each refusal explains itself)
        with pytest.raises(b.Infeasible, match="joint"):
            b.plan(kind, b.State(*(x[i] for x in x0)), b.State(*(x[i] for x in x1)), one(lim, i))


def test_start_states_beyond_the_limits_are_refused():
    rng = np.random.default_rng(14)
    lim = random_limits(rng, 50)
    x0, x1 = random_states(rng, lim, 50)
    for i in range(50):
        j = rng.integers(6)
        qd = x0.qd[i].copy()
        qd[j] = 1.01 * lim.v_max[i, j] * rng.choice([-1, 1])
        with pytest.raises(b.Infeasible, match=f"start velocity of joint {j + 1}"):
            b.plan(MIN_ENERGY, b.State(x0.q[i], qd, x0.qdd[i]), b.State(*(x[i] for x in x1)), one(lim, i))


def test_stops_respect_their_limits_or_are_refused():
    rng = np.random.default_rng(15)
    lim = random_limits(rng, N_STOP)
    x0, _ = random_states(rng, lim, N_STOP, scale=0.95)
    stopped = 0
    for i in range(N_STOP):
        try:
            tr = b.stop(b.State(*(x[i] for x in x0)), one(lim, i))
        except b.Infeasible as e:
            assert "cannot stop" in str(e)
            continue
        stopped += 1
        assert_within(tr, one(lim, i), f"stop {i}")
        np.testing.assert_allclose(tr.end_state().qd, 0.0, atol=1e-12)
    assert stopped > N_STOP // 4


def test_via_plans_respect_their_limits():
    rng = np.random.default_rng(16)
    lim = random_limits(rng, N_VIAS + N_LP)
    planned = 0
    for i in range(N_VIAS + N_LP):
        li = one(lim, i)
        m = rng.integers(3, 7) if i < N_VIAS else rng.integers(3, 5)
        P = np.clip(np.cumsum(rng.uniform(-0.4, 0.4, (m, 6)), axis=0), 0.9 * li.q_min, 0.9 * li.q_max)
        start = None
        if i < N_VIAS and i % 8 == 0:
            start = b.State(P[0], rng.uniform(-0.5, 0.5, 6) * li.v_max, rng.uniform(-0.5, 0.5, 6) * li.a_max)
        try:
            if i < N_VIAS:
                plan = vias.plan_min_energy(P, li, start=start)
            else:
                plan = vias.plan_minmax_jerk(P, li, intervals=100)
        except b.Infeasible as e:  # only a spline that leaves the position limits between vias
            assert "position limits" in str(e) or "no total duration" in str(e)
            continue
        planned += 1
        tr = plan.trajectory
        assert_within(tr, li, f"vias {i}")
        d = tr.derivatives(plan.via_times, 0)[0]
        np.testing.assert_allclose(d, P[np.r_[True, np.any(np.diff(P, axis=0) != 0, axis=1)]], atol=1e-9)
    assert planned > (N_VIAS + N_LP) // 2
