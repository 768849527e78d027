"""Headings, poses and the three discrete actions of the UAV."""

from dataclasses import dataclass
from enum import IntEnum

# Heading i points at HEADING_VECTORS[i]; i + 1 is 45 degrees to the left (counter-clockwise),
# with x to the east and y to the north. Diagonals move one cell in x and one in y.
HEADING_NAMES = ("E", "NE", "N", "NW", "W", "SW", "S", "SE")
HEADING_VECTORS = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))
HEADING_COUNT = len(HEADING_NAMES)

SPEEDS = (1, 2, 3)


class Action(IntEnum):
    ROTATE_LEFT = 0
    ROTATE_RIGHT = 1
    FORWARD = 2


ROTATIONS = (Action.ROTATE_LEFT, Action.ROTATE_RIGHT)


@dataclass(frozen=True)
class Pose:
    x: int
    y: int
    heading: int

    def rotated(self, action: Action) -> "Pose":
        turn = 1 if action == Action.ROTATE_LEFT else -1
        return Pose(self.x, self.y, (self.heading + turn) % HEADING_COUNT)

    def advanced(self, cells: int) -> "Pose":
        dx, dy = HEADING_VECTORS[self.heading]
        return Pose(self.x + dx * cells, self.y + dy * cells, self.heading)


def one_action_apart(before: Pose, after: Pose) -> bool:
    """Whether one turn or one forward move (at any speed) leads from ``before`` to ``after``; a reset
    or a restarted world does not."""
    return after in (before.rotated(Action.ROTATE_LEFT), before.rotated(Action.ROTATE_RIGHT)) or \
        any(after == before.advanced(speed) for speed in SPEEDS)


def check_speed(speed: int) -> int:
    if speed not in SPEEDS:
        raise ValueError(f"speed must be one of {SPEEDS} cells per step, got {speed!r}")
    return speed
