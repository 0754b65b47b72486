"""Joint vectors by name: the one place where a message's joint order is mapped to ours.

A message that names its joints (JointState, JointTrajectory) may list them in any
order, or list more joints than ours; it may never leave one of ours out, repeat a
name, or carry a different number of values than names.
"""
from __future__ import annotations

from collections import Counter
from typing import Sequence

import numpy as np

from .quoting import quote_items


class JointMismatch(ValueError):
    """The names or values of a message do not fit the joints we control."""


def order(msg_names: Sequence[str], ours: Sequence[str], *, empty_means_ours: bool = False) -> np.ndarray | None:
    """Index array ``idx`` such that ``values[idx]`` are ``ours`` in our order.

    Returns None when the message's names are exactly ours (no reordering needed).
    ``empty_means_ours``: an empty name list means our order (e.g. effort commands).
    Raises JointMismatch naming what is missing or repeated.
    """
    msg_names = list(msg_names)
    ours = list(ours)
    if msg_names == ours or (empty_means_ours and not msg_names):
        return None
    if len(set(msg_names)) != len(msg_names):
        dup = sorted(n for n, k in Counter(msg_names).items() if k > 1)  # linear: a message may carry 10^6 names
        raise JointMismatch(f"joint names repeat: {quote_items(dup)}")
    pos = {n: i for i, n in enumerate(msg_names)}
    missing = [n for n in ours if n not in pos]
    if missing:
        raise JointMismatch(f"joints {missing} are missing (got {quote_items(msg_names)}, expected {ours})")
    return np.fromiter((pos[n] for n in ours), dtype=np.intp, count=len(ours))


def pick(values, idx: np.ndarray | None, n_names: int, what: str = "values") -> np.ndarray:
    """``values`` (one per message name, last axis) in our order; checks the count."""
    v = np.asarray(values, dtype=float)
    if v.shape[-1:] != (n_names,):
        raise JointMismatch(f"{what} has {v.shape[-1] if v.ndim else 0} entries for {n_names} joint names")
    return v if idx is None else v[..., idx]


def vector_by_name(msg_names, values, ours, what: str = "values", *, empty_means_ours: bool = False) -> np.ndarray:
    """``values`` of a named message as a vector in ``ours`` order."""
    idx = order(msg_names, ours, empty_means_ours=empty_means_ours)
    n = len(ours) if (empty_means_ours and not len(msg_names)) else len(msg_names)
    return pick(values, idx, n, what)
