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
    """Readings for every cell and heading, indexed [heading, y, x]; the map is static, so this is computed once,
    k cells ahead at a time over the whole grid (outside it counts as blocked)."""
    if max_range < 1:
        raise ValueError(f"max_range must be at least 1 cell, got {max_range!r}")
    height, width = grid.blocked.shape
    pad = max_range
    padded = np.ones((height + 2 * pad, width + 2 * pad), dtype=bool)
    padded[pad:pad + height, pad:pad + width] = grid.blocked
    table = np.full((HEADING_COUNT, height, width), max_range, dtype=np.int64)
    for heading in range(HEADING_COUNT):
        dx, dy = HEADING_VECTORS[heading]
        for k in range(max_range - 1, 0, -1):        # the nearest blocked cell written last
            ahead = padded[pad + k * dy:pad + k * dy + height, pad + k * dx:pad + k * dx + width]
            table[heading][ahead] = k
    return table
