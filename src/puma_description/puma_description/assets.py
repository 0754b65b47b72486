"""Where the suite's files are: one rule for every node, the CLI and the tests.

A file is looked up, in order: an environment override (``MINJERK_CONFIG_DIR`` for
config files, ``MINJERK_URDF`` for the URDF), the installed share directory of
puma_description (ament index), then the source tree this module sits in.
"""
from __future__ import annotations

import os
import pathlib

URDF_FILE = "puma560.urdf"


def _share() -> pathlib.Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory

        return pathlib.Path(get_package_share_directory("puma_description"))
    except Exception:  # not installed, or no ament index on this path
        return None


def config_file(name: str) -> pathlib.Path:
    """``config/<name>`` of the suite (puma560.yaml, sim.yaml, ...)."""
    env = os.environ.get("MINJERK_CONFIG_DIR")
    candidates = [pathlib.Path(env) / name] if env else []
    share = _share()
    if share is not None:
        candidates.append(share / "config" / name)
    here = pathlib.Path(__file__).resolve()
    candidates += [parent / "config" / name for parent in here.parents]
    for c in candidates:
        if c.exists():
            return c
    raise FileNotFoundError(f"cannot find config/{name} (looked in {[str(c.parent) for c in candidates[:3]]}, "
                            "...); set MINJERK_CONFIG_DIR")


def urdf_path() -> pathlib.Path:
    """``puma560.urdf``, generated from the PUMA table by ``generate_urdf``."""
    env = os.environ.get("MINJERK_URDF")
    if env:
        return pathlib.Path(env)
    share = _share()
    if share is not None and (share / "urdf" / URDF_FILE).exists():
        return share / "urdf" / URDF_FILE
    src = pathlib.Path(__file__).resolve().parents[1] / "urdf" / URDF_FILE
    if src.exists():
        return src
    raise FileNotFoundError(f"cannot find {URDF_FILE}; set MINJERK_URDF or build puma_description")
