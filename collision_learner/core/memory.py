"""The dynamic dataset: every distinct event the agent experienced, once, with how often a forward move from it was
safe and how often it collided.

In the paper's world an event has one outcome, so its counts are one of (n, 0) and (0, n) and the memory is the
paper's: each event once with its label. With movers or noise the same event is followed by both outcomes, and
the counts say how often each came (docs/design-notes.md, "Events that do not decide their outcome").
"""

import zipfile

import numpy as np

from collision_learner.core.events import COLLISION, SAFE, Event


class EventMemory:
    """Starts empty. An event's label is the adverse one it has had (a collision, once seen, is never undone); its
    collision frequency is what the network learns."""

    def __init__(self):
        self._counts: dict[Event, list] = {}      # event -> [safe moves, collisions], in the order first stored

    def __len__(self) -> int:
        return len(self._counts)

    def __contains__(self, event: Event) -> bool:
        return event in self._counts

    def label(self, event: Event) -> int:
        return COLLISION if self._counts[event][COLLISION] else SAFE

    def outcomes(self, event: Event) -> tuple:
        """(safe moves, collisions) from this event."""
        return tuple(self._counts[event])

    def store(self, event: Event, label: int, count: int = 1) -> bool:
        """Counts ``count`` outcomes ``label`` of the event; True when they are news: a new event, or an outcome the
        event never had before (in the paper's world: a new event or a safe event relabelled)."""
        if label not in (SAFE, COLLISION):
            raise ValueError(f"label must be {SAFE} (safe) or {COLLISION} (collision), got {label!r}")
        counts = self._counts.setdefault(event, [0, 0])
        news = counts[label] == 0
        counts[label] += count
        return news

    @property
    def collision_count(self) -> int:
        """Events that collided at least once."""
        return sum(1 for counts in self._counts.values() if counts[COLLISION])

    @property
    def safe_count(self) -> int:
        return len(self._counts) - self.collision_count

    @property
    def contradicted_count(self) -> int:
        """Events seen with both outcomes (none in the paper's world)."""
        return sum(1 for safe, collisions in self._counts.values() if safe and collisions)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(events (N, n+1), labels (N,)) in the order the events were first stored."""
        events, counts = self.outcome_arrays()
        return events, (counts[:, COLLISION] > 0).astype(np.int64)

    def outcome_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(events (N, n+1), counts (N, 2): safe moves and collisions) in the order the events were first stored."""
        if not self._counts:
            return np.zeros((0, 0), dtype=np.int64), np.zeros((0, 2), dtype=np.int64)
        return (np.array(list(self._counts), dtype=np.int64),
                np.array(list(self._counts.values()), dtype=np.int64).reshape(-1, 2))

    def collision_frequencies(self) -> tuple[np.ndarray, np.ndarray]:
        """(events, the share of each event's forward moves that collided): the targets of training."""
        events, counts = self.outcome_arrays()
        return events, (counts[:, COLLISION] / np.maximum(counts.sum(axis=1), 1)).astype(np.float32)

    @classmethod
    def from_arrays(cls, events: np.ndarray, labels: np.ndarray, counts: np.ndarray = None) -> "EventMemory":
        """From ``arrays()`` (one outcome per event) or, with ``counts``, from ``outcome_arrays()``."""
        memory = cls()
        memory.add_arrays(events, labels, counts)
        return memory

    def add_arrays(self, events: np.ndarray, labels: np.ndarray, counts: np.ndarray = None) -> None:
        """Fills this empty memory as ``from_arrays`` makes one (a checkpoint restores into the memory its learner
        already holds); bad arrays are a ValueError, and nothing of them is stored."""
        if counts is None:
            labels = np.asarray(labels, dtype=np.int64)
            if not np.isin(labels, (SAFE, COLLISION)).all():
                raise ValueError(f"labels must be {SAFE} (safe) or {COLLISION} (collision), got "
                                 f"{sorted(set(labels.tolist()) - {SAFE, COLLISION})}")
            counts = np.eye(2, dtype=np.int64)[labels]           # a file from before the counts: one outcome each
        counts = np.asarray(counts, dtype=np.int64).reshape(-1, 2)
        if len(counts) != len(events) or (counts < 0).any() or (counts.sum(axis=1) < 1).any():
            raise ValueError(f"{len(events)} events need as many rows of (safe, collision) counts, each at least 1 "
                             f"in all and none negative")
        for event, (safe, collisions) in zip(np.asarray(events).tolist(), counts.tolist()):
            self._counts[tuple(event)] = [safe, collisions]

def save_memory(memory: EventMemory, path) -> None:
    events, labels = memory.arrays()
    np.savez(path, events=events, labels=labels, counts=memory.outcome_arrays()[1])


def load_memory(path) -> EventMemory:
    """A memory saved by ``save_memory`` (trial_<k>/memory.npz, the learner's checkpoint; one saved before the counts
    were kept reads as one outcome per event); a file that is not one is a ValueError naming it."""
    try:
        with np.load(path, allow_pickle=False) as saved:
            events, labels = saved["events"], saved["labels"]
            counts = saved["counts"] if "counts" in saved.files else None
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as error:
        raise ValueError(f"cannot load a memory from {str(path)!r}: {error}") from None
    if len(events) != len(labels):
        raise ValueError(f"{str(path)!r} holds {len(events)} events but {len(labels)} labels: not a whole memory")
    try:
        return EventMemory.from_arrays(events, labels, counts)
    except ValueError as error:
        raise ValueError(f"{str(path)!r} is not a whole memory: {error}") from None
