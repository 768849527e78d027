"""The forward range sensor: distance in cells to the first blocked cell along the heading."""

import numpy as np

from uav_collision_common.settings import Setting
from uav_grid_sim.grid import GridMap
from uav_grid_sim.motion import HEADING_COUNT, HEADING_VECTORS

MAX_RANGE = Setting("max_range", 20, "sensor range in cells: a reading is 1..max_range, max_range when nothing is "
                    "nearer", low=1, high=1000)


def range_reading(grid: GridMap, x: int, y: int, heading: int, max_range: int) -> int:
    """The smallest k >= 1 whose cell k steps ahead is blocked (outside the grid counts), capped at max_range."""
    dx, dy = HEADING_VECTORS[heading]
    for k in range(1, max_range):
        if grid.is_blocked(x + k * dx, y + k * dy):
            return k
    return max_range


def range_table(grid: GridMap, max_range: int) -> np.ndarray:
    """Readings for every cell and heading, indexed [heading, y, x]; the map is static, so this is computed once."""
    if max_range < 1:
        raise ValueError(f"max_range must be at least 1 cell, got {max_range!r}")
    table = np.empty((HEADING_COUNT, grid.height, grid.width), dtype=np.int64)
    for heading in range(HEADING_COUNT):
        for y in range(grid.height):
            for x in range(grid.width):
                table[heading, y, x] = range_reading(grid, x, y, heading, max_range)
    return table
