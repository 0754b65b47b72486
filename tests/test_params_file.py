"""The in-process engine reads ``--params-file`` YAML as the nodes do.

``minjerk_bringup.common.params_file_overrides`` is checked against what rclpy itself
hands a node started with ``--params-file`` (a subprocess that creates nodes and reads
their overrides): node-name sections with and without the leading slash, ``/**`` and
``/*`` wildcards, namespaces, sections repeated, two files in either order, and rcl's
own typing of scalars (it is not PyYAML's). Then a real ct_pid_controller started with
such a file runs with what ``inprocess.controller_parameters`` reads from it.
"""
import json
import math
import os
import subprocess
import sys
import textwrap

import pytest

from conftest import _claim_domain
from minjerk_bringup.common import params_file_overrides

#: started in a subprocess: for each case, a context of its own with the case's
#: --params-file arguments and a node of the case's name; prints what rclpy gives it
PROBE = textwrap.dedent("""
    import json, sys
    import rclpy
    from rclpy.context import Context
    out = []
    for files, fqn in json.loads(sys.argv[1]):
        ctx = Context()
        args = ["--ros-args"] + [a for f in files for a in ("--params-file", f)]
        try:
            rclpy.init(args=args, context=ctx)
        except Exception as e:
            out.append({"error": f"{type(e).__name__}: {e}"})
            continue
        ns, name = fqn.rsplit("/", 1)
        try:
            node = rclpy.create_node(name, namespace=ns or "/", context=ctx, start_parameter_services=False,
                                     enable_rosout=False)
            out.append({k: (list(v.value) if isinstance(v.value, (list, tuple)) else v.value)
                        for k, v in node._parameter_overrides.items()})
            node.destroy_node()
        except Exception as e:
            out.append({"error": f"{type(e).__name__}: {e}"})
        rclpy.shutdown(context=ctx)
    print(json.dumps(out))
""")

FILES = {
    "wild_then_node.yaml": """
        /**:
          ros__parameters: {a: 1, b: 1}
        ct:
          ros__parameters: {a: 2}
        /ct:
          ros__parameters: {a: 3, c: 3}
    """,
    "node_then_wild.yaml": """
        /ct:
          ros__parameters: {a: 3, c: 3}
        /**:
          ros__parameters: {a: 1, b: 1}
    """,
    "slash_then_bare.yaml": """
        /ct:
          ros__parameters: {a: 3}
        ct:
          ros__parameters: {a: 2}
    """,
    "repeated.yaml": """
        /ct:
          ros__parameters: {a: 1, b: 1}
        /**:
          ros__parameters: {a: 9, b: 9, w: 9}
        /ct:
          ros__parameters: {a: 2}
    """,
    "patterns.yaml": """
        /*:
          ros__parameters: {star: 1}
        /**/ct:
          ros__parameters: {deep: 1}
        /:
          ct:
            ros__parameters: {rooted: 1}
        ns:
          ct:
            ros__parameters: {in_ns: 1}
        /ns/ct:
          ros__parameters: {in_ns: 2}
    """,
    "scalars.yaml": """
        /**:
          ros__parameters:
            b_y: y
            b_on: on
            b_quoted: "yes"
            b_off: Off
            i_octal: 010
            i_hex: 0x1F
            i_neg: -42
            d_not_octal: 08
            d_exp: 1e3
            d_dot: .5
            d_inf: .inf
            d_nan: .nan
            d_ninf: -.inf
            d_big_int: 9223372036854775808
            s_underscore: 1_000
            s_overflow: 1e999
            s_quoted_num: '12'
            s_text: puma560
            s_block: |
              two words
            nested:
              deeper:
                x: 1.5
            a_bool: [true, no]
            a_int: [1, 2, 3]
            a_double: [1.0, -0.5, 2e-3]
            a_str: [position, velocity]
            a_empty: []
    """,
    "second.yaml": """
        /**:
          ros__parameters: {a: 7, late: 1}
        /ct:
          ros__parameters: {c: 7}
    """,
    "mixed.yaml": """
        /ct:
          ros__parameters: {bad: [1, 2.5]}
    """,
}

CASES = [
    (["wild_then_node.yaml"], "/ct"),
    (["wild_then_node.yaml"], "/other"),
    (["wild_then_node.yaml"], "/foo/ct"),
    (["node_then_wild.yaml"], "/ct"),
    (["slash_then_bare.yaml"], "/ct"),
    (["repeated.yaml"], "/ct"),
    (["patterns.yaml"], "/ct"),
    (["patterns.yaml"], "/other"),
    (["patterns.yaml"], "/ns/ct"),
    (["scalars.yaml"], "/ct"),
    (["wild_then_node.yaml", "second.yaml"], "/ct"),
    (["second.yaml", "wild_then_node.yaml"], "/ct"),
    (["node_then_wild.yaml", "slash_then_bare.yaml"], "/ct"),
    (["slash_then_bare.yaml", "node_then_wild.yaml"], "/ct"),
    (["mixed.yaml"], "/ct"),
]


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b
    return type(a) is type(b) and a == b if not isinstance(a, list) else (
        isinstance(b, list) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b)))


@pytest.fixture(scope="module")
def loaded(tmp_path_factory):
    """(files, fqn) -> what rclpy gave the node, from one probe subprocess."""
    d = tmp_path_factory.mktemp("params_files")
    for name, text in FILES.items():
        (d / name).write_text(textwrap.dedent(text))
    cases = [([str(d / f) for f in files], fqn) for files, fqn in CASES]
    domain, lock = _claim_domain()  # the probe's nodes are DDS participants: a domain of their own
    r = subprocess.run([sys.executable, "-c", PROBE, json.dumps(cases)], capture_output=True, text=True,
                       timeout=300, env={**os.environ, "ROS_DOMAIN_ID": str(domain)})
    lock.close()
    assert r.returncode == 0, r.stderr[-3000:]
    return d, dict(zip(range(len(CASES)), json.loads(r.stdout.strip().splitlines()[-1])))


@pytest.mark.parametrize("i", range(len(CASES)), ids=[f"{'+'.join(f)}@{n}" for f, n in CASES])
def test_the_reader_gives_what_the_node_loads(loaded, i):
    d, got = loaded
    files, fqn = CASES[i]
    node = got[i]
    try:
        ours = params_file_overrides([d / f for f in files], fqn)
    except ValueError as e:
        assert "error" in node, f"we refused ({e}), the node loaded {node}"
        return
    assert "error" not in node, f"the node refused ({node['error']}), we read {ours}"
    assert set(ours) == set(node), (sorted(ours), sorted(node))
    bad = {k: (ours[k], node[k]) for k in node if not _same(ours[k], node[k])}
    assert not bad, bad


def test_rclpys_own_reader_is_not_what_the_node_loads(loaded):
    """Why the suite has its own: rclpy's parameter_dict_from_yaml_file puts /** first
    whatever the file order, and types scalars as PyYAML does."""
    from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python

    d, got = loaded
    i = CASES.index((["node_then_wild.yaml"], "/ct"))
    theirs = parameter_dict_from_yaml_file(str(d / "node_then_wild.yaml"), use_wildcard=True,
                                           target_nodes=["/ct"])
    assert got[i]["a"] == 1 and parameter_value_to_python(theirs["a"].value) == 3
    assert params_file_overrides([d / "node_then_wild.yaml"], "/ct")["a"] == 1


def test_the_in_process_engine_runs_with_what_the_controller_node_runs_with(launch, rclpy_node, tmp_path,
                                                                           monkeypatch):
    """config/controller.yaml with a ``/**`` section after the node's own (it wins there) and
    a ``/ct_pid_controller`` one: the real node and inprocess.controller_parameters agree."""
    from conftest import CONFIG
    from minjerk_bringup.inprocess import controller_parameters
    from test_ros_contract import python_value, read_parameters

    text = (CONFIG / "controller.yaml").read_text() + textwrap.dedent("""
        /**:
          ros__parameters:
            natural_frequency: 25.0
            limit_slack: 0.02
        /ct_pid_controller:
          ros__parameters:
            integral_limit: 0.004
            kp: [100.0, -1.0, 80.0, -1.0, -1.0, -1.0]
    """)
    (tmp_path / "controller.yaml").write_text(text)
    ctl = launch("ct_pid_controller", "ct_pid_controller", params_file=tmp_path / "controller.yaml")
    try:
        node = {k: python_value(v) for k, v in read_parameters(rclpy_node, "ct_pid_controller", timeout=60).items()}
    except AssertionError as e:
        raise AssertionError(f"{e}\n{ctl.output()[-3000:]}") from None
    monkeypatch.setenv("MINJERK_CONFIG_DIR", str(tmp_path))  # puma_description.config_file looks here first
    ours = controller_parameters()
    assert node["natural_frequency"] == 25.0 and node["integral_limit"] == 0.004  # the file did what it says
    assert {k: ours[k] for k in node} == node
