"""The occupancy grid: obstacles, the start pose, random generation from a seed and the text format.

Text format, one character per cell, the first line is the northern (top) row:
``#`` obstacle, ``.`` free, ``S`` the start cell (exactly one; the UAV starts there facing east).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uav_collision_common.settings import Setting
from uav_grid_sim.motion import Pose

OBSTACLE, FREE, START = "#", ".", "S"
PLACEMENT_ATTEMPTS = 1000


class MapError(ValueError):
    """A map that cannot be built or parsed; the message names the bad value."""


@dataclass(frozen=True, eq=False)
class GridMap:
    blocked: np.ndarray  # bool, indexed [y, x], y = 0 is the southern row
    start: Pose

    @property
    def width(self) -> int:
        return self.blocked.shape[1]

    @property
    def height(self) -> int:
        return self.blocked.shape[0]

    def inside(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height

    def is_blocked(self, x: int, y: int) -> bool:
        """Obstacle cells and everything outside the grid."""
        return not self.inside(x, y) or bool(self.blocked[y, x])

    def to_text(self) -> str:
        rows = []
        for y in reversed(range(self.height)):
            row = [OBSTACLE if self.blocked[y, x] else FREE for x in range(self.width)]
            if y == self.start.y:
                row[self.start.x] = START
            rows.append("".join(row))
        return "\n".join(rows) + "\n"


WIDTH = Setting("width", 25, "grid width in cells (a random map)", low=3, high=1000)
HEIGHT = Setting("height", 25, "grid height in cells (a random map)", low=3, high=1000)
OBSTACLE_COUNT = Setting("obstacle_count", 8, "rectangular obstacles on a random map", low=0, high=10_000,
                         flag="--obstacles")
MIN_SIZE = Setting("min_size", 1, "smallest obstacle side in cells", low=1, high=1000)
MAX_SIZE = Setting("max_size", 4, "largest obstacle side in cells", low=1, high=1000)
MAP_FILE = Setting("map_file", "", f"text map ('{OBSTACLE}' obstacle, '{FREE}' free, '{START}' start; the first line "
                   f"is north) instead of a random one", flag="--map")


def generate_map(width: int = 25, height: int = 25, obstacle_count: int = 8,
                 min_size: int = 1, max_size: int = 4, seed: int = 0) -> GridMap:
    """Random non-overlapping rectangles; the start (the centre, facing east) and its 8 neighbours stay free."""
    for setting, value in ((WIDTH, width), (HEIGHT, height), (OBSTACLE_COUNT, obstacle_count), (MIN_SIZE, min_size),
                           (MAX_SIZE, max_size)):
        if not setting.fits(int(value) if isinstance(value, np.integer) else value):
            raise MapError(f"{setting.name} must be {setting.expected()}, got {value!r}")
    if min_size > max_size:
        raise MapError(f"min_size ({min_size}) must not exceed max_size ({max_size})")
    start = Pose(width // 2, height // 2, 0)
    rng = np.random.default_rng(seed)
    blocked = np.zeros((height, width), dtype=bool)
    keep_free = np.zeros_like(blocked)
    keep_free[start.y - 1:start.y + 2, start.x - 1:start.x + 2] = True
    for placed in range(obstacle_count):
        for _ in range(PLACEMENT_ATTEMPTS):
            w, h = rng.integers(min_size, max_size + 1, size=2)
            if w > width or h > height:
                continue
            x0, y0 = rng.integers(0, width - w + 1), rng.integers(0, height - h + 1)
            cells = (slice(y0, y0 + h), slice(x0, x0 + w))
            if not (blocked[cells].any() or keep_free[cells].any()):
                blocked[cells] = True
                break
        else:
            raise MapError(
                f"could place only {placed} of obstacle_count={obstacle_count} obstacles of size "
                f"{min_size}-{max_size} on a {width} x {height} grid; use fewer or smaller obstacles")
    return GridMap(blocked, start)


def parse_map(text: str, source: str = "map text") -> GridMap:
    rows = [line.rstrip("\r") for line in text.splitlines() if line.strip()]
    if not rows:
        raise MapError(f"{source}: no rows; expected lines of '#', '.' and one 'S'")
    longest = max(len(row) for row in rows)
    if len(rows) > HEIGHT.high or longest > WIDTH.high:
        raise MapError(f"{source}: {len(rows)} rows of up to {longest} cells, more than the {WIDTH.high} x "
                       f"{HEIGHT.high} cells a map may have")
    width = len(rows[0])
    blocked = np.zeros((len(rows), width), dtype=bool)
    starts = []
    for row_number, row in enumerate(rows, start=1):
        if len(row) != width:
            raise MapError(f"{source}: row {row_number} has {len(row)} cells, expected {width} like row 1")
        y = len(rows) - row_number
        for x, cell in enumerate(row):
            if cell == OBSTACLE:
                blocked[y, x] = True
            elif cell == START:
                starts.append(Pose(x, y, 0))
            elif cell != FREE:
                raise MapError(f"{source}: row {row_number}, column {x + 1} holds {cell!r}; "
                               f"expected '{OBSTACLE}', '{FREE}' or '{START}'")
    if len(starts) != 1:
        raise MapError(f"{source}: found {len(starts)} start cells 'S', expected exactly one")
    return GridMap(blocked, starts[0])


@dataclass(frozen=True)
class MapSpec:
    """A random map's parameters, or a map file, built for a seed (``generate_map`` checks them)."""
    width: int = WIDTH.field()
    height: int = HEIGHT.field()
    obstacle_count: int = OBSTACLE_COUNT.field()
    min_size: int = MIN_SIZE.field()
    max_size: int = MAX_SIZE.field()
    map_file: str = MAP_FILE.field()

    def build(self, seed: int) -> GridMap:
        if self.map_file:
            return load_map(self.map_file)
        return generate_map(self.width, self.height, self.obstacle_count, self.min_size, self.max_size, seed)


def load_map(path) -> GridMap:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise MapError(f"cannot read map file {str(path)!r}: {error}") from None
    return parse_map(text, source=str(path))
