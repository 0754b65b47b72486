"""PUMA 560 simulator: a ROS-free PyBullet plant (``plant``) and its ROS node (``node``)."""
from .plant import Plant, PlantState, default_urdf_path, load_sim_config  # noqa: F401
