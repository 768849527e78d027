"""The occupancy grid: obstacles, the start pose, random generation from a seed and the text format.

Text format, one character per cell, the first line is the northern (top) row:
``#`` obstacle, ``.`` free, ``S`` the start cell (exactly one; the UAV starts there facing east).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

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


def _check_positive(name: str, value: int) -> None:
    if not isinstance(value, (int, np.integer)) or value < 1:
        raise MapError(f"{name} must be a positive integer, got {value!r}")


def generate_map(width: int = 25, height: int = 25, obstacle_count: int = 8,
                 min_size: int = 1, max_size: int = 4, seed: int = 0) -> GridMap:
    """Random non-overlapping rectangles; the start (the centre, facing east) and its 8 neighbours stay free."""
    _check_positive("width", width)
    _check_positive("height", height)
    _check_positive("min_size", min_size)
    _check_positive("max_size", max_size)
    if obstacle_count < 0:
        raise MapError(f"obstacle_count must be 0 or more, got {obstacle_count!r}")
    if min_size > max_size:
        raise MapError(f"min_size ({min_size}) must not exceed max_size ({max_size})")
    if width < 3 or height < 3:
        raise MapError(f"the grid must be at least 3 x 3 to keep the start's neighbours free, got {width} x {height}")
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


def load_map(path) -> GridMap:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise MapError(f"cannot read map file {str(path)!r}: {error}") from None
    return parse_map(text, source=str(path))
