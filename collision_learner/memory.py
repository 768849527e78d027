"""The dynamic dataset: every distinct event the agent experienced, once, with its label."""

import zipfile

import numpy as np

from collision_learner.events import COLLISION, SAFE, Event


class EventMemory:
    """Starts empty. An adverse outcome wins: a collision relabels an event held as safe, never the reverse."""

    def __init__(self):
        self._labels: dict[Event, int] = {}

    def __len__(self) -> int:
        return len(self._labels)

    def __contains__(self, event: Event) -> bool:
        return event in self._labels

    def label(self, event: Event) -> int:
        return self._labels[event]

    def store(self, event: Event, label: int) -> bool:
        """Returns True when memory changed (a new event or a relabel)."""
        if label not in (SAFE, COLLISION):
            raise ValueError(f"label must be {SAFE} (safe) or {COLLISION} (collision), got {label!r}")
        held = self._labels.get(event)
        if held == COLLISION or held == label:
            return False
        self._labels[event] = label
        return True

    @property
    def collision_count(self) -> int:
        return sum(self._labels.values())

    @property
    def safe_count(self) -> int:
        return len(self._labels) - self.collision_count

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(events (N, n+1), labels (N,)) in the order the events were first stored."""
        if not self._labels:
            return np.zeros((0, 0), dtype=np.int64), np.zeros(0, dtype=np.int64)
        return (np.array(list(self._labels), dtype=np.int64),
                np.fromiter(self._labels.values(), dtype=np.int64, count=len(self._labels)))

    @classmethod
    def from_arrays(cls, events: np.ndarray, labels: np.ndarray) -> "EventMemory":
        memory = cls()
        for event, label in zip(np.asarray(events).tolist(), np.asarray(labels).tolist()):
            memory.store(tuple(event), label)
        return memory


def save_memory(memory: EventMemory, path) -> None:
    events, labels = memory.arrays()
    np.savez(path, events=events, labels=labels)


def load_memory(path) -> EventMemory:
    """A memory saved by ``save_memory`` (trial_<k>/memory.npz, the learner's checkpoint); a file that is not
    one is a ValueError naming it."""
    try:
        with np.load(path, allow_pickle=False) as saved:
            events, labels = saved["events"], saved["labels"]
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as error:
        raise ValueError(f"cannot load a memory from {str(path)!r}: {error}") from None
    if len(events) != len(labels):
        raise ValueError(f"{str(path)!r} holds {len(events)} events but {len(labels)} labels: not a whole memory")
    return EventMemory.from_arrays(events, labels)
