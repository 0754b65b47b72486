"""A goal in bounded pieces: how the front door hands a trajectory to the controller.

rclpy converts a message in one call that holds the interpreter (a 250,000-point
JointTrajectory: 5-6 s), so the lockstep loop's process must never take an unbounded one.
The front door (:mod:`.intake`, its own process) takes the public goal, converts it to one
flat array of rows (time_from_start, positions, [velocities], [accelerations]) and sends it
as pieces of at most :data:`PIECE_VALUES` doubles (minjerk_interfaces/srv/GoalChunk, whose
fields are all bounded), one piece per call; the controller copies each into an
:class:`Assembly` and checks the whole as before (:func:`.feasibility.check_trajectory`).
ROS-free: the node shells convert messages, this module splits and joins arrays.
"""
from __future__ import annotations

import math

import numpy as np

#: bounds of minjerk_interfaces/srv/GoalChunk.srv (string<=64[<=64], string<=256, float64[<=131072])
MAX_JOINTS = 64
MAX_NAME = 64
MAX_KIND = 256
MAX_REFUSAL = 512
PIECE_VALUES = 131072


def row_width(joints: int, has_velocities: bool, has_accelerations: bool) -> int:
    """Doubles per point: its time, positions and the derivatives it carries."""
    return 1 + joints * (1 + int(has_velocities) + int(has_accelerations))


def points_per_piece(width: int) -> int:
    return max(1, PIECE_VALUES // max(1, width))


def piece_count(points: int, width: int) -> int:
    return max(1, math.ceil(points / points_per_piece(width)))


def split(table: np.ndarray) -> list[np.ndarray]:
    """The pieces (flat float64 arrays of whole rows, each at most PIECE_VALUES long); one
    empty piece for an empty table."""
    K, width = table.shape
    per = points_per_piece(width)
    return [np.ascontiguousarray(table[s:s + per]).reshape(-1) for s in range(0, K, per)] or [np.zeros(0)]


class Assembly:
    """The rows of one goal, piece by piece, in order. ``max_values`` bounds what it may
    allocate (the controller: its point cap times the widest row of its own joints)."""

    def __init__(self, points: int, joints: int, has_velocities: bool, has_accelerations: bool, count: int,
                 max_values: int):
        self.width = w = row_width(joints, has_velocities, has_accelerations)
        self.joints, self.has_velocities, self.has_accelerations = joints, has_velocities, has_accelerations
        if points * w > max_values:
            raise ValueError(f"the goal carries {points} points of {w} values ({points * w} in all); the "
                             f"controller takes at most {max_values} (its point cap times one row of its joints)")
        if count != piece_count(points, w):
            raise ValueError(f"the goal comes in {count} pieces; {points} points of {w} values make "
                             f"{piece_count(points, w)}")
        self.points, self.count = points, count
        self.header = None  # what else the goal says (the node's business)
        self.table = np.empty((points, w))
        self.next = 0
        self.filled = 0

    def add(self, index: int, data) -> bool:
        """Copy piece ``index`` in; True once the goal is complete. ValueError when a piece is
        out of order or the wrong size."""
        if index != self.next:
            raise ValueError(f"piece {index} arrived where piece {self.next} was due")
        a = np.frombuffer(data, dtype=float) if len(data) else np.zeros(0)
        k = a.size // self.width
        if a.size % self.width or self.filled + k > self.points:
            raise ValueError(f"piece {index} carries {a.size} values, not whole rows of {self.width} within "
                             f"the {self.points} points announced")
        self.table[self.filled:self.filled + k] = a.reshape(k, self.width)
        self.filled += k
        self.next += 1
        if self.next == self.count and self.filled != self.points:
            raise ValueError(f"the pieces carried {self.filled} points, {self.points} were announced")
        return self.next == self.count

    def arrays(self):
        """times (K,), positions (K, m), velocities and accelerations ((K, m) or None)."""
        t, m = self.table, self.joints
        out, c = [t[:, 0], t[:, 1:1 + m]], 1 + m
        for has in (self.has_velocities, self.has_accelerations):
            out.append(t[:, c:c + m] if has else None)
            c += m if has else 0
        return tuple(out)
