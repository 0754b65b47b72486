"""``./minjerk reproduce --in-process`` against the ROS graph run: the same numbers.

Both runs go through the same cores; the graph run's nodes are processes talking over
DDS, the in-process run calls the cores in lockstep. Each motion starts a fixed sim time
after its reset in both, so every statistic must agree to 1e-9 relative (the only
difference left is the absolute sim time, which moves the law's float dt by an ulp).
"""
import json
import math
import pathlib
import subprocess

import pytest
from conftest import ROOT

#: not statistics: identifiers, wall times, where the parameters came from
SKIP = {"goal_id", "wall_time_s", "parameters", "recording", "figures", "settings", "timing"}


def reproduce(out: pathlib.Path, *args, timeout=600):
    r = subprocess.run([str(ROOT / "minjerk"), "reproduce", "--out", str(out), *args],
                       capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return json.loads((out / "results.json").read_text())


def flatten(x, key=""):
    if isinstance(x, dict):
        for k, v in x.items():
            if k not in SKIP:
                yield from flatten(v, f"{key}.{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            yield from flatten(v, f"{key}[{i}]")
    else:
        yield key, x


def assert_same_statistics(graph: dict, inproc: dict, rtol=1e-9):
    assert list(graph["kinds"]) == list(inproc["kinds"])
    a, b = dict(flatten(graph["kinds"])), dict(flatten(inproc["kinds"]))
    assert a.keys() == b.keys()
    numbers = 0
    for k, x in a.items():
        y = b[k]
        if isinstance(x, (int, float)) and not isinstance(x, bool) and x is not None and y is not None:
            numbers += 1
            assert math.isclose(x, y, rel_tol=rtol, abs_tol=0.0), (k, x, y)
        else:
            assert x == y, (k, x, y)
    assert numbers > 20 * len(graph["kinds"])
    assert graph["held"] == inproc["held"]


def test_one_short_motion_in_process_equals_the_graph_run(ros_domain, tmp_path):
    args = ("--kinds", "minmax_jerk", "--duration", "1.2", "--hold", "0.2")
    graph = reproduce(tmp_path / "graph", *args)
    inproc = reproduce(tmp_path / "inproc", *args, "--in-process")
    assert inproc["settings"]["engine"] == "in-process" and graph["settings"]["engine"] == "ros graph"
    assert inproc["kinds"]["minmax_jerk"]["summary"]["outcome"] == "succeeded"
    assert_same_statistics(graph, inproc)
    assert not (tmp_path / "inproc" / "recording.mcap").exists()


@pytest.mark.slow
def test_full_default_run_in_process_equals_the_graph_run(ros_domain, tmp_path):
    graph = reproduce(tmp_path / "graph")
    inproc = reproduce(tmp_path / "inproc", "--in-process")
    assert_same_statistics(graph, inproc)
    t = inproc["timing"]
    assert t["simulated_s"] > 4 * 1.8 and t["ticks"] == pytest.approx(t["simulated_s"] * 1000, abs=10)
