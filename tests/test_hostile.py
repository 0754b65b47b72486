"""Hostile input against the running planner: >= 1000 generated requests, each refused
with a reason, the node alive and its memory flat afterwards (issue 9).

The classes: non-finite numbers, wrong vector lengths, rotations that are not
orthonormal, unreachable poses, goals outside the joint limits, unknown kinds and
configurations, durations below T_min or not finite, sample periods that are not
positive or finite, and requests over the sample cap. The dangerous-trajectory
classes go through the real controller in test_action.py; the foreign commander
in test_sim_robust.py; the copied-id commander (the holder's id from another process, fuzzed
values, names and stamps) below, against the running sim and controller (issue 21).
"""
import math
import time

import numpy as np
import pytest
from conftest import CONFIG

from minjerk_bringup.actions import await_service, call_once, plan_probe, service_client
from test_action import arm  # noqa: F401 - the fixture of the copied-id test

N_CASES = 1100
Q_OK = [0.1, 0.6, -0.9, 0.2, 0.5, -0.3]


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


def _unit(v):
    return v / np.linalg.norm(v)


def _cases(rng):
    """(class, fields) pairs of requests that a correct planner must refuse."""
    from minjerk_planner import kinematics
    from puma_description import load_table

    table = load_table()
    bad_numbers = [math.nan, math.inf, -math.inf]
    R = kinematics.pose_from_pnoa([0.4, 0.4, -0.2], [0, 0, -1], [-1, 0, 0], [0, 1, 0])[:3, :3]

    def pose(p=(0.4, 0.4, -0.2), rot=R):
        return dict(goal_p=list(p), goal_n=list(rot[:, 0]), goal_o=list(rot[:, 1]), goal_a=list(rot[:, 2]))

    makers = {
        "non-finite start": lambda: dict(start_joints=list(np.where(np.arange(6) == rng.integers(6),
                                                                    rng.choice(bad_numbers), 0.1)), goal_joints=Q_OK),
        "non-finite goal": lambda: dict(start_joints=Q_OK, goal_joints=[rng.choice(bad_numbers)] + Q_OK[1:]),
        "non-finite pose": lambda: dict(start_joints=Q_OK, **{**pose(), "goal_p": [rng.choice(bad_numbers), 0.4, 0.0]}),
        "wrong start length": lambda: dict(start_joints=[0.1] * int(rng.choice([1, 2, 3, 4, 5, 7, 8, 12])),
                                           goal_joints=Q_OK),
        "wrong goal length": lambda: dict(start_joints=Q_OK, goal_joints=[0.1] * int(rng.choice([1, 5, 7, 20]))),
        "wrong pose length": lambda: dict(start_joints=Q_OK, **{**pose(), "goal_o": [0.0] * int(rng.choice([0, 2, 4]))}),
        "not orthonormal": lambda: dict(start_joints=Q_OK, **pose(rot=R + rng.normal(0, 1e-3, (3, 3)))),
        "unreachable": lambda: dict(start_joints=Q_OK, **pose(p=_unit(rng.normal(0, 1, 3)) * rng.uniform(1.2, 100))),
        "goal outside limits": lambda: dict(start_joints=Q_OK, goal_joints=list(
            np.where(np.arange(6) == rng.integers(6), table.q_max + rng.uniform(1e-6, 1.0), np.array(Q_OK)))),
        "start outside limits": lambda: dict(goal_joints=Q_OK, start_joints=list(
            np.where(np.arange(6) == rng.integers(6), table.q_min - rng.uniform(1e-6, 1.0), np.array(Q_OK)))),
        "unknown kind": lambda: dict(start_joints=Q_OK, goal_joints=[0.2] * 6,
                                     kind="".join(rng.choice(list("abcxyz_ 1"), int(rng.integers(1, 12))))),
        "unknown configuration": lambda: dict(start_joints=Q_OK, **pose(), kind="minmax_jerk",
                                              configuration=str(rng.choice(["up", "left left flip", "x y z", "right"]))),
        "duration below T_min": lambda: dict(start_joints=Q_OK, goal_joints=[0.8, -0.2, 0.3, 1.0, -0.5, 1.0],
                                             kind="min_energy", duration=float(rng.uniform(1e-6, 0.9))),
        "duration not finite or negative": lambda: dict(start_joints=Q_OK, goal_joints=[0.2] * 6,
                                                        duration=float(rng.choice([math.nan, math.inf, -1.0, -1e-9]))),
        "sample period bad": lambda: dict(start_joints=Q_OK, goal_joints=[0.2] * 6,
                                          sample_period=float(rng.choice([-0.01, -1e300, math.nan, math.inf, -math.inf]))),
        "over the sample cap": lambda: dict(start_joints=Q_OK, goal_joints=[0.2] * 6, duration=float(rng.uniform(10, 1e6)),
                                            sample_period=float(rng.choice([1e-9, 1e-6, 1e-5]))),
    }
    names = list(makers)
    for k in range(N_CASES):
        cls = names[k % len(names)]
        yield cls, makers[cls]()


def planner_service(launch, rclpy_node, wait: float):
    """A planner started from its params file and this test's plan_motion client, answering:
    (process, node, spin(timeout), client)."""
    from minjerk_interfaces.srv import PlanMotion

    planner = launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")
    ex = __import__("rclpy").executors.SingleThreadedExecutor(context=rclpy_node.context)
    ex.add_node(rclpy_node)
    spin = lambda t: ex.spin_once(timeout_sec=t)  # noqa: E731
    cli = service_client(rclpy_node, PlanMotion, "/minjerk_planner/plan_motion")
    await_service(spin, cli, wait, probe=plan_probe(), alive=planner.alive)
    return planner, rclpy_node, spin, cli


def test_a_thousand_hostile_requests_are_refused_with_reasons_and_the_node_stays_whole(launch, rclpy_node):
    from minjerk_interfaces.srv import PlanMotion

    planner, node, spin, cli = planner_service(launch, rclpy_node, 30)
    good = PlanMotion.Request(start_joints=Q_OK, goal_joints=[0.2] * 6, kind="min_energy", omit_trajectory=True)
    assert call_once(spin, cli, good, 10).success
    rss_before = _rss_mb(planner.popen.pid)
    rng = np.random.default_rng(2026)
    seen = {}
    for cls, fields in _cases(rng):
        req = PlanMotion.Request()
        for k, v in fields.items():
            setattr(req, k, v)
        r = call_once(spin, cli, req, 20, alive=planner.alive)
        assert not r.success, f"{cls}: {fields} was planned: {r.message}"
        assert len(r.message) > 10 and "internal error" not in r.message, (cls, fields, r.message)
        assert "np." not in r.message, r.message  # plain numbers in messages
        seen[cls] = seen.get(cls, 0) + 1
    assert sum(seen.values()) >= 1000 and len(seen) == 16
    assert planner.alive()
    time.sleep(0.5)
    rss_after = _rss_mb(planner.popen.pid)
    assert rss_after - rss_before < 50.0, (rss_before, rss_after)
    # and it still plans
    assert call_once(spin, cli, good, 10).success


def test_a_fuzzing_commander_with_the_copied_id_moves_nothing_and_is_named(arm, rclpy_node):
    """>= 1000 fuzzed /effort_command with the holder's id (random efforts up to 1000 N m, NaN/inf,
    shuffled, missing, unknown or no joint names, stamps off by seconds) from a hostile process
    while the controller holds the arm: none applied, the hostile writer named at ERROR."""
    from conftest import spin_until
    from test_hijack import HOSTILE_NODE, Watch, hostile_gid, start_hostile

    c = arm("ideal")
    w = Watch(rclpy_node)
    spin_until(rclpy_node, lambda: len(w.states) > 500, 20)
    k0 = len(w.states)
    host = start_hostile("fuzz", 1200)
    gid = []
    c.wait(lambda: gid or gid.extend(filter(None, [hostile_gid(rclpy_node)])), 30, "the hostile writer")
    host.popen.wait(60)
    assert "sent 1200" in host.output(), host.output()
    c.wait(lambda: w.sim_diag and int(w.sim_diag[-1]["copied_commands"])
           + int(w.sim_diag[-1]["rejected_commands"]) >= 1200, 10, "every fuzzed command counted")
    q = w.q_since(k0)
    moved = float(np.max(np.abs(q - q[0])))
    last = w.sim_diag[-1]
    assert moved < 1e-9, moved          # the ideal arm held by the controller does not move at all
    assert int(last["copied_commands"]) > 500 and last["hijack_holds"] == "0", last
    assert gid[0] in last["intruders"] and HOSTILE_NODE in last["intruders"], last
    assert c.sim.alive() and c.ctl.alive()
    q_now = np.array(w.states[-1].position)   # and the holder still drives the arm
    from test_action import planned, trajectory_msg
    r = c.result(c.send(trajectory_msg(planned(q_now, q_now + 0.1, duration=0.5)))).result
    assert r.error_code == r.SUCCESSFUL, r.error_string
