"""When a waiting client gives up (issue 21 item 5): the rules of actions.server_watch and
actions.feedback_watch, ROS-free (the real graph: tests/test_client_exit.py)."""
import time

import pytest

from minjerk_bringup import actions


def test_a_server_that_never_came_is_the_timeout_s_business():
    alive = actions.server_watch(lambda: False, "/x", grace=0.0)
    for _ in range(3):
        alive()  # no NoAnswer: it was never there


def test_a_server_that_left_the_graph_ends_the_wait_after_the_grace():
    ready = [True]
    alive = actions.server_watch(lambda: ready[0], "/ct_pid_controller/execute_trajectory", grace=0.2)
    alive()
    ready[0] = False
    alive()  # just gone: within the grace
    ready[0] = True
    alive()  # back: the grace starts again
    ready[0] = False
    alive()
    time.sleep(0.25)
    with pytest.raises(actions.NoAnswer, match="left the graph"):
        alive()


def test_a_running_goal_without_feedback_ends_the_wait():
    run = actions.GoalRun(goal_id="ab12")
    alive = actions.feedback_watch(run, silence=1.0)
    alive()  # not started yet (its checks may take a while): the timeout covers it
    run.started, run.last_feedback = True, time.monotonic()
    alive()
    run.last_feedback -= 2.0
    with pytest.raises(actions.NoAnswer, match="no feedback for 1 s"):
        alive()
    run.result = object()  # a result came after all: nothing to give up on
    alive()


def test_all_of_runs_every_check():
    seen = []
    actions.all_of(lambda: seen.append(1), None, lambda: seen.append(2))()
    assert seen == [1, 2]
