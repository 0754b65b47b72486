"""The joint-side friction law of the suite (plant, controller and planner's torque model).

``tau_f = viscous qd + coulomb(qd)``, Coulomb magnitude ``coulomb_pos`` for qd > 0 and
``coulomb_neg`` for qd < 0 (the table's joint-side values), zero at qd = 0. With
``epsilon > 0`` the sign is smoothed as ``tanh(qd / epsilon)``: the plant needs it to
stay integrable at 1 kHz, a compensator to not chatter at rest.

:func:`friction_torque` is the law; :class:`FrictionLaw` is the same law with its
parameters fixed, for the 1 kHz callers (the plant's step, the controller's
feedforward): it gives the same bits and costs fewer numpy calls per evaluation.
"""
from __future__ import annotations

import numpy as np


def friction_torque(qd, viscous, coulomb_pos, coulomb_neg, epsilon: float = 0.0) -> np.ndarray:
    """Friction torque opposing motion; broadcasts over leading axes of ``qd``."""
    qd = np.asarray(qd, dtype=float)
    s = np.tanh(qd / epsilon) if epsilon > 0.0 else np.sign(qd)
    return viscous * qd + np.where(s > 0.0, coulomb_pos, coulomb_neg) * s


class FrictionLaw:
    """``friction_torque(qd, viscous, coulomb_pos, coulomb_neg, epsilon)`` for one ``qd`` of
    ``n`` joints per call, bit for bit (test_friction.py).

    On 6 values numpy's per-call cost is the whole cost, and in the 1 kHz loop the
    selecting calls (``np.where``, ``copyto(where=)``) cost several times a plain ufunc.
    So epsilon is held as an array (an array operand is cheaper than a Python scalar one;
    IEEE division gives the same bits), and the level is picked by splitting the smoothed
    sign into its positive and negative parts, ``max(-0, s) Cp + min(-0, s) Cn``: the part
    that does not apply is a negative zero, the additive identity, so the sum is ``Cp s``
    or ``Cn s`` bit for bit. This needs levels >= 0 (they are magnitudes) and uses that
    numpy's maximum/minimum return their second operand for equal zeros (a zero ``s``
    keeps its sign).
    """

    def __init__(self, viscous, coulomb_pos, coulomb_neg, epsilon: float = 0.0):
        self.viscous, self.coulomb_pos, self.coulomb_neg = (np.array(x, dtype=float).reshape(-1)
                                                            for x in (viscous, coulomb_pos, coulomb_neg))
        n = self.viscous.size
        if not (self.coulomb_pos.size == self.coulomb_neg.size == n):
            raise ValueError(f"viscous, coulomb_pos and coulomb_neg need one value per joint, got sizes "
                             f"{n}, {self.coulomb_pos.size}, {self.coulomb_neg.size}")
        if not (np.all(self.coulomb_pos >= 0.0) and np.all(self.coulomb_neg >= 0.0)):
            raise ValueError(f"Coulomb levels are magnitudes (>= 0), got {self.coulomb_pos.tolist()} and "
                             f"{self.coulomb_neg.tolist()}")
        self.epsilon = float(epsilon)
        if not self.epsilon >= 0.0:
            raise ValueError(f"epsilon must be >= 0 rad/s, got {epsilon!r}")
        self.n = n
        self._epsilon = np.full(n, self.epsilon)
        self._neg_zero = np.full(n, -0.0)

    def __call__(self, qd: np.ndarray) -> np.ndarray:
        """Friction torque at ``qd`` (an (n,) float array)."""
        s = np.tanh(qd / self._epsilon) if self.epsilon > 0.0 else np.sign(qd)
        z = self._neg_zero
        return self.viscous * qd + (np.maximum(z, s) * self.coulomb_pos + np.minimum(z, s) * self.coulomb_neg)
