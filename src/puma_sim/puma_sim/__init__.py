"""Simulator of any serial arm (a robot file, ``puma_description.robot``): a ROS-free PyBullet
plant (``plant``) and its ROS node (``node``)."""
from .plant import Plant, PlantState, default_positions, load_sim_config  # noqa: F401
