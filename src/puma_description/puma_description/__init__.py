"""PUMA 560 description: the one parameter table and the URDF made from it."""
from .table import PumaTable, default_config_dir, load_table  # noqa: F401
