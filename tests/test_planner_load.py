"""Eight clients at once on the planner's service: every request answered, once.

Each client is its own node on its own executor thread, proves its response path with
the idempotent probe (minjerk_bringup.actions.await_service), then sends its plans one
at a time, each waited for once and never resent (issue 9 §7 lost 8-9 of 4000).
bench/bench_service.py runs the full 8 x 500 with separate processes and timings.
"""
import threading

import pytest
from conftest import CONFIG
from test_planner_node import GOAL_P, PAPER

CLIENTS, PLANS = 8, 25


@pytest.fixture
def start_joints():
    from minjerk_planner import kinematics
    from puma_description import load_table

    T = kinematics.pose_from_pnoa([0.0, 0.4, 0.2], PAPER["n"], PAPER["o"], PAPER["a"])
    return kinematics.ikine(T, load_table(), configuration="right up flip")[0]


def test_eight_concurrent_clients_lose_no_response(launch, rclpy_node, start_joints):
    import rclpy

    from minjerk_bringup import actions
    from minjerk_interfaces.srv import PlanMotion

    planner = launch("minjerk_planner", "minjerk_planner", params_file=CONFIG / "planner.yaml")
    req = PlanMotion.Request(goal_p=GOAL_P, goal_n=PAPER["n"], goal_o=PAPER["o"], goal_a=PAPER["a"],
                             kind="min_energy", duration=1.8, sample_period=0.01,
                             configuration="right up flip", start_joints=start_joints.tolist())
    report = {}
    go = threading.Event()

    def client(i):
        node = rclpy.create_node(f"load_client_{i}", context=rclpy_node.context)
        ex = rclpy.executors.SingleThreadedExecutor(context=rclpy_node.context)
        ex.add_node(node)
        spin = lambda t: ex.spin_once(timeout_sec=t)  # noqa: E731
        cli = actions.service_client(node, PlanMotion, "/minjerk_planner/plan_motion")
        answered, lost, wrong = 0, 0, 0
        try:
            actions.await_service(spin, cli, 60, probe=actions.plan_probe())
            go.wait(60)
            for _ in range(PLANS):
                try:
                    r = actions.call_once(spin, cli, req, 30)
                except actions.NoAnswer:
                    lost += 1
                    continue
                answered += 1
                wrong += not (r.success and len(r.trajectory.points) == 181)
        finally:
            report[i] = (answered, lost, wrong)
            ex.shutdown(timeout_sec=0)
            node.destroy_node()

    threads = [threading.Thread(target=client, args=(i,)) for i in range(CLIENTS)]
    for t in threads:
        t.start()
    go.set()
    for t in threads:
        t.join(600)
    assert len(report) == CLIENTS
    assert sum(a for a, _, _ in report.values()) == CLIENTS * PLANS, report
    assert all(lost == 0 and wrong == 0 for _, lost, wrong in report.values()), report
    assert planner.alive()
