"""FrictionLaw (the fixed-parameter fast path) gives friction_torque's bits."""
import numpy as np
import pytest

from puma_description import friction_torque, load_table
from puma_description.friction import FrictionLaw


@pytest.mark.parametrize("epsilon", [0.0, 0.01, 0.02])
@pytest.mark.parametrize("switches", ["both", "viscous", "coulomb"])
def test_friction_law_is_friction_torque_bit_for_bit(epsilon, switches):
    t = load_table()
    zero = np.zeros(6)
    viscous = t.viscous if switches != "coulomb" else zero
    cp, cn = (t.coulomb_pos, t.coulomb_neg) if switches != "viscous" else (zero, zero)
    law = FrictionLaw(viscous, cp, cn, epsilon)
    rng = np.random.default_rng(7)
    special = np.array([[0.0, -0.0, 1e-300, -1e-300, 5e-324, -5e-324],
                        [-0.0, 0.0, -5e-324, 5e-324, -1e-300, 1e-300],
                        [1e3, -1e3, epsilon, -epsilon, 0.5 * epsilon, 1e-9],
                        [-0.0] * 6, [0.0] * 6])
    qds = np.vstack([special, rng.normal(scale=0.05, size=(500, 6)), rng.normal(scale=3.0, size=(500, 6))])
    for qd in qds:
        want = friction_torque(qd, viscous, cp, cn, epsilon)
        got = law(qd)
        assert got.tobytes() == want.tobytes(), (qd, got, want)


def test_friction_law_opposes_motion_with_the_tables_levels():
    t = load_table()
    law = FrictionLaw(t.viscous, t.coulomb_pos, t.coulomb_neg, 0.02)
    assert np.all(law(np.full(6, 1.0)) > 0) and np.all(law(np.full(6, -1.0)) < 0)
    big = 1e3 * 0.02  # tanh = 1: viscous + the level of the motion's sign
    np.testing.assert_allclose(law(np.full(6, big)), t.viscous * big + t.coulomb_pos, rtol=1e-12)
    np.testing.assert_allclose(law(np.full(6, -big)), -t.viscous * big - t.coulomb_neg, rtol=1e-12)


def test_friction_law_refuses_bad_parameters():
    with pytest.raises(ValueError, match="one value per joint"):
        FrictionLaw([1.0, 2.0], [1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="epsilon"):
        FrictionLaw([1.0], [1.0], [1.0], -0.1)
    with pytest.raises(ValueError, match="magnitudes"):
        FrictionLaw([1.0], [1.0], [-1.0])
