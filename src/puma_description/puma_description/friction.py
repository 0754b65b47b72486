"""The joint-side friction law of the suite (plant, controller and planner's torque model).

``tau_f = viscous qd + coulomb(qd)``, Coulomb magnitude ``coulomb_pos`` for qd > 0 and
``coulomb_neg`` for qd < 0 (the table's joint-side values), zero at qd = 0. With
``epsilon > 0`` the sign is smoothed as ``tanh(qd / epsilon)``: the plant needs it to
stay integrable at 1 kHz, a compensator to not chatter at rest.
"""
from __future__ import annotations

import numpy as np


def friction_torque(qd, viscous, coulomb_pos, coulomb_neg, epsilon: float = 0.0) -> np.ndarray:
    """Friction torque opposing motion; broadcasts over leading axes of ``qd``."""
    qd = np.asarray(qd, dtype=float)
    s = np.tanh(qd / epsilon) if epsilon > 0.0 else np.sign(qd)
    return viscous * qd + np.where(s > 0.0, coulomb_pos, coulomb_neg) * s
