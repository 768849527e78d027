"""The range sensors: distance in cells to the first blocked cell along a ray, the forward one along the heading."""

from dataclasses import dataclass

import numpy as np

from uav_grid_sim.grid import GridMap
from uav_grid_sim.motion import HEADING_COUNT, HEADING_VECTORS
from uav_grid_sim.settings import Setting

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


SENSORS = Setting("sensors", "0", "range sensors: ray angles in degrees from the heading, counter-clockwise positive "
                  "(REP 103), multiples of 45, comma-separated, each with :CELLS for a max range of its own (max_range "
                  "otherwise); one of them is the forward one, 0. The paper's UAV: 0. A ROS parameter takes "
                  "integers too: 45 or [-45, 0, 45]", integers_as_text=True)
TURN_DEGREES = 45


@dataclass(frozen=True)
class Sensor:
    angle: int              # degrees from the heading, counter-clockwise positive, in -135..180
    max_range: int

    @property
    def turns(self) -> int:
        """The sensor's heading, in 45-degree turns to the left of the UAV's."""
        return (self.angle // TURN_DEGREES) % HEADING_COUNT

    @property
    def suffix(self) -> str:
        """What its topic and frame add to the forward sensor's names: '' forward, '_left_45', '_right_90', '_back'."""
        if self.angle == 0:
            return ""
        if self.angle == 180:
            return "_back"
        return f"_{'left' if self.angle > 0 else 'right'}_{abs(self.angle)}"


def sensors_text(sensors: tuple) -> str:
    """Sensors as the ``sensors`` setting writes them, each with its range (``parse_sensors`` reads it back)."""
    return ",".join(f"{sensor.angle}:{sensor.max_range}" for sensor in sensors)


def parse_sensors(text: str, max_range: int) -> tuple:
    """The ``sensors`` setting as Sensors, in its order; a ValueError naming a bad entry and what was expected."""
    sensors, seen = [], {}
    for entry in (part.strip() for part in str(text).split(",")):
        angle_text, _, range_text = entry.partition(":")
        try:
            angle = int(angle_text)
            cells = int(range_text) if range_text else max_range
        except ValueError:
            raise ValueError(f"sensors: {entry!r} is not ANGLE or ANGLE:CELLS with whole numbers "
                             f"(e.g. -45,0,45 or 0:20,90:5)") from None
        if angle % TURN_DEGREES or not -180 <= angle <= 180:
            raise ValueError(f"sensors: angle {angle} must be a multiple of {TURN_DEGREES} from -180 to 180 degrees")
        angle = 180 if angle == -180 else angle
        if not MAX_RANGE.fits(cells):
            raise ValueError(f"sensors: the range of the sensor at {angle} degrees must be {MAX_RANGE.expected()} "
                             f"cells, got {cells}")
        if angle in seen:
            raise ValueError(f"sensors: {entry!r} duplicates {seen[angle]!r}: one sensor per angle")
        seen[angle] = entry
        sensors.append(Sensor(angle, cells))
    if 0 not in seen:
        raise ValueError(f"sensors: {text!r} has no forward sensor; expected one at angle 0 (its reading decides "
                         f"whether a forward move collides)")
    return tuple(sensors)
