"""PUMA 560 description: the one parameter table and the URDF made from it."""
from .table import PumaTable, default_config_dir, load_table  # noqa: F401
from .assets import config_file, urdf_path  # noqa: F401,E402
from .friction import friction_torque  # noqa: F401,E402
