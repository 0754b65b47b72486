"""Fixtures: the suite's robots (real robot files, real URDFs, real Pinocchio)."""
import pytest

from puma_description.robot import load_robot


@pytest.fixture(scope="session")
def robot():
    """The default robot, the PUMA 560 (config/robots/puma560.yaml)."""
    return load_robot("puma560")
