"""Runs of the paper's world: the window of the last n readings, how a run starts (a reset and a full turn),
and the speed cycle 1 -> 2 -> 3 that one run after another flies."""

from collections import deque

from uav_grid_sim.motion import HEADING_COUNT, SPEEDS, Action
from uav_grid_sim.world import World


class ReadingWindow:
    """The last n readings; the oldest drops out as each new one arrives."""

    def __init__(self, length: int):
        if length < 1:
            raise ValueError(f"window length n must be at least 1, got {length!r}")
        self.length = length
        self._readings = deque(maxlen=length)

    def push(self, reading: int) -> None:
        self._readings.append(int(reading))

    def clear(self) -> None:
        self._readings.clear()

    @property
    def full(self) -> bool:
        return len(self._readings) == self.length

    def event(self, speed: int) -> tuple:
        """(x1, ..., xn, speed), plain ints."""
        if not self.full:
            raise RuntimeError(f"the window holds {len(self._readings)} of {self.length} readings; fill it first")
        return (*self._readings, speed)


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
        window.push(result.reading)
        if on_step is not None:
            on_step(k, result)
    return HEADING_COUNT
