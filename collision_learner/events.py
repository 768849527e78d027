"""Events: the window of the last n readings followed by the speed, and the all-events test set."""

from collections import deque
from itertools import product

import numpy as np

from uav_grid_sim.motion import SPEEDS

Event = tuple  # (x1, ..., xn, speed), plain ints: hashable, so memory can hold each event once
SAFE, COLLISION = 0, 1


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

    def event(self, speed: int) -> Event:
        if not self.full:
            raise RuntimeError(f"the window holds {len(self._readings)} of {self.length} readings; fill it first")
        return (*self._readings, speed)


def true_labels(events: np.ndarray) -> np.ndarray:
    """The ground truth of this world: a forward move collides exactly when the newest reading <= speed."""
    events = np.asarray(events)
    return (events[:, -2] <= events[:, -1]).astype(np.int64)


def all_events(window_length: int, max_range: int, speeds=SPEEDS) -> np.ndarray:
    """Every (x1..xn) in {1..max_range}^n with every speed: the paper's test set (24,000 events for n = 3)."""
    readings = range(1, max_range + 1)
    return np.array([(*window, speed) for window in product(readings, repeat=window_length) for speed in speeds],
                    dtype=np.int64)
