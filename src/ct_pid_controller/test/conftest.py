"""Fixtures: the PUMA table and the suite's URDF (real files, real Pinocchio)."""
import pathlib

import pytest

from puma_description import load_table

ROOT = pathlib.Path(__file__).resolve().parents[3]
URDF = ROOT / "src" / "puma_description" / "urdf" / "puma560.urdf"


@pytest.fixture(scope="session")
def table():
    return load_table()


@pytest.fixture(scope="session")
def urdf_path(table, tmp_path_factory):
    """The suite's URDF; while it is not generated yet, one made by its generator."""
    if URDF.exists():
        return URDF
    try:
        from puma_description.generate_urdf import urdf_from_table
    except ImportError:
        pytest.skip(f"{URDF} is missing and puma_description.generate_urdf is not available")
    path = tmp_path_factory.mktemp("urdf") / "puma560.urdf"
    path.write_text(urdf_from_table(table))
    return path
