"""``puma_sim_intake``: the simulator's front door, in a process of its own.

It serves ``/puma_sim/reset`` (minjerk_interfaces/srv/Reset, ``float64[] positions``) with its
public name and type, so that clients are unchanged, and relays it to the simulator over
``/puma_sim/_reset`` (minjerk_interfaces/srv/BoundedReset, ``float64[<=64] positions``): a
request of more than 64 positions is refused here with the reason, and the lockstep loop's
process only ever takes a bounded one. Why a process: rclpy converts a request in one call
that holds the interpreter (10^7 positions: ~0.24 s, +240 MB), so whatever process takes a huge
request stands still meanwhile; here that is this one. ``puma_sim`` starts this process itself
(parameter ``front_door_process``) and it dies with it; the simulator still checks every
reset (count, finite, within the limits) and answers with its own message.
"""
from __future__ import annotations

import os
import sys

from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from minjerk_common import names
from minjerk_common.memory import payloads_freed_once_taken, release_freed
from minjerk_common.params import Param, ParameterSet
from minjerk_common.spin import run
from minjerk_interfaces.srv import BoundedReset, Reset

NODE_NAME = names.SIM_INTAKE_NODE
#: float64[<=64] in BoundedReset.srv: no arm of the suite has more joints
MAX_POSITIONS = 64
#: positions above which a request gives its freed memory back at once
TRIM_VALUES = 100_000

SCHEMA = (
    Param("reset_timeout", 10.0, "Wall time the simulator may take to answer a relayed reset before the "
          "reset is answered with the reason (the simulator is gone or stuck).", unit="s", range=(0.0, 3600.0),
          exclusive_min=True, read_only=True),
)


def too_many(count: int) -> str | None:
    """The refusal of a reset carrying ``count`` positions, or None when it may be relayed."""
    if count <= MAX_POSITIONS:
        return None
    return (f"reset refused: {count} positions; give one per joint of the arm, in the simulator's joint order "
            f"(no arm has more than {MAX_POSITIONS})")


class SimIntakeNode(Node):
    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self.params = ParameterSet(self, SCHEMA)
        # reentrant: while one reset waits for the simulator's answer, others are taken
        self.group = ReentrantCallbackGroup()
        self.reset_cli = self.create_client(BoundedReset, names.SIM_BOUNDED_RESET, callback_group=self.group)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._ready = self.create_timer(0.05, self._serve_when_ready, clock=self._steady)
        self.get_logger().info(f"front door of {names.SIM_NODE}: serves {names.SIM_RESET} once "
                               f"{names.SIM_BOUNDED_RESET} answers")

    def _serve_when_ready(self) -> None:
        # The public service appears only once the simulator can take resets.
        if not self.reset_cli.service_is_ready():
            return
        self.destroy_timer(self._ready)
        self.create_service(Reset, names.SIM_RESET, self._on_reset, callback_group=self.group)
        self.get_logger().info(f"serving {names.SIM_RESET}")

    async def _on_reset(self, request, response):
        count = len(request.positions)
        why = too_many(count)
        if why is not None:
            request.positions = []  # nothing of it is needed any more
            if count > TRIM_VALUES:
                release_freed(collect=True)
            self.get_logger().warning(why, throttle_duration_sec=2.0)
            response.success, response.message = False, why
            return response
        fut = self.reset_cli.call_async(BoundedReset.Request(positions=request.positions))
        timeout = self.params.reset_timeout
        timer = self.create_timer(timeout, fut.cancel, clock=self._steady, callback_group=self.group)
        try:
            answer = await fut
        finally:
            self.destroy_timer(timer)
        if answer is None:
            self.reset_cli.remove_pending_request(fut)
            response.success = False
            response.message = f"reset failed: {names.SIM_NODE} did not answer within {timeout:g} s (is it running?)"
            return response
        response.success, response.message = answer.success, answer.message
        return response


def main(args=None) -> None:
    os.nice(10)  # bulk work (a huge request takes a core for a while), off the loop's CPU
    payloads_freed_once_taken()  # a huge request leaves no payload behind
    # the SingleThreadedExecutor: the reset callback is a coroutine (it awaits the simulator)
    sys.exit(run(SimIntakeNode, NODE_NAME, args, executor="single"))


if __name__ == "__main__":
    main()
