"""The PUMA 560 URDF, built from the one table (``config/puma560.yaml``).

Recipe ("URDF from DH", checked against RTB's DH rne to ~1e-14): with standard DH,
``T(i-1, i) = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``,

* URDF ``link_i``'s frame is DH frame {i-1} rotated about its z axis by
  ``q_i + offset_i``; so the URDF joint variable is the DH joint variable ``q_i``;
* joint ``i+1`` sits in ``link_i`` at ``xyz = (a_i, 0, d_i)``,
  ``rpy = (alpha_i, 0, 0)`` (followed by ``Rz(offset_{i+1})`` when an offset
  is nonzero);
* link ``i``'s centre of mass, given in the distal DH frame {i} as ``r_i``, is at
  ``(a_i, 0, d_i) + Rx(alpha_i) r_i`` in ``link_i`` and its inertial frame has
  ``rpy = (alpha_i, 0, 0)``, i.e. the axes of frame {i}, in which the table's
  principal moments are given.

Frames: ``base_link`` (DH frame {0}, the shoulder: the table has d1 = 0),
``link_1`` .. ``link_6``, ``flange`` (DH frame {6}, fixed to ``link_6``) and
``tool0`` (``flange`` translated by ``tool_xyz``), after REP 199. Frame-only
links carry an explicit zero inertial (PyBullet gives a link without one 1 kg
and unit inertia). Every revolute joint carries the table's position,
velocity and effort limits and ``<dynamics damping="0" friction="0"/>``:
friction, rotor inertia and actuator effects belong to the simulator's plant
profiles (``config/sim.yaml``), not to the rigid-body description.

Visual and collision geometry are plain cylinders along the DH segments, sized
by the constants below; they are cosmetic (for RViz) and enter no dynamics
(the inertials are explicit).

``python -m puma_description.generate_urdf`` (or ``ros2 run puma_description
generate_urdf``) writes ``urdf/puma560.urdf``; ``--check`` exits 1 if the
committed file differs from what the table gives.
"""
from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

from .table import PumaTable, load_table

URDF_FILE = pathlib.Path(__file__).resolve().parents[1] / "urdf" / "puma560.urdf"

# Cosmetic geometry (m): not PUMA data, only what RViz draws.
JOINT_RADIUS = 0.06      # the cylinder drawn along each joint axis
JOINT_LENGTH = 0.12
SEGMENT_RADIUS = 0.035   # the cylinders drawn along the DH a and d segments
BASE_RADIUS = 0.09       # a stub drawn below the shoulder frame
BASE_LENGTH = 0.25
FLANGE_RADIUS = 0.03
FLANGE_LENGTH = 0.01

_SNAP = 1e-15  # |x| below this is written as 0 (cos(pi/2) residues)

COLOURS = {"grey": "0.75 0.75 0.78 1", "dark": "0.25 0.25 0.28 1", "orange": "0.95 0.45 0.1 1"}


def _num(x: float) -> str:
    """Shortest round-trip text of a float, snapping float residues to 0."""
    x = float(x)
    if abs(x) < _SNAP:
        x = 0.0
    return repr(x + 0.0)  # + 0.0 turns -0.0 into 0.0


def _vec(v) -> str:
    return " ".join(_num(x) for x in v)


def _rx(alpha: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rpy_of(R: np.ndarray) -> np.ndarray:
    """URDF rpy (R = Rz(y) Ry(p) Rx(r)) of a rotation matrix."""
    p = np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0]))
    if np.cos(p) > 1e-12:
        r = np.arctan2(R[2, 1], R[2, 2])
        y = np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put everything into yaw
        r = 0.0
        y = np.arctan2(-R[0, 1], R[1, 1])
    return np.array([r, p, y])


def _joint_rpy(alpha: float, offset: float) -> np.ndarray:
    """rpy of ``Rx(alpha) Rz(offset)``; exactly ``(alpha, 0, 0)`` when offset is 0."""
    if offset == 0.0:
        return np.array([alpha, 0.0, 0.0])
    return _rpy_of(_rx(alpha) @ _rz(offset))


def triangle_inequality_ok(principal) -> bool:
    """Principal moments of a physical rigid body: positive and each <= the sum of the others."""
    I = np.asarray(principal, dtype=float)
    return bool(np.all(I >= 0) and np.all(I.sum() - I >= I))


def _inertial(mass: float, xyz, rpy, diag) -> list[str]:
    ixx, iyy, izz = (_num(v) for v in diag)
    return [
        "    <inertial>",
        f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
        f'      <mass value="{_num(mass)}"/>',
        f'      <inertia ixx="{ixx}" ixy="0.0" ixz="0.0" iyy="{iyy}" iyz="0.0" izz="{izz}"/>',
        "    </inertial>",
    ]


def _cylinder(xyz, rpy, radius: float, length: float, colour: str) -> list[str]:
    geom = f'<cylinder radius="{_num(radius)}" length="{_num(length)}"/>'
    origin = f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'
    return [
        "    <visual>",
        f"      {origin}",
        f"      <geometry>{geom}</geometry>",
        f'      <material name="{colour}"/>',
        "    </visual>",
        "    <collision>",
        f"      {origin}",
        f"      <geometry>{geom}</geometry>",
        "    </collision>",
    ]


def _link_geometry(a: float, d: float, colour: str) -> list[str]:
    """Cylinders in ``link_i``: the joint axis at the origin, then the d segment
    (along z) and the a segment (along x, at height d)."""
    out = _cylinder((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), JOINT_RADIUS, JOINT_LENGTH, "dark")
    if abs(d) > 1e-9:
        out += _cylinder((0.0, 0.0, d / 2), (0.0, 0.0, 0.0), SEGMENT_RADIUS, abs(d), colour)
    if abs(a) > 1e-9:
        out += _cylinder((a / 2, 0.0, d), (0.0, np.pi / 2, 0.0), SEGMENT_RADIUS, abs(a), colour)
    return out


def urdf_from_table(table: PumaTable) -> str:
    """The URDF text of the arm described by ``table`` (deterministic: same table, same text)."""
    n = table.n
    for i in range(n):
        if not triangle_inequality_ok(table.inertia[i]):
            raise ValueError(
                f"link {i + 1}: principal inertia {table.inertia[i].tolist()} breaks the triangle "
                "inequality; PyBullet would zero it (see the table's [V] notes)"
            )
        if table.mass[i] <= 0:
            raise ValueError(f"link {i + 1}: mass {table.mass[i]} must be positive for PyBullet")
    lines = [
        '<?xml version="1.0"?>',
        "<!-- PUMA 560, generated by puma_description/generate_urdf.py from config/puma560.yaml",
        "     (sources and corrections: see that file). Do not edit: regenerate with",
        "     `python -m puma_description.generate_urdf`. Standard DH; URDF joint i = DH q_i. -->",
        '<robot name="puma560">',
    ]
    lines += [f'  <material name="{k}"><color rgba="{v}"/></material>' for k, v in COLOURS.items()]

    # base_link = DH frame {0}; a fixed base has no dynamics, zero inertial all the same.
    lines += ['  <link name="base_link">']
    lines += _inertial(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0))
    lines += _cylinder((0.0, 0.0, -BASE_LENGTH / 2 - JOINT_LENGTH / 2), (0, 0, 0), BASE_RADIUS, BASE_LENGTH, "grey")
    lines += ["  </link>"]

    parent = "base_link"
    origin_xyz, origin_rpy = np.zeros(3), _joint_rpy(0.0, table.offset[0])
    for i in range(n):
        a, d, alpha = table.a[i], table.d[i], table.alpha[i]
        child = f"link_{i + 1}"
        com = np.array([a, 0.0, d]) + _rx(alpha) @ table.com[i]
        lines += [f'  <link name="{child}">']
        lines += _inertial(table.mass[i], com, (alpha, 0.0, 0.0), table.inertia[i])
        lines += _link_geometry(a, d, "orange" if i % 2 else "grey")
        lines += ["  </link>"]
        lines += [
            f'  <joint name="{table.joint_names[i]}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{child}"/>',
            f'    <origin xyz="{_vec(origin_xyz)}" rpy="{_vec(origin_rpy)}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_num(table.q_min[i])}" upper="{_num(table.q_max[i])}" '
            f'velocity="{_num(table.v_max[i])}" effort="{_num(table.tau_max[i])}"/>',
            '    <dynamics damping="0.0" friction="0.0"/>',
            "  </joint>",
        ]
        parent = child
        origin_xyz = np.array([a, 0.0, d])
        origin_rpy = _joint_rpy(alpha, table.offset[i + 1] if i + 1 < n else 0.0)

    # flange = DH frame {n}; tool0 = flange translated by tool_xyz.
    for name, par, xyz, rpy in (("flange", parent, origin_xyz, origin_rpy),
                                ("tool0", "flange", table.tool_xyz, np.zeros(3))):
        lines += [f'  <link name="{name}">']
        lines += _inertial(0.0, (0, 0, 0), (0, 0, 0), (0, 0, 0))
        if name == "flange":
            lines += _cylinder((0.0, 0.0, -FLANGE_LENGTH / 2), (0, 0, 0), FLANGE_RADIUS, FLANGE_LENGTH, "dark")
        lines += ["  </link>"]
        lines += [
            f'  <joint name="{par}_to_{name}" type="fixed">',
            f'    <parent link="{par}"/>',
            f'    <child link="{name}"/>',
            f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
            "  </joint>",
        ]
    lines += ["</robot>", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--table", default=None, help="PUMA table (default: config/puma560.yaml)")
    parser.add_argument("--output", default=str(URDF_FILE), help=f"URDF file (default: {URDF_FILE})")
    parser.add_argument("--check", action="store_true",
                        help="do not write; exit 1 if the file differs from what the table gives")
    args = parser.parse_args(argv)
    text = urdf_from_table(load_table(args.table))
    out = pathlib.Path(args.output)
    if args.check:
        current = out.read_text() if out.exists() else None
        if current != text:
            print(f"{out} is out of date with the table: run "
                  "`python -m puma_description.generate_urdf`", file=sys.stderr)
            return 1
        print(f"{out} is up to date")
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
