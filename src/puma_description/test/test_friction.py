"""FrictionLaw (the fixed-parameter fast path) gives friction_torque's bits."""
import numpy as np
import pytest

from puma_description import friction_torque, load_table
from puma_description.friction import FrictionLaw


@pytest.mark.parametrize("epsilon", [0.0, 0.01, 0.02])
def test_friction_law_is_friction_torque_bit_for_bit(epsilon):
    t = load_table()
    law = FrictionLaw(t.viscous, t.coulomb_pos, t.coulomb_neg, epsilon)
    rng = np.random.default_rng(7)
    special = np.array([[0.0, -0.0, 1e-300, -1e-300, 5e-324, -5e-324],
                        [1e3, -1e3, epsilon, -epsilon, 0.5 * epsilon, 1e-9]])
    qds = np.vstack([special, rng.normal(scale=0.05, size=(500, 6)), rng.normal(scale=3.0, size=(500, 6))])
    for qd in qds:
        want = friction_torque(qd, t.viscous, t.coulomb_pos, t.coulomb_neg, epsilon)
        got = law(qd)
        assert got.tobytes() == want.tobytes(), (qd, got, want)
    # it opposes motion and is asymmetric as the table says
    assert np.all(law(np.full(6, 1.0)) > 0) and np.all(law(np.full(6, -1.0)) < 0)


def test_friction_law_refuses_bad_parameters():
    with pytest.raises(ValueError, match="one value per joint"):
        FrictionLaw([1.0, 2.0], [1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="epsilon"):
        FrictionLaw([1.0], [1.0], [1.0], -0.1)
