"""Loader for the one PUMA table, ``config/puma560.yaml``.

Every package of the suite gets its numbers from here: the URDF generator,
the planner's kinematics and limits, the simulator and the controller.
"""
from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass, field

import numpy as np
import yaml

TABLE_FILE = "puma560.yaml"


def default_config_dir() -> pathlib.Path:
    """The suite's ``config/`` directory.

    ``MINJERK_CONFIG_DIR`` wins; then the installed share directory of this
    package; then the source tree this module sits in.
    """
    env = os.environ.get("MINJERK_CONFIG_DIR")
    if env:
        return pathlib.Path(env)
    try:
        from ament_index_python.packages import get_package_share_directory

        share = pathlib.Path(get_package_share_directory("puma_description")) / "config"
        if (share / TABLE_FILE).exists():
            return share
    except Exception:  # not installed, or no ament index on this path
        pass
    here = pathlib.Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "config" / TABLE_FILE).exists():
            return parent / "config"
    raise FileNotFoundError(f"cannot find config/{TABLE_FILE}; set MINJERK_CONFIG_DIR")


@dataclass(frozen=True)
class PumaTable:
    """The PUMA table as numpy arrays (SI units, rad). Shapes: (6,) or (6, 3)."""

    joint_names: tuple
    a: np.ndarray
    d: np.ndarray
    alpha: np.ndarray
    offset: np.ndarray
    tool_xyz: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    Jm: np.ndarray
    G: np.ndarray
    B: np.ndarray
    Tc_pos: np.ndarray
    Tc_neg: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray
    a_max: np.ndarray
    tau_max: np.ndarray
    j_max: np.ndarray
    source: str = field(default="")

    @property
    def n(self) -> int:
        return len(self.joint_names)

    @property
    def armature(self) -> np.ndarray:
        """Reflected rotor inertia on the joint side, Jm G^2 (kg m^2)."""
        return self.Jm * self.G**2

    @property
    def viscous(self) -> np.ndarray:
        """Joint-side viscous friction, B G^2 (N m s/rad)."""
        return self.B * self.G**2

    @property
    def coulomb_pos(self) -> np.ndarray:
        """Joint-side Coulomb friction magnitude for q' > 0, |Tc+| |G| (N m)."""
        return np.abs(self.Tc_pos) * np.abs(self.G)

    @property
    def coulomb_neg(self) -> np.ndarray:
        """Joint-side Coulomb friction magnitude for q' < 0, |Tc-| |G| (N m)."""
        return np.abs(self.Tc_neg) * np.abs(self.G)


def load_table(path: str | os.PathLike | None = None) -> PumaTable:
    """Read the PUMA table; ``path`` defaults to ``default_config_dir()/puma560.yaml``."""
    path = pathlib.Path(path) if path else default_config_dir() / TABLE_FILE
    raw = yaml.safe_load(path.read_text())
    f = lambda v: np.asarray(v, dtype=float)  # noqa: E731
    names = tuple(raw["joint_names"])
    lim = raw["limits"]
    qlim = np.deg2rad(f(lim["position_deg"]))
    table = PumaTable(
        joint_names=names,
        a=f(raw["dh"]["a"]),
        d=f(raw["dh"]["d"]),
        alpha=f(raw["dh"]["alpha"]),
        offset=f(raw["dh"]["offset"]),
        tool_xyz=f(raw.get("tool_xyz", [0.0, 0.0, 0.0])),
        mass=f(raw["links"]["mass"]),
        com=f(raw["links"]["com"]),
        inertia=f(raw["links"]["inertia"]),
        Jm=f(raw["motors"]["Jm"]),
        G=f(raw["motors"]["G"]),
        B=f(raw["motors"]["B"]),
        Tc_pos=f(raw["motors"]["Tc_pos"]),
        Tc_neg=f(raw["motors"]["Tc_neg"]),
        q_min=qlim[:, 0],
        q_max=qlim[:, 1],
        v_max=f(lim["velocity"]),
        a_max=f(lim["acceleration"]),
        tau_max=f(lim["effort"]),
        j_max=f(lim["jerk"]) if "jerk" in lim else None,
        source=str(path),
    )
    n = len(names)
    if table.j_max is None:
        raise ValueError(f"{path}: limits.jerk is missing (per-joint jerk limits, rad/s^3)")
    for key in ("a", "d", "alpha", "offset", "mass", "Jm", "G", "B", "Tc_pos", "Tc_neg",
                "q_min", "q_max", "v_max", "a_max", "tau_max", "j_max"):
        if getattr(table, key).shape != (n,):
            raise ValueError(f"{path}: {key} must have {n} values, has shape {getattr(table, key).shape}")
    for key in ("com", "inertia"):
        if getattr(table, key).shape != (n, 3):
            raise ValueError(f"{path}: links.{key} must be {n} rows of 3")
    if np.any(table.v_max <= 0) or np.any(table.a_max <= 0) or np.any(table.tau_max <= 0) \
            or np.any(table.j_max <= 0):
        raise ValueError(f"{path}: velocity, acceleration, jerk and effort limits must be positive")
    return table
