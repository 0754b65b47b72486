"""A client's strings in refusals: quoted short, escaped, with their length when cut."""
import pytest

from minjerk_common.joints import JointMismatch, order
from minjerk_common.quoting import QUOTE_CHARS, quote, quote_items


def test_a_short_string_is_quoted_whole():
    assert quote("right up noflip") == "'right up noflip'"
    assert quote("") == "''"


def test_a_huge_string_shows_a_prefix_and_its_length():
    q = quote("x" * 10**6)
    assert q == "'" + "x" * QUOTE_CHARS + "...' (1000000 characters)"
    assert len(q) < 80


@pytest.mark.parametrize("text", ["\x00\xff", "\x1b[31mred", "\U0010ffff" * 100, "'\\" * 50, "\n" * 1000])
def test_control_characters_are_escaped_and_the_quote_stays_short(text):
    q = quote(text)
    assert q.isprintable() and len(q) <= QUOTE_CHARS + 40
    assert "\x00" not in q and "\x1b" not in q


def test_lists_show_a_few_items_and_the_count():
    q = quote_items(["j%d" % k for k in range(10**5)])
    assert q.startswith("['j0', 'j1', 'j2', 'j3', ...") and "(100000 in all)" in q and len(q) < 80
    assert quote_items(["a" * 10**6]).endswith("(1000000 characters)]")
    assert len(quote([1.0] * 10**6)) < 80  # anything else: a bounded repr


def test_joint_names_of_a_huge_message_are_refused_short_and_in_linear_time():
    ours = ["j1", "j2"]
    with pytest.raises(JointMismatch, match="repeat") as e:
        order(["j1"] * 10**6, ours)  # a quadratic duplicate search would not end
    assert len(str(e.value)) < 200
    with pytest.raises(JointMismatch, match="missing") as e:
        order(["x" * 10**6, "j1"], ours)
    assert len(str(e.value)) < 200 and "(1000000 characters)" in str(e.value)


def test_an_enumerated_parameter_refuses_an_unknown_value_listing_the_known_ones_short():
    from minjerk_common.params import Param

    p = Param("new_trajectory_policy", "replace", "What a new goal does.", choices=("replace", "reject"))
    for bad in ("x" * 10**6, "\x00\xff", "", "Replace"):
        reason = p.validate(bad)
        assert reason.startswith("new_trajectory_policy must be one of replace, reject, got '"), reason
        assert len(reason) < 150
    assert p.validate("reject") is None
    arr = Param("limit_checks", ["position"], "Checks.", choices=("position", "velocity"))
    assert "one of position, velocity" in arr.validate(["position", "y" * 10**6])
    sized = Param("payload_com", [0.0, 0.0, 0.0], "Centre of mass.", length=(3,))
    assert len(sized.validate([0.0] * 10**6)) < 150
