"""The grid world of the paper: map, obstacles, range sensor and UAV motion (no ROS)."""

from uav_grid_sim.grid import GridMap, MapError, generate_map, load_map, parse_map
from uav_grid_sim.motion import Action, HEADING_NAMES, Pose
from uav_grid_sim.world import StepResult, World

__all__ = [
    "Action", "GridMap", "HEADING_NAMES", "MapError", "Pose", "StepResult", "World",
    "generate_map", "load_map", "parse_map",
]
