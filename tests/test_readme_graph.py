"""The README's node tables are what the graph shows (issue 20, items 3 and 8).

The tables under "Nodes, topics, services, actions" are parsed (any Markdown table whose
first column is ``node``; a node's rows in several tables add up) and compared, both ways,
with a running ``./minjerk bringup`` (separate processes and ``--single-process``) through
the calls ``ros2 node list`` / ``node info`` / ``param list`` make: the node names, the
publishers, subscriptions, services and service clients of each node
(``get_*_names_and_types_by_node``), its action servers and clients
(``rclpy.action.get_action_*_names_and_types_by_node``) and its parameters
(ListParameters). Everything in the tables exists on the node that names it, with the type
named; everything a node has beyond what every rclpy node has is in the tables; no node is
on the graph that the tables do not name (hidden ones included), and none twice.

How a cell reads (the README says it too): backticked names that start with ``/`` or ``~/``
(``~/x`` = ``/<node>/x``) outside parentheses are the entries; ``action`` right before a name
marks an action; a type in parentheses right after a name (``(PlanMotion)``,
``(std_srvs/Trigger)``, ``(JointState: ...)``, ``(Clock; ...)``) is the type the graph must
show; in a ``parameters`` column every backticked identifier is a parameter. Rows that other
work adds (new nodes, topics) join the comparison by being written in the same form.
"""
from __future__ import annotations

import collections
import os
import re
import signal
import subprocess
import threading
import time

import pytest

from conftest import ROOT, spin_until

README = ROOT / "README.md"
MINJERK = str(ROOT / "minjerk")

KINDS = ("subscribes", "publishes", "services", "action_servers", "service_clients", "action_clients",
         "parameters")
#: header keyword -> what the column holds
COLUMNS = (("subscri", "subscribes"), ("publish", "publishes"), ("serve", "serves"), ("call", "calls"),
           ("client", "calls"), ("param", "parameters"))

# What every rclpy node has: not in the tables, and not required there (allowed if listed).
DEFAULT_TOPICS = {"/rosout", "/parameter_events"}
DEFAULT_SERVICES = ("describe_parameters", "get_parameter_types", "get_parameters", "list_parameters",
                    "set_parameters", "set_parameters_atomically", "get_type_description")
DEFAULT_PARAMETERS = {"use_sim_time", "start_type_description_service"}


class TableError(ValueError):
    pass


# ------------------------------------------------------------------ the README's tables
def markdown_tables(text: str):
    """(header cells, [row cells, ...]) of every Markdown table in ``text``."""
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if (lines[i].lstrip().startswith("|") and i + 1 < len(lines)
                and re.fullmatch(r"\s*\|?(\s*:?-+:?\s*\|)+\s*:?-*:?\s*\|?\s*", lines[i + 1])):
            header = split_row(lines[i])
            rows = []
            i += 2
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(split_row(lines[i]))
                i += 1
            yield header, rows
        else:
            i += 1


def split_row(line: str) -> list[str]:
    """A table row's cells: split on ``|`` outside backticks (and not escaped)."""
    cells, cur, in_code, prev = [], "", False, ""
    for ch in line.strip():
        if ch == "`":
            in_code = not in_code
        if ch == "|" and not in_code and prev != "\\":
            cells.append(cur)
            cur = ""
        else:
            cur += ch
        prev = ch
    cells.append(cur)
    if line.strip().startswith("|"):
        cells = cells[1:]
    if line.strip().endswith("|"):
        cells = cells[:-1]
    return [c.strip() for c in cells]


_TYPE = re.compile(r"\s*([A-Za-z_]\w*(?:/\w+)*)\s*(?:[:;,)]|$)")


def cell_entries(cell: str):
    """(name, is_action, type or None) for each backticked name outside parentheses."""
    out, depth, i, since = [], 0, 0, ""
    while i < len(cell):
        ch = cell[i]
        if ch == "`":
            j = cell.find("`", i + 1)
            if j < 0:
                raise TableError(f"unbalanced backtick in cell {cell!r}")
            token = cell[i + 1:j]
            i = j + 1
            if depth:
                continue
            is_action = bool(re.search(r"\baction\s*$", since))
            since = ""
            rest = cell[i:]
            ty = None
            m = re.match(r"\s*\(", rest)
            if m:
                inner = rest[m.end():]
                t = _TYPE.match(inner)
                if t and (t.group(1)[0].isupper() or "/" in t.group(1)):
                    ty = t.group(1)
            out.append((token, is_action, ty))
            continue
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth = max(0, depth - 1)
        elif depth == 0:
            since += ch
        i += 1
    return out


def _resolve(name: str, node: str) -> str:
    return node + name[1:] if name.startswith("~/") else name


def node_tables(text: str) -> dict:
    """node fully qualified name -> kind -> {name: type or None}, from every table whose
    first column is ``node``."""
    nodes: dict = {}
    found = False
    for header, rows in markdown_tables(text):
        if not header or header[0].strip().lower() != "node":
            continue
        found = True
        columns = []
        for h in header:
            h = h.lower()
            columns.append(next((what for key, what in COLUMNS if key in h), None))
        for row in rows:
            if len(row) != len(header):
                raise TableError(f"row {row!r} has {len(row)} cells, its table's header {len(header)}: {header!r}")
            names = [t for t, _, _ in cell_entries(row[0])]
            if len(names) != 1:
                raise TableError(f"the node cell {row[0]!r} must be one backticked node name")
            node = "/" + names[0].lstrip("/")
            entry = nodes.setdefault(node, {k: {} for k in KINDS})
            for what, cell in zip(columns[1:], row[1:]):
                if what is None:
                    continue
                for name, is_action, ty in cell_entries(cell):
                    if what == "parameters":
                        if re.fullmatch(r"[A-Za-z_][\w.]*", name):
                            entry["parameters"][name] = None
                        continue
                    if not name.startswith(("/", "~/")):
                        continue  # a comment's code (`header.frame_id`), not a graph name
                    if what in ("subscribes", "publishes"):
                        if is_action:
                            raise TableError(f"{node}: {what} cannot hold an action ({name})")
                        kind = what
                    elif what == "serves":
                        kind = "action_servers" if is_action else "services"
                    else:
                        kind = "action_clients" if is_action else "service_clients"
                    entry[kind][_resolve(name, node)] = ty
    if not found:
        raise TableError("no table whose first column is `node`")
    return nodes


def type_matches(documented: str | None, shown: list[str]) -> bool:
    """``PlanMotion`` matches minjerk_interfaces/srv/PlanMotion; ``std_srvs/Trigger`` also
    needs the package."""
    if documented is None:
        return True
    want = documented.split("/")
    for t in shown:
        parts = t.split("/")
        if parts[-1] == want[-1] and (len(want) == 1 or parts[0] == want[0]):
            return True
    return False


# ------------------------------------------------------------------ the parser, without a graph
SAMPLE = """
| node | subscribes | publishes | serves | calls |
|---|---|---|---|---|
| `a` | `/x` (JointState: see `/not_me`), `~/y` (reliable) | — | action `~/go` (Go), `~/ask` (std_srvs/Trigger) | action `/b/go`, `/b/ask` |
| `b` | — | `/x` (Clock; on sim time) | `~/ask` | — |

| node | parameters | file |
|---|---|---|
| `a` | `p1`, `p2.q` | `config/a.yaml` |
"""


def test_the_parser_reads_every_kind_of_cell():
    t = node_tables(SAMPLE)
    assert set(t) == {"/a", "/b"}
    a, b = t["/a"], t["/b"]
    assert a["subscribes"] == {"/x": "JointState", "/a/y": None}  # `/not_me` is inside a comment
    assert a["action_servers"] == {"/a/go": "Go"} and a["services"] == {"/a/ask": "std_srvs/Trigger"}
    assert a["action_clients"] == {"/b/go": None} and a["service_clients"] == {"/b/ask": None}
    assert a["parameters"] == {"p1": None, "p2.q": None}
    assert b["publishes"] == {"/x": "Clock"} and b["services"] == {"/b/ask": None}
    assert not b["parameters"]


def test_the_parser_refuses_what_it_cannot_read():
    with pytest.raises(TableError, match="cells"):
        node_tables("| node | publishes |\n|---|---|\n| `a` | `/x` | `/y` |\n")
    with pytest.raises(TableError, match="node cell"):
        node_tables("| node | publishes |\n|---|---|\n| a | `/x` |\n")
    with pytest.raises(TableError, match="no table"):
        node_tables("| package | node |\n|---|---|\n| `a` | `a` |\n")


def test_type_matching():
    assert type_matches("PlanMotion", ["minjerk_interfaces/srv/PlanMotion"])
    assert type_matches("std_srvs/Trigger", ["std_srvs/srv/Trigger"])
    assert not type_matches("std_srvs/Trigger", ["example/srv/Trigger"])
    assert not type_matches("Reset", ["std_srvs/srv/Trigger"])
    assert type_matches(None, ["anything/msg/At_all"])


def test_the_readme_names_every_field_of_joint_tolerance():
    """Item 8: the action section lists JointTolerance's fields, `acceleration` included."""
    from minjerk_interfaces.msg import JointTolerance

    text = README.read_text()
    m = re.search(r"\(JointTolerance:(.*?)\), `goal_time_tolerance`", text, re.S)
    assert m, "the action section's goal bullet no longer describes JointTolerance"
    described = set(re.findall(r"`(\w+)`", m.group(1)))
    fields = set(JointTolerance.get_fields_and_field_types())
    assert fields <= described, f"JointTolerance fields the README does not describe: {sorted(fields - described)}"


def test_the_readme_tables_name_the_suite_s_nodes():
    t = node_tables(README.read_text())
    assert {"/minjerk_planner", "/puma_sim", "/ct_pid_controller"} <= set(t)
    assert "/minjerk_planner/plan_motion" in t["/minjerk_planner"]["services"]
    assert "/ct_pid_controller/execute_trajectory" in t["/minjerk_planner"]["action_clients"]


# ------------------------------------------------------------------ the graph
def graph_snapshot(node, own: str) -> dict:
    """What ``ros2 node list`` / ``node info`` / ``param list`` would show, per node, less what
    every rclpy node has: fqn -> kind -> {name: [types]}; ``"_names"``: every node's fqn, with
    repeats (hidden ones included)."""
    from rcl_interfaces.srv import ListParameters
    from rclpy.action import get_action_client_names_and_types_by_node, get_action_server_names_and_types_by_node

    listed = [("/" + name) if ns == "/" else f"{ns}/{name}" for name, ns in node.get_node_names_and_namespaces()]
    listed = [n for n in listed if n != own]
    snap: dict = {"_names": listed}
    for fqn in sorted(set(listed)):
        ns, name = fqn.rsplit("/", 1)
        ns = ns or "/"
        entry = {}

        def by_node(f):
            return {t: list(ty) for t, ty in f(name, ns) if "/_action/" not in t}

        entry["publishes"] = by_node(node.get_publisher_names_and_types_by_node)
        entry["subscribes"] = by_node(node.get_subscriber_names_and_types_by_node)
        entry["services"] = by_node(node.get_service_names_and_types_by_node)
        entry["service_clients"] = by_node(node.get_client_names_and_types_by_node)
        entry["action_servers"] = {t: list(ty) for t, ty in get_action_server_names_and_types_by_node(node, name, ns)}
        entry["action_clients"] = {t: list(ty) for t, ty in get_action_client_names_and_types_by_node(node, name, ns)}
        entry["parameters"] = {}
        if f"{fqn}/list_parameters" in entry["services"]:
            cli = node.create_client(ListParameters, f"{fqn}/list_parameters")
            if spin_until(node, cli.service_is_ready, 10):
                fut = cli.call_async(ListParameters.Request())
                if spin_until(node, fut.done, 10) and fut.result() is not None:
                    entry["parameters"] = {p: [] for p in fut.result().result.names}
            node.destroy_client(cli)
        snap[fqn] = entry
    return snap


def is_default(fqn: str, kind: str, name: str, entry: dict) -> bool:
    if kind in ("publishes", "subscribes") and name in DEFAULT_TOPICS:
        return True
    if kind == "subscribes" and name == "/clock" and "use_sim_time" in entry["parameters"]:
        return True  # rclpy's time source; only subscribed under use_sim_time
    if kind == "services" and name in {f"{fqn}/{s}" for s in DEFAULT_SERVICES}:
        return True
    return kind == "parameters" and (name in DEFAULT_PARAMETERS or name.startswith("qos_overrides."))


def differences(documented: dict, snap: dict) -> list[str]:
    """Every way the README and the graph disagree, one line each (empty: they agree)."""
    out = []
    names = snap["_names"]
    for fqn, n in collections.Counter(names).items():
        if n > 1:
            out.append(f"{n} nodes are named {fqn}")
    for fqn in sorted(set(documented) - set(names)):
        out.append(f"{fqn}: in the README, not on the graph")
    for fqn in sorted(set(names) - set(documented)):
        out.append(f"{fqn}: on the graph, not in the README")
    for fqn in sorted(set(documented) & set(names)):
        want, have = documented[fqn], snap[fqn]
        for kind in KINDS:
            for name, ty in sorted(want[kind].items()):
                if name not in have[kind]:
                    out.append(f"{fqn} {kind}: {name} is in the README, not on the node")
                elif kind != "parameters" and not type_matches(ty, have[kind][name]):
                    out.append(f"{fqn} {kind}: {name} is {have[kind][name]} on the node, {ty} in the README")
            for name in sorted(set(have[kind]) - set(want[kind])):
                if not is_default(fqn, kind, name, have):
                    out.append(f"{fqn} {kind}: {name} {have[kind][name] or ''} is on the node, not in the README")
    return out


class _Bringup:
    """``./minjerk bringup ARGS`` with its output drained (a full pipe would stall it)."""

    def __init__(self, args, env):
        self.popen = subprocess.Popen([MINJERK, "bringup", *args], stdout=subprocess.PIPE,
                                      stderr=subprocess.STDOUT, text=True, start_new_session=True, env=env)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.popen.stdout:
            self.lines.append(line)

    def output(self) -> str:
        return "".join(self.lines)

    def stop(self, timeout=30.0) -> int | None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(10)
                return None
        return self.popen.returncode


def single_process(documented: dict) -> dict:
    """The graph of ``--single-process`` as the README's table says it differs: no
    ``puma_sim_intake`` (its row says so), ``puma_sim`` serving ``/puma_sim/reset`` itself."""
    import copy

    d = copy.deepcopy(documented)
    intake = d.pop("/puma_sim_intake")
    d["/puma_sim"]["services"].update(intake["services"])
    return d


@pytest.mark.parametrize("args", [("--plant", "ideal"), ("--single-process", "--plant", "ideal")],
                         ids=["processes", "single-process"])
def test_the_readme_tables_are_the_graph(ros_domain, args):
    import numpy as np
    import rclpy
    from rclpy.context import Context

    from minjerk_common import names as N
    from minjerk_interfaces.srv import PlanMotion

    documented = node_tables(README.read_text())
    if "--single-process" in args:
        documented = single_process(documented)
    b = _Bringup(args, dict(os.environ))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    node = rclpy.create_node(f"test_readme_graph_{os.getpid()}", context=ctx)
    own = node.get_fully_qualified_name()
    try:
        # The planner's /joint_states reader exists while requests without start joints
        # come: one such request first (it must plan from the sim's state).
        cli = node.create_client(PlanMotion, N.PLAN_MOTION)
        assert spin_until(node, cli.service_is_ready, 90), f"no plan_motion:\n{b.output()}"
        diff = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            fut = cli.call_async(PlanMotion.Request(goal_joints=np.full(6, 0.1).tolist(), omit_trajectory=True))
            assert spin_until(node, fut.done, 60), "no answer from plan_motion"
            r = fut.result()
            if r.success:
                break
            assert "/joint_states" in r.message, r.message  # only the sim's first state may be awaited
        assert r.success, r.message
        # The graph settles (discovery; the bringup's start-up node leaves): compare until it agrees.
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            diff = differences(documented, graph_snapshot(node, own))
            if not diff:
                break
            spin_until(node, lambda: False, 0.5)
        assert b.popen.poll() is None, f"the bringup died:\n{b.output()}"
        assert not diff, "the README's node tables and the graph disagree:\n  " + "\n  ".join(diff)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        rc = b.stop()
    out = b.output()
    assert rc == 0, f"the bringup did not stop cleanly (exit {rc}):\n{out}"
    assert "Traceback" not in out and "FATAL" not in out, out
