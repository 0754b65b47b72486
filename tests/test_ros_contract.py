"""What ``ros2`` shows of a real ``./minjerk bringup`` is true (issue 20, items 1, 2, 4, 5).

Through the rclpy calls the CLI makes: ``ros2 param dump`` / ``get`` (ListParameters, then
GetParameters), a dump written as ``ros2 param dump`` writes it and loaded back with
``--params-file``, ``ros2 topic echo --once`` of a latched topic (a late transient-local
subscriber), ``ros2 action send_goal`` with cancel, and PlanMotion with execute.
"""
import os
import re
import signal
import subprocess
import threading
import time
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from conftest import ROOT, _claim_domain, spin_until
from minjerk_common import names as N
from minjerk_common.stamps import to_ns

MINJERK = str(ROOT / "minjerk")
NODES = (("puma_sim", "puma_sim", "puma_sim.node"),
         ("ct_pid_controller", "ct_pid_controller", "ct_pid_controller.node"),
         ("minjerk_planner", "minjerk_planner", "minjerk_planner.node"))


# ------------------------------------------------------------------ what ros2 param dump does
def read_parameters(node, target: str, timeout=20.0) -> dict:
    """name -> rcl_interfaces ParameterValue of every parameter ``target`` lists, asked in one
    GetParameters call as ``ros2 param dump`` asks (rclpy answers nothing at all if one of
    the names is declared without a value)."""
    from rcl_interfaces.srv import GetParameters, ListParameters

    lc = node.create_client(ListParameters, N.parameter_service(target, "list"))
    gc = node.create_client(GetParameters, N.parameter_service(target, "get"))
    assert spin_until(node, lambda: lc.service_is_ready() and gc.service_is_ready(), timeout), target
    fut = lc.call_async(ListParameters.Request())
    assert spin_until(node, fut.done, timeout), f"{target}: ListParameters"
    listed = sorted(fut.result().result.names)
    fut = gc.call_async(GetParameters.Request(names=listed))
    assert spin_until(node, fut.done, timeout), f"{target}: GetParameters"
    values = fut.result().values
    node.destroy_client(lc)
    node.destroy_client(gc)
    assert len(values) == len(listed), f"{target}: GetParameters answered {len(values)} of {len(listed)} names"
    return dict(zip(listed, values))


def python_value(v):
    from rclpy.parameter import parameter_value_to_python

    py = parameter_value_to_python(v)
    return list(py) if isinstance(py, (list, tuple)) or hasattr(py, "tolist") else py


def dump_yaml(node_name: str, values: dict) -> str:
    """The file ``ros2 param dump <node>`` writes: the node's name (no slash) over
    ros__parameters, dotted names nested, yaml.dump in block style."""
    params: dict = {}
    for name, v in sorted(values.items()):
        *path, leaf = name.split(".")
        d = params
        for p in path:
            d = d.setdefault(p, {})
        d[leaf] = python_value(v)
    return yaml.dump({node_name: {"ros__parameters": params}}, default_flow_style=False)


# ------------------------------------------------------------------ the graph
class _Bringup:
    """``./minjerk bringup`` as a process the test_action Client can watch."""

    name = "minjerk bringup"

    def __init__(self, env):
        self.popen = subprocess.Popen([MINJERK, "bringup", "--plant", "ideal"], stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True, env=env)
        self.lines: list[str] = []
        self.running = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.popen.stdout:  # drained to the end: a full pipe would stall the bringup
            self.lines.append(line)
            if line.startswith("running"):
                self.running.set()

    def alive(self):
        return self.popen.poll() is None

    def output(self):
        return "".join(self.lines)

    def log_of(self, node: str) -> str:
        """The node's log file, from the banner's "log <path>" line after its pid line."""
        name = None
        for line in self.lines:
            w = line.split()
            if len(w) > 2 and w[1] == "pid":
                name = w[0]
            elif len(w) == 2 and w[0] == "log" and name == node:
                return open(w[1]).read()
        raise AssertionError(f"no log of {node} in:\n{self.output()}")


@pytest.fixture(scope="module")
def graph():
    """One ``./minjerk bringup --plant ideal`` for the module, on a domain of its own, with an
    action client (test_action.Client) in this process."""
    import rclpy
    from rclpy.context import Context

    from test_action import Client

    domain, lock = _claim_domain()
    b = _Bringup({**os.environ, "ROS_DOMAIN_ID": str(domain)})
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node(f"test_ros_contract_{os.getpid()}", context=ctx)
    try:
        assert b.running.wait(90), f"the bringup did not come up:\n{b.output()}"
        c = Client(node, [b], all_states=False)
        c.ready()
        yield SimpleNamespace(bringup=b, node=node, client=c)
    finally:
        if b.alive():
            b.popen.send_signal(signal.SIGINT)
            try:
                b.popen.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(b.popen.pid, signal.SIGKILL)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        lock.close()


def _plan_motion(node, timeout=60.0, **fields):
    """One PlanMotion call (never repeated: with execute it would send a second goal)."""
    from minjerk_interfaces.srv import PlanMotion

    cli = node.create_client(PlanMotion, N.PLAN_MOTION)
    assert spin_until(node, cli.service_is_ready, 30), "plan_motion never appeared"
    req = PlanMotion.Request()
    for k, v in fields.items():
        setattr(req, k, v)
    fut = cli.call_async(req)
    assert spin_until(node, fut.done, timeout), "no answer from plan_motion"
    node.destroy_client(cli)
    return fut.result()


def _set_parameter(node, target, name, value: float):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    cli = node.create_client(SetParameters, N.parameter_service(target, "set"))
    assert spin_until(node, cli.service_is_ready, 20)
    fut = cli.call_async(SetParameters.Request(parameters=[Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value))]))
    assert spin_until(node, fut.done, 20)
    node.destroy_client(cli)
    assert fut.result().results[0].successful, fut.result().results[0].reason


def _held(graph, timeout=30.0):
    """Where the controller holds the arm (its desired state at the latest tick, at rest): a
    goal starts there. A sim reset is no start: one that moves the arm less than the state
    jump threshold (e.g. back to where the last motion began) is not taken as a reset."""
    from minjerk_interfaces.srv import DesiredState

    node = graph.node
    cli = node.create_client(DesiredState, N.DESIRED_STATE)
    assert spin_until(node, cli.service_is_ready, timeout)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        fut = cli.call_async(DesiredState.Request())
        assert spin_until(node, fut.done, timeout)
        r = fut.result()
        assert r.success, r.message
        if not r.moving:
            node.destroy_client(cli)
            return np.array(r.position)
        spin_until(node, lambda: False, 0.1)
    raise AssertionError("the arm never came to rest")


def _goal(graph, dq=0.1, duration=0.4, start=None):
    """A min_energy goal from where the arm is held (or ``start``) to ``dq`` beyond."""
    from test_action import planned, trajectory_msg

    q0 = _held(graph) if start is None else start
    return graph.client.send(trajectory_msg(planned(q0, q0 + dq, duration=duration)), kind="min_energy")


# ------------------------------------------------------------------ 1: parameters
def test_every_parameter_has_its_value_and_a_dump_loads_back_the_same_node(graph, launch, rclpy_node, tmp_path):
    import importlib

    from rcl_interfaces.msg import ParameterType

    before, dumps = {}, {}
    for name, pkg, module in NODES:
        values = read_parameters(graph.node, name)
        unset = [k for k, v in values.items() if v.type == ParameterType.PARAMETER_NOT_SET]
        assert not unset, f"{name}: not set: {unset}"
        schema = {p.name for p in importlib.import_module(module).SCHEMA}
        assert schema <= set(values), f"{name} does not list {sorted(schema - set(values))}"
        before[name] = {k: (v.type, python_value(v)) for k, v in values.items()}
        dumps[name] = tmp_path / f"{name}.yaml"
        dumps[name].write_text(dump_yaml(name, values))
    # what was derived is dumped as "derived", not pinned
    ctl, sim = before["ct_pid_controller"], before["puma_sim"]
    assert ctl["kp"][1] == ctl["kv"][1] == ctl["ki"][1] == [-1.0] and ctl["path_velocity_tolerance"][1] == 0.0
    assert sim["sim_config"][1] == "" and sim["initial_positions"][1] == [0.0] * 6  # puma560 starts at 0

    # the same nodes again (in this test's own domain), each from its dump alone
    procs = {name: launch(pkg, pkg, params_file=dumps[name]) for name, pkg, _ in NODES}
    for name, _, _ in NODES:
        try:
            again = {k: (v.type, python_value(v)) for k, v in read_parameters(rclpy_node, name, timeout=60).items()}
        except AssertionError as e:
            raise AssertionError(f"{e}\n{name} from its dump:\n{procs[name].output()[-3000:]}") from None
        assert again == before[name], {k: (before[name].get(k), again.get(k)) for k in set(again) | set(before[name])
                                       if before[name].get(k) != again.get(k)}


# ------------------------------------------------------------------ 2: the latched summary
def test_a_late_subscriber_gets_the_latest_motion_summary(graph):
    from minjerk_interfaces.msg import MotionSummary
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    c = graph.client
    ids = []
    for dq in (0.1, -0.1):
        gh = _goal(graph, dq)
        r = c.result(gh).result
        assert r.error_code == r.SUCCESSFUL, r.error_string
        ids.append(bytes(gh.goal_id.uuid).hex())
    late = []
    sub = graph.node.create_subscription(MotionSummary, N.MOTION_SUMMARY, late.append, QoSProfile(
        depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    c.wait(lambda: late, 20, "the latched summary")
    spin_until(graph.node, lambda: False, 1.0)  # anything else the publisher still holds
    graph.node.destroy_subscription(sub)
    assert [m.goal_id for m in late] == [ids[-1]], ([m.goal_id for m in late], ids)


# ------------------------------------------------------------------ 4: start_stamp
def test_plan_motion_execute_answers_the_goals_first_tick(graph):
    c = graph.client
    n0 = len(c.summaries)
    r = _plan_motion(graph.node, kind="min_energy", goal_joints=(_held(graph) + 0.2).tolist(), duration=1.0,
                     execute=True, omit_trajectory=True)
    assert r.success, r.message
    start = to_ns(r.start_stamp)
    assert start > 0
    c.wait(lambda: any(s.goal_id == r.goal_id for s in c.summaries[n0:]), 60, "the motion's end")
    s = [s for s in c.summaries[n0:] if s.goal_id == r.goal_id][0]
    assert s.error_code == 0, s.error_string
    # this client takes the 1 kHz stream slower than it comes on a loaded machine (it lagged
    # 9 s behind after another module's graph): wait until it has read past the motion
    c.wait(lambda: c.errors and to_ns(c.errors[-1].header.stamp) > start + 1_000_000_000, 60,
           "the tracking stream past the motion")
    running = [e for e in c.errors if 0.05 < e.trajectory_time < 0.9 and to_ns(e.header.stamp) > start]
    assert running, f"no tracking message of the motion ({len(c.errors)} in all)"
    # the motion's t = 0, as every tracking message of it has it
    t0 = {to_ns(e.header.stamp) - int(round(e.trajectory_time * 1e9)) for e in running}
    assert t0 == {start}, (t0, start)


# ------------------------------------------------------------------ 5: results say why
def _sim_time(text):
    m = re.search(r"at (\d+\.\d+) s \(sim time\)", text)
    assert m, text
    return round(float(m.group(1)) * 1e9)


def test_a_canceled_result_says_by_whom_and_when(graph):
    c = graph.client
    gh = _goal(graph, 0.5, duration=3.0)
    c.wait(lambda: gh.feedback and gh.feedback[-1].trajectory_time > 0.5, 30, "mid-motion")
    before = c.now_ns
    cf = gh.cancel_goal_async()
    c.wait(cf.done, 10, "the cancel response")
    after = c.now_ns
    r = c.result(gh)
    res = r.result
    assert r.status == 5 and res.error_code == res.CANCELED, (r.status, res.error_code, res.error_string)
    assert res.error_string.startswith("canceled by the client at "), res.error_string
    assert before - 1_000_000 <= _sim_time(res.error_string) <= after + 1_000_000, (before, res.error_string, after)
    assert "into its 3.0000 s trajectory" in res.error_string and "at rest" in res.error_string
    assert res.summary.error_string == res.error_string


def test_a_preempted_result_names_the_goal_and_the_tick_that_took_over(graph):
    c = graph.client
    q0 = _held(graph)
    # a lead long enough for planning from a moving state on a loaded machine (lockstep runs
    # faster than real time); replan_lead changes at run time (ros2 param set)
    _set_parameter(graph.node, N.PLANNER_NODE, "replan_lead", 2.0)
    g1 = _goal(graph, 0.5, duration=12.0, start=q0)
    c.wait(lambda: g1.result_future.done() or g1.feedback and g1.feedback[-1].trajectory_time > 0.3, 30,
           "the first motion")
    assert not g1.result_future.done(), g1.result_future.result().result.error_string
    r2 = _plan_motion(graph.node, kind="min_energy", goal_joints=q0.tolist(), execute=True, omit_trajectory=True)
    assert r2.success, r2.message
    r1 = c.result(g1).result
    assert r1.error_code == r1.PREEMPTED, r1.error_string
    assert r1.error_string.startswith(f"preempted by goal {r2.goal_id} at "), r1.error_string
    assert _sim_time(r1.error_string) == to_ns(r2.start_stamp) == to_ns(r1.summary.header.stamp)
    assert "s into its 12.0000 s trajectory" in r1.error_string


def test_a_refused_goal_is_the_clients_mistake_logged_at_warn(graph):
    c = graph.client
    gh = _goal(graph, start=_held(graph) + 0.3)  # starts 0.3 rad from where the arm is held
    res = c.result(gh).result
    assert res.error_code == res.INVALID_GOAL and "away from" in res.error_string, res.error_string
    gid = bytes(gh.goal_id.uuid).hex()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        lines = [ln for ln in graph.bringup.log_of("ct_pid_controller").splitlines() if f"goal {gid} refused" in ln]
        if lines:
            break
        time.sleep(0.2)
    assert lines and all("[WARN]" in ln for ln in lines) and not any("[ERROR]" in ln for ln in lines), lines
