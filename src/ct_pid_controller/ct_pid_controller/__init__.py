"""Computed-torque PID joint controller for a serial arm (any robot file; default the PUMA 560).

ROS-free core: :mod:`.model` (Pinocchio model), :mod:`.sampling` (desired state
from trajectory knots, trajectory checks), :mod:`.feasibility` (goal checks), :mod:`.stopping` (smooth stop), :mod:`.supervisor`
(the state machine), :mod:`.law` (the control law,
saturation, anti-windup, tracking statistics). :mod:`.node` is the ROS shell.
"""
from .law import (Controller, Friction, Gains, NonFiniteStateError, StepResult,  # noqa: F401
                  TrackingStats, closed_loop_poles, gains_from_natural_frequency, make_gains)
from .model import build_model, friction_torque  # noqa: F401
from .sampling import DesiredState, Trajectory  # noqa: F401
from .feasibility import GoalRefused, Limits, check_trajectory  # noqa: F401
from .stopping import Stop, plan_stop  # noqa: F401
