"""The UAV in its world: one action per step, the reading after it, and collisions."""

from dataclasses import dataclass

from uav_grid_sim.grid import GridMap
from uav_grid_sim.motion import Action, Pose, check_speed
from uav_grid_sim.sensor import MAX_RANGE, range_table

DEFAULT_MAX_RANGE = MAX_RANGE.default


@dataclass(frozen=True)
class StepResult:
    pose: Pose
    reading: int
    collided: bool


class World:
    """A forward move at speed s collides exactly when the reading d <= s; the UAV then stays put and the run ends."""

    def __init__(self, grid: GridMap, max_range: int = DEFAULT_MAX_RANGE, speed: int = 1):
        self.grid = grid
        self.max_range = max_range
        self._ranges = range_table(grid, max_range)
        self.speed = check_speed(speed)
        self.reset()

    def reset(self) -> int:
        """Back to the start pose; returns the reading there."""
        self.pose = self.grid.start
        self.crashed = False
        return self.reading()

    def reading(self) -> int:
        return int(self._ranges[self.pose.heading, self.pose.y, self.pose.x])

    def set_speed(self, speed: int) -> None:
        self.speed = check_speed(speed)

    def step(self, action: Action) -> StepResult:
        if self.crashed:
            raise RuntimeError("the run ended in a collision; reset() the world before stepping again")
        if action == Action.FORWARD:
            if self.reading() <= self.speed:
                self.crashed = True
            else:
                self.pose = self.pose.advanced(self.speed)
        else:
            self.pose = self.pose.rotated(action)
        return StepResult(self.pose, self.reading(), self.crashed)
