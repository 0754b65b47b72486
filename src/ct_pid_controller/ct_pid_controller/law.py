"""Computed-torque PID law, saturation with anti-windup, and tracking statistics.

The law (the paper's on-line test controller: computed torque with PID)::

    e  = q_d - q,   ed = qd_d - qd,   z = integral of e dt
    a  = qdd_d + Kv ed + Kp e + Ki z
    tau = M(q) a + h(q, qd)  [+ f(qd_d)]    (one Pinocchio ``rnea(q, qd, a)``)

``f`` is the optional friction compensation (joint-side viscous + Coulomb,
:func:`ct_pid_controller.model.friction_torque`) evaluated at the *desired*
velocity ``qd_d`` with a smoothed sign: a feedforward. Evaluated at the measured
velocity, the steep smoothed Coulomb sign would act as negative damping near rest
(slope Tc/epsilon, far above M Kv) and limit-cycle whenever the plant's friction
differs from the model; the I term takes care of the static friction at rest.

With a perfect model every joint's error obeys ``e''' + Kv e'' + Kp e' + Ki e = 0``,
characteristic polynomial ``s^3 + Kv s^2 + Kp s + Ki``.

Default gains (:func:`gains_from_natural_frequency`): all three closed-loop poles at
``s = -omega`` (real, non-oscillatory error decay at rate omega),
``(s + omega)^3 = s^3 + 3 omega s^2 + 3 omega^2 s + omega^3``, hence
``Kv = 3 omega``, ``Kp = 3 omega^2``, ``Ki = omega^3`` (units 1/s, 1/s^2, 1/s^3:
the gains act on acceleration, M(q) turns them into torque).

Saturation: ``tau`` is clipped to ``+-tau_max`` per joint. Anti-windup by
conditional integration (clamping): the integrator of joint i takes this tick's
``e_i dt`` unless joint i is saturated and ``e_i`` has the sign of the unclipped
``tau_i`` (integrating would push it further into saturation); it is also clamped
to ``+-integral_limit`` (rad s). Integration uses the stamp difference of
successive ticks, capped at ``max_dt`` (a long gap is not integrated).

Non-finite input (q, qd or the desired state) raises :class:`NonFiniteStateError`
and leaves the controller unchanged; ``Controller.last_command`` keeps the last
good command for the caller to hold.
"""
from __future__ import annotations

import math
import operator
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from puma_description.friction import FrictionLaw

from .sampling import DesiredState


class NonFiniteStateError(ValueError):
    """A non-finite joint state or desired state reached the controller."""


class Gains(NamedTuple):
    """Per-joint gains acting on acceleration: Kp (1/s^2), Kv (1/s), Ki (1/s^3)."""

    kp: np.ndarray
    kv: np.ndarray
    ki: np.ndarray


def gains_from_natural_frequency(omega, n: int) -> Gains:
    """Triple closed-loop pole at ``-omega`` (rad/s): Kv = 3w, Kp = 3w^2, Ki = w^3, for ``n``
    joints.

    ``omega`` is a scalar (every joint) or one value per joint.
    """
    w = np.asarray(omega, dtype=float)
    if w.ndim > 1 or w.size not in (1, n):
        raise ValueError(f"natural frequency must be one value or one per joint ({n}), got {omega}")
    w = np.broadcast_to(w.reshape(-1), (n,)).copy()
    if np.any(~np.isfinite(w)) or np.any(w <= 0):
        raise ValueError(f"natural frequency must be finite and > 0 rad/s, got {omega}")
    return Gains(kp=3.0 * w**2, kv=3.0 * w, ki=w**3)


def make_gains(omega, n: int, kp=None, kv=None, ki=None) -> Gains:
    """Gains for ``n`` joints from ``omega`` with optional per-joint overrides.

    Each override is ``None``/empty (keep the gains from ``omega``), one value (all
    joints) or ``n`` values; a negative value keeps that joint's gain from ``omega``.
    """
    g = gains_from_natural_frequency(omega, n)
    out = []
    for name, default, over in (("kp", g.kp, kp), ("kv", g.kv, kv), ("ki", g.ki, ki)):
        if over is None or len(over) == 0:
            out.append(default)
            continue
        arr = np.asarray(over, dtype=float).reshape(-1)
        if arr.shape == (1,):
            arr = np.full(n, arr[0])
        if arr.shape != (n,) or np.any(~np.isfinite(arr)):
            raise ValueError(f"{name} override must be one value (all joints) or one per joint ({n}), "
                             f"finite, got {list(over)}")
        out.append(np.where(arr < 0.0, default, arr))
    return Gains(*out)


def closed_loop_poles(gains: Gains) -> np.ndarray:
    """Roots of ``s^3 + Kv s^2 + Kp s + Ki`` per joint, shape (n, 3) (perfect model)."""
    return np.array([np.roots([1.0, kv, kp, ki]) for kp, kv, ki in zip(*gains)])


class StepResult(NamedTuple):
    """One tick's output: commanded torque (after saturation), saturated flags, e, ed."""

    tau: np.ndarray
    saturated: np.ndarray
    e: np.ndarray
    ed: np.ndarray


class Friction(NamedTuple):
    """Joint-side friction model used for compensation."""

    viscous: np.ndarray
    coulomb_pos: np.ndarray
    coulomb_neg: np.ndarray
    velocity_epsilon: float = 0.01

    @classmethod
    def from_robot(cls, robot, velocity_epsilon: float = 0.01) -> "Friction":
        """The robot's joint-side friction (``viscous``, ``coulomb_pos``, ``coulomb_neg``)."""
        return cls(np.asarray(robot.viscous, float), np.asarray(robot.coulomb_pos, float),
                   np.asarray(robot.coulomb_neg, float), float(velocity_epsilon))

    #: the same from anything with those attributes (a PumaTable has them)
    from_table = from_robot


class Controller:
    """Computed-torque PID over a Pinocchio ``model``/``data``.

    ``step(t, q, qd, desired)`` computes one command; ``desired=None`` tracks the
    hold target set by :meth:`reset` / :meth:`hold` (position, zero velocity and
    acceleration: gravity and Coriolis compensation plus the PID terms).
    ``anti_windup=False`` integrates naively (clamped at ``integral_limit`` only), for
    comparison.
    """

    def __init__(self, model, data, gains: Gains, tau_max, integral_limit: float = 0.01,
                 friction: Friction | None = None, max_dt: float = 0.01, anti_windup: bool = True):
        self.model = model
        self.data = data
        self.n = model.nv
        self.gains = Gains(*(np.asarray(g, dtype=float).reshape(self.n) for g in gains))
        self.tau_max = np.asarray(tau_max, dtype=float).reshape(self.n)
        self._neg_tau_max = -self.tau_max
        self._tau_max_list = self.tau_max.tolist()
        if np.any(self.tau_max <= 0):
            raise ValueError("tau_max must be positive")
        self.integral_limit = integral_limit
        self.friction = friction
        self._friction_key = self._friction_of = self._friction_ff = None  # last feedforward, see step
        self._friction_law = None
        self.max_dt = float(max_dt)
        self.anti_windup = bool(anti_windup)
        self._zero = np.zeros(self.n)
        self.integral = np.zeros(self.n)
        self.hold_target = None
        self.last_time = None
        self.last_command = np.zeros(self.n)
        self.last_desired = None

    @property
    def integral_limit(self) -> float:
        """|integral of e| clamp per joint (rad s); settable at run time (the node's parameter)."""
        return self._integral_limit

    @integral_limit.setter
    def integral_limit(self, value: float) -> None:
        if not value >= 0:
            raise ValueError(f"integral_limit must be >= 0 rad s, got {value}")
        self._integral_limit = float(value)
        # the clamp's bounds as arrays: an array operand costs numpy less than a scalar one
        self._z_max = np.full(self.n, self._integral_limit)
        self._z_min = -self._z_max
        self._z_max_list = self._z_max.tolist()

    def reset(self, q) -> None:
        """Zero the integrator and the clock; hold ``q``."""
        self.integral = np.zeros(self.n)
        self.last_time = None
        self.last_command = np.zeros(self.n)
        self.last_desired = None
        self.hold(q)

    def hold(self, q=None) -> None:
        """Hold position ``q`` (default: the last desired position) from the next
        ``step(..., desired=None)``; the integrator is kept."""
        if q is None:
            if self.last_desired is None:
                raise ValueError("hold() without a position needs a previous step")
            q = self.last_desired.q
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.shape != (self.n,) or not np.all(np.isfinite(q)):
            raise NonFiniteStateError(f"hold position must be {self.n} finite values, got {q}")
        self.hold_target = DesiredState(q.copy(), self._zero.copy(), self._zero.copy())

    def step(self, t: float, q, qd, desired: DesiredState | None = None) -> StepResult:
        """One control tick at time ``t`` (s) for the measured ``q``, ``qd``."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        if q.shape != (self.n,) or qd.shape != (self.n,):
            raise ValueError(f"q and qd must have shape ({self.n},), got {q.shape}, {qd.shape}")
        # A sum is non-finite iff a term is (or it overflows, which no joint state does);
        # builtin sum over tolist() is much cheaper than ndarray.sum on a few values.
        if not math.isfinite(sum(q.tolist()) + sum(qd.tolist()) + float(t)):
            raise NonFiniteStateError(
                f"non-finite joint state (t={t}, q={q.tolist()}, qd={qd.tolist()}); holding the "
                "last good command")
        if desired is None:
            if self.hold_target is None:
                self.hold(q)
            desired = self.hold_target
        qdes, vdes, ades = desired
        qdes = np.asarray(qdes, dtype=float)
        vdes = np.asarray(vdes, dtype=float)
        ades = np.asarray(ades, dtype=float)
        if not math.isfinite(sum(qdes.tolist()) + sum(vdes.tolist()) + sum(ades.tolist())):
            raise NonFiniteStateError("non-finite desired state; holding the last good command")
        dt = 0.0 if self.last_time is None else min(max(t - self.last_time, 0.0), self.max_dt)
        g = self.gains
        e = qdes - q
        ed = vdes - qd
        z = self.integral + e * dt
        if not all(map(operator.le, map(abs, z.tolist()), self._z_max_list)):  # else the clamp is the identity
            z = np.minimum(np.maximum(z, self._z_min), self._z_max)
        a = ades + g.kv * ed + g.kp * e + g.ki * z
        tau_raw = pin.rnea(self.model, self.data, q, qd, a)
        if self.friction is not None:
            f = self.friction
            # the feedforward depends on qd_d only: while holding (qd_d = 0 tick after tick) it is
            # the same; the key is qd_d's bytes, so even the sign of a zero is respected
            key = vdes.tobytes()
            if f is not self._friction_of:
                self._friction_law = FrictionLaw(f.viscous, f.coulomb_pos, f.coulomb_neg, f.velocity_epsilon)
                self._friction_key, self._friction_of = None, f
            if key != self._friction_key:
                self._friction_ff = self._friction_law(vdes)
                self._friction_key = key
            tau_raw = tau_raw + self._friction_ff
        raw = tau_raw.tolist()
        if not math.isfinite(sum(raw)):
            raise NonFiniteStateError("the law produced a non-finite torque; holding the last good command")
        if all(map(operator.le, map(abs, raw), self._tau_max_list)):
            # the usual tick saturates nothing: the clip would be the identity (builtins over the
            # list cost less than numpy's three calls on a few values)
            tau, saturated = tau_raw, np.zeros(self.n, dtype=bool)
        else:
            tau = np.minimum(np.maximum(tau_raw, self._neg_tau_max), self.tau_max)
            saturated = tau != tau_raw  # = |tau_raw| > tau_max for finite values
            if self.anti_windup:
                # Conditional integration: no integration that pushes deeper into saturation.
                freeze = saturated & ((e > 0.0) == (tau_raw > 0.0))
                z = np.where(freeze, self.integral, z)
        self.integral = z  # (anti_windup=False: naive integration, only for comparison)
        self.last_time = t
        self.last_command = tau
        if not (type(desired) is DesiredState and qdes is desired.q and vdes is desired.qd and ades is desired.qdd):
            desired = DesiredState(qdes, vdes, ades)  # (a DesiredState of arrays is kept as it is)
        self.last_desired = desired
        return StepResult(tau, saturated, e, ed)


class TrackingStats:
    """Per-joint max |e|, RMS e, peak |tau|, saturation counts and sample count.

    ``add`` takes one tick (arrays (n,)) or a batch (arrays (m, n)).
    """

    def __init__(self, n: int):
        self.n = n
        self.reset()

    def reset(self) -> None:
        self.samples = 0
        self._max_abs_error = np.zeros(self.n)
        self._sum_sq_error = np.zeros(self.n)
        self._peak_effort = np.zeros(self.n)
        self._saturation_count = np.zeros(self.n, dtype=np.int64)

    def add(self, e, tau, saturated, abs_e=None) -> None:
        """One tick or a batch; ``abs_e``: ``|e|`` of a tick when the caller has it already."""
        e = np.asarray(e, dtype=float)
        if e.ndim == 1:  # one tick
            self.samples += 1
            np.maximum(self._max_abs_error, np.abs(e) if abs_e is None else abs_e, out=self._max_abs_error)
            self._sum_sq_error += e * e
            np.maximum(self._peak_effort, np.abs(tau), out=self._peak_effort)
            sat = np.asarray(saturated, dtype=bool)
            if any(sat.tolist()):  # most ticks saturate nothing: skip the int += bool add
                self._saturation_count += sat
            return
        e = np.atleast_2d(np.asarray(e, dtype=float))
        tau = np.atleast_2d(np.asarray(tau, dtype=float))
        sat = np.atleast_2d(np.asarray(saturated, dtype=bool))
        self.samples += e.shape[0]
        np.maximum(self._max_abs_error, np.abs(e).max(axis=0), out=self._max_abs_error)
        self._sum_sq_error += np.einsum("ij,ij->j", e, e)
        np.maximum(self._peak_effort, np.abs(tau).max(axis=0), out=self._peak_effort)
        self._saturation_count += sat.sum(axis=0)

    @property
    def max_abs_error(self) -> np.ndarray:
        return self._max_abs_error.copy()

    @property
    def rms_error(self) -> np.ndarray:
        if self.samples == 0:
            return np.zeros(self.n)
        return np.sqrt(self._sum_sq_error / self.samples)

    @property
    def peak_effort(self) -> np.ndarray:
        return self._peak_effort.copy()

    @property
    def saturation_count(self) -> np.ndarray:
        return self._saturation_count.copy()
