"""Events: the window of the last n readings followed by the speed (``uav_grid_sim.runs.ReadingWindow``), their
labels, and the all-events test set."""

from itertools import product

import numpy as np

from uav_grid_sim.motion import SPEEDS

Event = tuple  # (x1, ..., xn, speed), plain ints: hashable, so memory can hold each event once
SAFE, COLLISION = 0, 1


SAMPLED_TEST_EVENTS = 24_000     # several sensors: as many as the paper's test set, drawn once from a fixed seed
SAMPLE_SEED = 0
# Every phase evaluates the whole test set; past this size it would stall the loop (docs/design-notes.md).
MAX_TEST_EVENTS = 1_000_000


def true_labels(events: np.ndarray, sensors: int = 1, forward: int = 0) -> np.ndarray:
    """The ground truth of the static world with exact readings: a forward move collides exactly when the newest
    forward reading <= speed (events of ``sensors`` readings a step, the forward one at ``forward``)."""
    events = np.asarray(events)
    return (events[:, forward - sensors - 1] <= events[:, -1]).astype(np.int64)


def tests_every_event(window_length: int, ranges: tuple, speeds=SPEEDS) -> bool:
    """Whether the test set is every event: one sensor, and at most MAX_TEST_EVENTS of them."""
    return len(ranges) == 1 and ranges[0] ** window_length * len(speeds) <= MAX_TEST_EVENTS


def test_events(window_length: int, ranges: tuple, speeds=SPEEDS) -> np.ndarray:
    """The test set: every event of one sensor (``all_events``); with several, or too many (20^9 windows for 3
    sensors and n = 3, 20^5 for one sensor and n = 5), SAMPLED_TEST_EVENTS of them drawn uniformly from a fixed
    seed."""
    if tests_every_event(window_length, ranges, speeds):
        return all_events(window_length, ranges[0], speeds)
    rng = np.random.default_rng(SAMPLE_SEED)
    highs = np.tile(np.asarray(ranges), window_length) + 1
    readings = rng.integers(1, highs, size=(SAMPLED_TEST_EVENTS, len(highs)))
    return np.column_stack([readings, rng.choice(np.asarray(speeds), SAMPLED_TEST_EVENTS)]).astype(np.int64)


def all_events(window_length: int, max_range: int, speeds=SPEEDS) -> np.ndarray:
    """Every (x1..xn) in {1..max_range}^n with every speed: the paper's test set (24,000 events for n = 3)."""
    readings = range(1, max_range + 1)
    return np.array([(*window, speed) for window in product(readings, repeat=window_length) for speed in speeds],
                    dtype=np.int64)


def at_speed(event: Event, speed: int) -> Event:
    """The event of the same window at another speed."""
    return (*event[:-1], speed)
