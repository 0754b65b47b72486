"""The parameter schema on a real rclpy node: declared with its rules, refused with reasons."""
import math
import os

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from minjerk_common.params import Param, ParameterError, ParameterSet

SCHEMA = (
    Param("natural_frequency", 40.0, "Closed-loop pole.", unit="rad/s", range=(0.0, 500.0), exclusive_min=True),
    Param("kp", [1.0], "Kp per joint.", range=(0.0, math.inf), length=(1, 6)),
    Param("policy", "replace", "What a new goal does.", choices=("replace", "reject")),
    Param("dt", 0.001, "Step.", unit="s", range=(0.0, 1.0), exclusive_min=True, read_only=True),
    Param("names", ["a", "b"], "Joint names.", check=lambda v: None if len(set(v)) == len(v) else "names repeat"),
)


@pytest.fixture(scope="module")
def ctx():
    os.environ.setdefault("ROS_DOMAIN_ID", "91")
    rclpy.init()
    yield
    rclpy.shutdown()


def make(overrides=(), apply=None, name="params_under_test"):
    node = Node(name, parameter_overrides=list(overrides))
    return node, ParameterSet(node, SCHEMA, apply=apply)


def test_defaults_are_the_values_in_force_and_every_one_is_set(ctx):
    node, p = make()
    assert p.natural_frequency == 40.0 and p.kp == (1.0,) and p.policy == "replace" and p.names == ("a", "b")
    # what ros2 param get / dump read: every declared name has a value (none answers "not set")
    for name in p.schema:
        assert node.get_parameter(name).type_ != Parameter.Type.NOT_SET, name
    node.destroy_node()


def test_a_default_can_follow_from_the_values_before_it(ctx):
    schema = (Param("n", 3, "Joints."), Param("q0", lambda v: [0.5] * v["n"], "Start.", type="double_array"))
    node = Node("params_derived", parameter_overrides=[Parameter("n", value=2)])
    p = ParameterSet(node, schema)
    assert p.q0 == (0.5, 0.5) and node.get_parameter("q0").type_ == Parameter.Type.DOUBLE_ARRAY
    node.destroy_node()


def test_a_parameter_without_a_value_is_a_schema_error(ctx):
    for bad in (None, []):
        node = Node("params_no_value")
        with pytest.raises(TypeError, match="no default value"):
            ParameterSet(node, (Param("x", bad, "Nothing.", type="double_array"),))
        node.destroy_node()


def test_an_empty_list_in_a_params_file_is_one_clear_error(ctx):
    # rcl loads `kp: []` as a not-set value: refused at start-up, naming the default instead
    with pytest.raises(ParameterError, match=r"kp is given without a value .*default \(1.0,\)"):
        make([Parameter("kp", Parameter.Type.NOT_SET, None)], name="params_empty_list")


def test_describe_shows_ranges_choices_and_read_only(ctx):
    node, _ = make()
    d = node.describe_parameter("natural_frequency")
    assert d.floating_point_range[0].from_value == 0.0 and d.floating_point_range[0].to_value == 500.0
    assert "rad/s" in d.description and "finite" in d.additional_constraints
    assert "one of replace, reject" in node.describe_parameter("policy").additional_constraints
    assert node.describe_parameter("dt").read_only
    node.destroy_node()


@pytest.mark.parametrize("name, value, words", [
    ("natural_frequency", -5.0, "out of range"),
    ("natural_frequency", 0.0, "must be in (0, 500]"),
    ("natural_frequency", float("nan"), ""),
    ("kp", [1.0, 2.0], "needs 1 or 6 values"),
    ("kp", [1.0, -2.0, 3.0, 4.0, 5.0, 6.0], "must be in"),
    ("policy", "bogus", "one of replace, reject"),
    ("dt", 0.002, "read-only"),
    ("names", ["a", "a"], "names repeat"),
    ("natural_frequency", "fast", "type"),
])
def test_a_bad_set_is_refused_with_its_reason_and_the_old_value_stays(ctx, name, value, words):
    node, p = make()
    before = p[name]
    result = node.set_parameters([Parameter(name, value=value)])[0]
    assert not result.successful
    assert words.lower() in result.reason.lower(), result.reason
    assert p[name] == before
    if before is not None:
        got = node.get_parameter(name).value
        assert (tuple(got) if isinstance(before, tuple) else got) == before
    node.destroy_node()


def test_a_good_set_takes_effect_through_apply(ctx):
    seen = []
    node, p = make(apply=lambda changes, values: seen.append((dict(changes), values["policy"])))
    assert node.set_parameters([Parameter("natural_frequency", value=20.0)])[0].successful
    assert p.natural_frequency == 20.0 and seen == [({"natural_frequency": 20.0}, "replace")]
    assert node.set_parameters([Parameter("kp", value=[1.0] * 6)])[0].successful
    assert p.kp == (1.0,) * 6
    node.destroy_node()


def test_apply_can_refuse_and_nothing_changes(ctx):
    node, p = make(apply=lambda changes, values: "the arm is moving: change the policy between goals")
    r = node.set_parameters([Parameter("policy", value="reject")])[0]
    assert not r.successful and "between goals" in r.reason and p.policy == "replace"
    node.destroy_node()


@pytest.mark.parametrize("override, words", [
    (Parameter("natural_frequency", value=-1.0), "natural_frequency"),
    (Parameter("policy", value="bogus"), "policy must be one of"),
    (Parameter("kp", value=[1.0, 2.0]), "kp needs 1 or 6 values"),
])
def test_a_bad_start_up_value_is_one_clear_error(ctx, override, words):
    with pytest.raises(ParameterError, match=words):
        make([override], name="params_bad_start")
