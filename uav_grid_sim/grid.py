"""The occupancy grid: obstacles, the start pose, random generation from a seed and the text format.

Text format, one character per cell, the first line is the northern (top) row:
``#`` obstacle, ``.`` free, ``S`` the start cell (exactly one; the UAV starts there facing east).
Then a line per moving obstacle (``movers``), columns and rows counted from 1 at the top left as the rows above:
``mover random COLUMN ROW``, ``mover bounce COLUMN ROW HEADING``, ``mover patrol COLUMN ROW HEADING LENGTH``
(HEADING one of E NE N NW W SW S SE; a patrol goes LENGTH cells that way and back).
"""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uav_grid_sim.motion import HEADING_NAMES, Pose
from uav_grid_sim.movers import KINDS, MoverSpec
from uav_grid_sim.settings import Setting

OBSTACLE, FREE, START, MOVER = "#", ".", "S", "mover"
PLACEMENT_ATTEMPTS = 1000
PATROL_LENGTHS = (2, 5)      # a random map's patrols go 2 to 5 cells


class MapError(ValueError):
    """A map that cannot be built or parsed; the message names the bad value."""


@dataclass(frozen=True, eq=False)
class GridMap:
    blocked: np.ndarray  # bool, indexed [y, x], y = 0 is the southern row
    start: Pose
    movers: tuple = ()   # MoverSpec, in the order they move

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
        for mover in self.movers:
            place = f"{MOVER} {mover.kind} {mover.x + 1} {self.height - mover.y}"
            if mover.kind != "random":
                place += f" {HEADING_NAMES[mover.heading]}" + (f" {mover.length}" if mover.kind == "patrol" else "")
            rows.append(place)
        return "\n".join(rows) + "\n"


WIDTH = Setting("width", 25, "grid width in cells (a random map)", low=3, high=1000)
HEIGHT = Setting("height", 25, "grid height in cells (a random map)", low=3, high=1000)
OBSTACLE_COUNT = Setting("obstacle_count", 8, "rectangular obstacles on a random map", low=0, high=10_000,
                         flag="--obstacles")
MIN_SIZE = Setting("min_size", 1, "smallest obstacle side in cells", low=1, high=1000)
MAX_SIZE = Setting("max_size", 4, "largest obstacle side in cells", low=1, high=1000)
MOVER_COUNT = Setting("mover_count", 0, "moving obstacles on a random map", low=0, high=10_000, flag="--movers")
MOVER_KINDS = Setting("mover_kinds", "random", f"the kinds of a random map's movers, comma-separated, dealt in turn: "
                      f"{', '.join(KINDS)}")
MAP_FILE = Setting("map_file", "", f"text map ('{OBSTACLE}' obstacle, '{FREE}' free, '{START}' start; the first line "
                   f"is north; then a line per mover, '{MOVER} KIND COLUMN ROW [HEADING [LENGTH]]') instead of a "
                   f"random one", flag="--map")


def generate_map(width: int = 25, height: int = 25, obstacle_count: int = 8,
                 min_size: int = 1, max_size: int = 4, seed: int = 0, mover_count: int = 0,
                 mover_kinds: str = "random") -> GridMap:
    """Random non-overlapping rectangles; the start (the centre, facing east) and its 8 neighbours stay free. Then
    ``mover_count`` movers of ``mover_kinds`` in turn, on free cells outside the start's neighbourhood, each heading
    a random way (a patrol 2 to 5 cells along a free segment): drawn after the obstacles, so a map without movers
    is the one it always was."""
    for setting, value in ((WIDTH, width), (HEIGHT, height), (OBSTACLE_COUNT, obstacle_count), (MIN_SIZE, min_size),
                           (MAX_SIZE, max_size), (MOVER_COUNT, mover_count)):
        if not setting.fits(int(value) if isinstance(value, np.integer) else value):
            raise MapError(f"{setting.name} must be {setting.expected()}, got {value!r}")
    kinds = parse_kinds(mover_kinds)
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
    movers = _place_movers(blocked, keep_free, mover_count, kinds, rng)
    return GridMap(blocked, start, movers)


def parse_kinds(text: str) -> tuple:
    kinds = tuple(kind.strip() for kind in str(text).split(","))
    for kind in kinds:
        if kind not in KINDS:
            raise MapError(f"mover_kinds: {kind!r} is not a kind of mover; expected {', '.join(KINDS)}, "
                           f"comma-separated")
    return kinds


def _place_movers(blocked: np.ndarray, keep_free: np.ndarray, count: int, kinds: tuple,
                  rng: np.random.Generator) -> tuple:
    free = int((~blocked & ~keep_free).sum())
    if count > free:
        raise MapError(f"mover_count={count} is more than the {free} free cells outside the start's neighbourhood")
    height, width = blocked.shape
    movers, taken = [], set()
    for index in range(count):
        kind = kinds[index % len(kinds)]
        for _ in range(PLACEMENT_ATTEMPTS):
            x, y, heading = int(rng.integers(width)), int(rng.integers(height)), int(rng.integers(len(HEADING_NAMES)))
            length = int(rng.integers(PATROL_LENGTHS[0], PATROL_LENGTHS[1] + 1)) if kind == "patrol" else 0
            mover = MoverSpec(kind, x, y, heading if kind != "random" else 0, length)
            cells = mover.path()
            if (x, y) not in taken and not keep_free[y, x] and \
                    all(0 <= cx < width and 0 <= cy < height and not blocked[cy, cx] for cx, cy in cells):
                movers.append(mover)
                taken.add((x, y))
                break
        else:
            raise MapError(f"could place only {index} of mover_count={count} movers ({kind} the next); use fewer "
                           f"movers or obstacles")
    return tuple(movers)


def _rows_then_movers(text: str, source: str) -> tuple:
    """The map's rows, then its mover lines (number, line): a row after a mover line is refused as such."""
    lines = [(number, line.rstrip("\r")) for number, line in enumerate(text.splitlines(), start=1) if line.strip()]
    first_mover = next((k for k, (_, line) in enumerate(lines) if line.split()[0] == MOVER), len(lines))
    stray = next(((number, line) for number, line in lines[first_mover:] if line.split()[0] != MOVER), None)
    if stray:
        raise MapError(f"{source}: line {stray[0]}: {stray[1].strip()!r} is a map row after the mover lines (from "
                       f"line {lines[first_mover][0]}); expected the rows first, then a line per mover: {MOVER_LINES}")
    return [line for _, line in lines[:first_mover]], lines[first_mover:]


def parse_map(text: str, source: str = "map text") -> GridMap:
    rows, mover_lines = _rows_then_movers(text, source)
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
    return GridMap(blocked, starts[0], _parse_movers(mover_lines, blocked, starts[0], source))


def _parse_movers(lines: list, blocked: np.ndarray, start: Pose, source: str) -> tuple:
    movers, taken = [], {}
    for number, line in lines:
        mover = _parse_mover(line, blocked, start, f"{source}: line {number}")
        if (mover.x, mover.y) in taken:
            raise MapError(f"{source}: line {number}: {line.strip()!r} starts on the cell of the mover of line "
                           f"{taken[mover.x, mover.y]}")
        taken[mover.x, mover.y] = number
        movers.append(mover)
    return tuple(movers)


MOVER_LINES = (f"'{MOVER} random COLUMN ROW', '{MOVER} bounce COLUMN ROW HEADING' or "
               f"'{MOVER} patrol COLUMN ROW HEADING LENGTH' (HEADING one of {' '.join(HEADING_NAMES)})")


def _parse_mover(line: str, blocked: np.ndarray, start: Pose, where: str) -> MoverSpec:
    """One mover line; a MapError naming the line and what was expected."""
    words = line.split()
    arity = {"random": 4, "bounce": 5, "patrol": 6}
    if words[0] != MOVER or len(words) < 2 or arity.get(words[1]) != len(words):
        raise MapError(f"{where}: {line.strip()!r}; expected {MOVER_LINES}")
    kind = words[1]
    try:
        column, row = int(words[2]), int(words[3])
        length = int(words[5]) if kind == "patrol" else 0
    except ValueError:
        raise MapError(f"{where}: {line.strip()!r}: COLUMN, ROW and LENGTH must be whole numbers") from None
    height, width = blocked.shape
    if not (1 <= column <= width and 1 <= row <= height):
        raise MapError(f"{where}: column {column}, row {row} is outside the {width} x {height} map")
    if len(words) > 4 and words[4] not in HEADING_NAMES:
        raise MapError(f"{where}: heading {words[4]!r}; expected one of {' '.join(HEADING_NAMES)}")
    heading = HEADING_NAMES.index(words[4]) if len(words) > 4 else 0
    longest = max(width, height) - 1         # checked before the path is built: a segment lies inside the map
    if kind == "patrol" and not 1 <= length <= longest:
        raise MapError(f"{where}: a patrol's LENGTH must be 1 to {longest} cells on this {width} x {height} map, got "
                       f"{length}")
    mover = MoverSpec(kind, column - 1, height - row, heading, length)
    for x, y in mover.path():
        if not (0 <= x < width and 0 <= y < height) or blocked[y, x]:
            what = "starts on" if (x, y) == (mover.x, mover.y) else "has its path through"
            raise MapError(f"{where}: the {kind} mover {what} column {x + 1}, row {height - y}, which is an obstacle "
                           f"or outside the map")
    if (mover.x, mover.y) == (start.x, start.y):
        raise MapError(f"{where}: the {kind} mover starts on the start cell 'S'")
    return mover


@dataclass(frozen=True)
class MapSpec:
    """A random map's parameters, or a map file, built for a seed (``generate_map`` checks them)."""
    width: int = WIDTH.field()
    height: int = HEIGHT.field()
    obstacle_count: int = OBSTACLE_COUNT.field()
    min_size: int = MIN_SIZE.field()
    max_size: int = MAX_SIZE.field()
    mover_count: int = MOVER_COUNT.field()
    mover_kinds: str = MOVER_KINDS.field()
    map_file: str = MAP_FILE.field()

    def build(self, seed: int) -> GridMap:
        if self.map_file:
            return load_map(self.map_file)
        return generate_map(self.width, self.height, self.obstacle_count, self.min_size, self.max_size, seed,
                            self.mover_count, self.mover_kinds)


def load_map(path) -> GridMap:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise MapError(f"cannot read map file {str(path)!r}: {error}") from None
    return parse_map(text, source=str(path))
