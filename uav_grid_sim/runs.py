"""Runs of the world: the window of the last n readings, how a run starts (a reset and a full turn),
and the speed cycle 1 -> 2 -> 3 that one run after another flies."""

from collections import deque

from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Action
from uav_grid_sim.world import World


class ReadingWindow:
    """The last n steps' readings (one per sensor each); the oldest drops out as each new step arrives."""

    def __init__(self, length: int):
        if length < 1:
            raise ValueError(f"window length n must be at least 1, got {length!r}")
        self.length = length
        self._readings = deque(maxlen=length)

    def push(self, readings: tuple) -> None:
        """One step's readings, in the sensors' order."""
        self._readings.append(tuple(int(reading) for reading in readings))

    def clear(self) -> None:
        self._readings.clear()

    def fill(self, readings: tuple) -> None:
        """The window full of one step's readings: a UAV that has hovered where it is (a run's first step)."""
        self.clear()
        for _ in range(self.length):
            self.push(readings)

    @property
    def full(self) -> bool:
        return len(self._readings) == self.length

    def event(self, speed: int) -> tuple:
        """(x1, ..., xn, speed), plain ints; with m sensors each x is the step's m readings in turn, so the event
        has n * m readings, oldest step first."""
        if not self.full:
            raise RuntimeError(f"the window holds {len(self._readings)} of {self.length} readings; fill it first")
        return (*(reading for step in self._readings for reading in step), speed)


def speed_for_run(runs_before: int) -> int:
    """The speed cycle: 1 for the first run, then the next speed for each run after it."""
    return SPEEDS[runs_before % len(SPEEDS)]


def start_run(world: World, window: ReadingWindow, speed: int, on_step=None) -> int:
    """Reset to the start and turn one full round so the window holds real readings; returns the moves made.

    ``on_step(k, result)`` sees the turn's steps, k = 1 .. 8."""
    world.reset()
    world.set_speed(speed)
    window.clear()
    for k in range(1, HEADING_COUNT + 1):
        result = world.step(Action.ROTATE_LEFT)
        window.push(result.readings)
        if on_step is not None:
            on_step(k, result)
    return HEADING_COUNT
