"""The grid world of the paper: map, obstacles, range sensor, UAV motion and runs, in plain Python.

Adapters around it: ``uav_grid_sim.gym`` (the Gymnasium environment) and ``uav_grid_sim.ros`` (the
``grid_sim`` node, the wire format and what every node of the stack shares); only the latter imports ROS."""

from uav_grid_sim.grid import GridMap, MapError, generate_map, load_map, parse_map
from uav_grid_sim.motion import Action, HEADING_NAMES, Pose
from uav_grid_sim.world import StepResult, World

__all__ = [
    "Action", "GridMap", "HEADING_NAMES", "MapError", "Pose", "StepResult", "World",
    "generate_map", "load_map", "parse_map",
]
