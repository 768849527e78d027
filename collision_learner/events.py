"""Events: the window of the last n readings followed by the speed (``uav_grid_sim.runs.ReadingWindow``), their
labels, and the all-events test set."""

from itertools import product

import numpy as np

from uav_grid_sim.motion import SPEEDS

Event = tuple  # (x1, ..., xn, speed), plain ints: hashable, so memory can hold each event once
SAFE, COLLISION = 0, 1


def true_labels(events: np.ndarray) -> np.ndarray:
    """The ground truth of this world: a forward move collides exactly when the newest reading <= speed."""
    events = np.asarray(events)
    return (events[:, -2] <= events[:, -1]).astype(np.int64)


def all_events(window_length: int, max_range: int, speeds=SPEEDS) -> np.ndarray:
    """Every (x1..xn) in {1..max_range}^n with every speed: the paper's test set (24,000 events for n = 3)."""
    readings = range(1, max_range + 1)
    return np.array([(*window, speed) for window in product(readings, repeat=window_length) for speed in speeds],
                    dtype=np.int64)


def at_speed(event: Event, speed: int) -> Event:
    """The event of the same window at another speed."""
    return (*event[:-1], speed)
