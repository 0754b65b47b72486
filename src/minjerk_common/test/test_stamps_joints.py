import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time

from minjerk_common.joints import JointMismatch, order, vector_by_name
from minjerk_common.stamps import durations_to_seconds, seconds_to_ns, set_ns, split_ns, to_ns, to_seconds


def test_stamps_round_trip_in_integer_nanoseconds():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 123_456_789_012, -1):
        assert to_ns(set_ns(Time() if ns >= 0 else Duration(), ns)) == ns
    assert set_ns(Duration(), -1).nanosec == 999_999_999  # floor: sec -1 + 0.999999999 s
    sec, nsec = split_ns(seconds_to_ns([0.0, 0.01, 1.8]))
    assert sec.tolist() == [0, 0, 1] and nsec.tolist() == [0, 10_000_000, 800_000_000]


def test_durations_to_seconds_equals_to_seconds_per_message():
    ds = [set_ns(Duration(), ns) for ns in (0, 1, 10_000_000, 1_800_000_000, 123_456_789_012)]
    t = durations_to_seconds(ds)
    assert t.dtype == float and t.tolist() == [to_seconds(d) for d in ds]  # the same float, bit for bit
    assert durations_to_seconds(d for d in ds).tolist() == t.tolist()
    assert durations_to_seconds([]).shape == (0,)


def test_joint_vectors_follow_names_not_positions():
    ours = ["j1", "j2", "j3"]
    assert order(ours, ours) is None
    v = vector_by_name(["j3", "x", "j1", "j2"], [3.0, 9.0, 1.0, 2.0], ours)
    np.testing.assert_array_equal(v, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(vector_by_name([], [1.0, 2.0, 3.0], ours, empty_means_ours=True), [1, 2, 3])


@pytest.mark.parametrize("names, values, words", [
    (["j1", "j2"], [1.0, 2.0], "missing"),
    (["j1", "j1", "j2", "j3"], [1.0] * 4, "repeat"),
    (["j1", "j2", "j3"], [1.0, 2.0], "2 entries for 3"),
])
def test_mismatched_names_or_values_say_what_is_wrong(names, values, words):
    with pytest.raises(JointMismatch, match=words):
        vector_by_name(names, values, ["j1", "j2", "j3"])
