"""A goal in bounded pieces (pieces.py) and the front door's conversion (intake.goal_table),
without processes: what goes in comes out, bit for bit; what does not fit is refused."""
from array import array

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ct_pid_controller.feasibility import GoalRefused
from ct_pid_controller.intake import BLOCK, goal_table
from ct_pid_controller.pieces import PIECE_VALUES, Assembly, piece_count, row_width, split


def _message(K, m=6, velocities=True, accelerations=True, rng=np.random.default_rng(3)):
    P, V, A = rng.normal(size=(3, K, m))
    msg = JointTrajectory(joint_names=[f"joint_{i + 1}" for i in range(m)])
    msg.points = [JointTrajectoryPoint(positions=array("d", P[k]),
                                       velocities=array("d", V[k]) if velocities else array("d"),
                                       accelerations=array("d", A[k]) if accelerations else array("d"),
                                       time_from_start=Duration(sec=k // 1000, nanosec=(k % 1000) * 1_000_000))
                  for k in range(K)]
    return msg, P, V, A


@pytest.mark.parametrize("K, vel, acc", [(1, True, True), (2 * BLOCK + 5, True, True), (20_000, True, False),
                                         (7_000, False, False)])
def test_a_goal_survives_the_trip_through_its_pieces_bit_for_bit(K, vel, acc):
    msg, P, V, A = _message(K, velocities=vel, accelerations=acc)
    table, has_v, has_a = goal_table(msg)
    assert (has_v, has_a) == (vel, acc) and msg.points == []  # the message's points are let go
    parts = split(table)
    assert all(p.size <= PIECE_VALUES for p in parts) and len(parts) == piece_count(K, table.shape[1])
    asm = Assembly(K, 6, has_v, has_a, len(parts), 10**9)
    done = [asm.add(i, array("d", p.tobytes())) for i, p in enumerate(parts)]
    assert done[-1] and not any(done[:-1])
    t, q, qd, qdd = asm.arrays()
    k = np.arange(K)
    np.testing.assert_array_equal(t, (k // 1000).astype(float) + (k % 1000) * 1_000_000 * 1e-9)
    np.testing.assert_array_equal(q, P)
    for got, want, has in ((qd, V, vel), (qdd, A, acc)):
        if has:
            np.testing.assert_array_equal(got, want)
        else:
            assert got is None


def test_pieces_out_of_order_or_of_the_wrong_size_are_refused():
    table = np.zeros((30_000, row_width(6, True, True)))
    parts = split(table)
    asm = Assembly(30_000, 6, True, True, len(parts), 10**9)
    with pytest.raises(ValueError, match="piece 1 arrived where piece 0 was due"):
        asm.add(1, parts[1])
    with pytest.raises(ValueError, match="not whole rows"):
        asm.add(0, parts[0][:-1])
    with pytest.raises(ValueError, match="comes in 2 pieces"):
        Assembly(30_000, 6, True, True, 2, 10**9)


def test_an_assembly_never_allocates_beyond_its_bound():
    with pytest.raises(ValueError, match="at most 1000"):
        Assembly(100, 6, True, True, 1, 1000)


def test_ragged_or_miscounted_points_are_refused_with_the_reason():
    msg, *_ = _message(3)
    msg.points[1].velocities = array("d", [0.0])
    with pytest.raises(GoalRefused, match="different numbers of velocities"):
        goal_table(msg)
    msg, *_ = _message(3, m=6)
    msg.joint_names = msg.joint_names[:5]
    with pytest.raises(GoalRefused, match="one value per joint name"):
        goal_table(msg)
    empty = JointTrajectory(joint_names=["a", "b"])
    assert goal_table(empty)[0].shape == (0, 3)  # the controller's check says "no points"
