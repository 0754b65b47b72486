"""Boundary conditions, continuity and closed-form peaks of the two profiles."""
import numpy as np
import pytest

from minjerk_planner import profiles, timing
from minjerk_planner.profiles import MIN_ENERGY, MINMAX_JERK

KINDS = [MINMAX_JERK, MIN_ENERGY]
S = np.array([1.3, -0.7, 0.0, 2.5, -3.1, 0.01])
T = 1.8


@pytest.mark.parametrize("kind", KINDS)
def test_boundary_conditions_exact(kind):
    r = profiles.evaluate(kind, S, T, np.array([0.0, T]))
    np.testing.assert_allclose(r.q[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(r.q[1], S, atol=1e-12)
    for d in (r.qd, r.qdd):
        np.testing.assert_allclose(d, 0.0, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("frac", [0.25, 0.75])
def test_continuity_at_switches(kind, frac):
    eps = 1e-9
    t = np.array([frac * T - eps, frac * T + eps])
    r = profiles.evaluate(kind, S, T, t)
    for d in (r.q, r.qd, r.qdd):
        np.testing.assert_allclose(d[0], d[1], atol=1e-7)


def test_bang_bang_jerk_signs():
    # +a on [0, T/4), -a on [T/4, 3T/4), +a on [3T/4, T]  (ERRATA: the OCR's phase II sign is wrong)
    r = profiles.minmax_jerk(np.array([1.0]), T, np.array([0.1, 0.5, 1.0, 1.5, 1.7]) * 1.0)
    a = 32 / T**3
    np.testing.assert_allclose(r.qddd[:, 0], [a, -a, -a, a, a])


@pytest.mark.parametrize("kind", KINDS)
def test_peaks_match_sampled(kind):
    t = np.linspace(0.0, T, 200001)
    r = profiles.evaluate(kind, S, T, t)
    p = profiles.peaks(kind, S, T)
    np.testing.assert_allclose(np.abs(r.qd).max(0), p.velocity, rtol=1e-8, atol=1e-15)
    np.testing.assert_allclose(np.abs(r.qdd).max(0), p.acceleration, rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(np.abs(r.qddd).max(0), p.jerk, rtol=1e-9, atol=1e-15)
    dt = t[1] - t[0]
    energy = np.sum((r.qddd[1:] ** 2 + r.qddd[:-1] ** 2) / 2, axis=0) * dt
    np.testing.assert_allclose(energy, p.jerk_energy, rtol=1e-3, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_derivatives_are_consistent(kind):
    # Each returned derivative is the time derivative of the one before.
    t = np.linspace(0.0, T, 40001)
    r = profiles.evaluate(kind, S, T, t)
    for lo, hi in ((r.q, r.qd), (r.qd, r.qdd), (r.qdd, r.qddd)):
        num = np.gradient(lo, t, axis=0)
        mask = np.ones(len(t), bool)
        for frac in (0.25, 0.75):  # bang-bang jerk jumps there
            mask &= np.abs(t - frac * T) > 3 * (t[1] - t[0])
        mask[[0, -1]] = False
        np.testing.assert_allclose(num[mask], hi[mask], atol=2e-3 * np.abs(hi).max() + 1e-12)


def test_vectorised_over_motions():
    rng = np.random.default_rng(1)
    Sm = rng.uniform(-2, 2, size=(50, 6))
    Tm = rng.uniform(0.5, 3.0, size=50)
    t = np.linspace(0, 3, 31)
    r = profiles.minmax_jerk(Sm, Tm, t)
    assert r.q.shape == (50, 31, 6)
    one = profiles.minmax_jerk(Sm[7], Tm[7], t)
    np.testing.assert_array_equal(r.q[7], one.q)


@pytest.mark.parametrize("kind", KINDS)
def test_t_min_meets_binding_limit(kind):
    vmax = np.array([8.0, 10, 10, 5, 5, 5])
    amax = np.array([10.0, 12, 12, 8, 8, 8])
    Tm = timing.t_min(kind, S, vmax, amax)
    p = profiles.peaks(kind, S, Tm)
    assert np.all(p.velocity <= vmax * (1 + 1e-12))
    assert np.all(p.acceleration <= amax * (1 + 1e-12))
    binding = np.argmax(timing.t_min_per_joint(kind, S, vmax, amax))
    ratio = max(p.velocity[binding] / vmax[binding], p.acceleration[binding] / amax[binding])
    assert ratio == pytest.approx(1.0, rel=1e-12)


def test_time_ratios_from_errata():
    # velocity-limited: 2/1.875; acceleration-limited: sqrt(8 / 5.7735)
    S1 = np.array([1.0])
    tv = [timing.t_min(k, S1, [1.0], [1e9]) for k in KINDS]
    ta = [timing.t_min(k, S1, [1e9], [1.0]) for k in KINDS]
    assert tv[0] / tv[1] == pytest.approx(2 / 1.875)
    assert ta[0] / ta[1] == pytest.approx(np.sqrt(8 / (10 / np.sqrt(3))))


def test_resolve_duration():
    assert timing.resolve_duration(0.0, 1.2) == 1.2
    assert timing.resolve_duration(1.5, 1.2) == 1.5
    with pytest.raises(timing.DurationTooShort, match="T_min = 1.2"):
        timing.resolve_duration(1.0, 1.2)
    with pytest.raises(ValueError):
        timing.resolve_duration(float("nan"), 1.2)


def test_t_min_with_jerk_limits_meets_the_binding_limit_exactly():
    rng = np.random.default_rng(7)
    v, a, j = np.full(6, 5.0), np.full(6, 8.0), np.full(6, 160.0)
    for kind in (MINMAX_JERK, MIN_ENERGY):
        cv, ca, cj, _ = profiles.PEAK_COEFFICIENTS[kind]
        S = np.abs(rng.uniform(-2, 2, (200, 6)) * rng.choice([1e-3, 1e-1, 1.0], (200, 1)))
        T = timing.t_min_per_joint(kind, S, v, a, j)
        ratio = np.maximum.reduce([cv * S / T / v, ca * S / T**2 / a, cj * S / T**3 / j])
        np.testing.assert_allclose(ratio, 1.0, rtol=1e-12)  # one limit met with equality
        # small moves are jerk-limited: the paper's two terms alone exceed j_max
        T2 = timing.t_min_per_joint(kind, S, v, a)
        assert (cj * S / T2**3 > j * (1 + 1e-9)).any()
