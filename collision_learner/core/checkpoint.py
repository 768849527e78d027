"""The learner's checkpoint: model, optimiser, memory and run state in one file, written atomically.

``checkpoint.pt`` in a folder holds a format tag and version, the ``Trainer`` state (network, Adam
moments, batch-order generator), the memory as tensors (events, labels and outcome counts) and ``run`` (the
learner node keeps the collisions learnt in it; the controller's walk generator is not in it). It is written to a
temporary file, fsynced and renamed, so a crash leaves the previous checkpoint whole. A file that is truncated,
corrupted, foreign or of another version is refused with a ``CheckpointError`` naming it; it is never overwritten,
only moved aside on request (``move_aside``, for a fresh start).
"""

import os
import time
from pathlib import Path

import torch

from collision_learner.core.memory import EventMemory
from collision_learner.core.training import Trainer

FILE_NAME = "checkpoint.pt"
FORMAT = "uav_collision_learning learner checkpoint"
VERSION = 1
KEYS = ("trainer", "events", "labels", "run")


class CheckpointError(ValueError):
    """A checkpoint that cannot be resumed from; the message names the file and what is wrong."""


def write_checkpoint(folder, trainer: Trainer, memory: EventMemory, run: dict) -> Path:
    """Writes ``folder/checkpoint.pt`` atomically; raises OSError (the previous file untouched) if it cannot."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path, temporary = folder / FILE_NAME, folder / f".{FILE_NAME}.tmp"
    events, labels = memory.arrays()
    counts = memory.outcome_arrays()[1]
    try:
        with open(temporary, "wb") as file:
            torch.save({"format": FORMAT, "version": VERSION, "trainer": trainer.state_dict(),
                        "events": torch.as_tensor(events), "labels": torch.as_tensor(labels),
                        "counts": torch.as_tensor(counts), "run": run}, file)
            file.flush()
            os.fsync(file.fileno())
    except BaseException:
        temporary.unlink(missing_ok=True)        # a full disk leaves the previous checkpoint and nothing else
        raise
    os.replace(temporary, path)
    directory = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(directory)          # the rename itself survives a power cut
    finally:
        os.close(directory)
    return path


def check_folder(folder) -> None:
    """A CheckpointError where ``folder`` cannot hold a checkpoint (a file in its place or on its way, or a folder
    that cannot be written), found before a run learns anything, not at its first save."""
    folder = Path(folder)
    place = next(place for place in (folder, *folder.absolute().parents) if place.exists())
    if not place.is_dir():
        raise CheckpointError(f"the checkpoint folder {folder} cannot be made: {place} is a file, not a folder")
    if not os.access(place, os.W_OK | os.X_OK):
        raise CheckpointError(f"the checkpoint folder {folder} cannot be written: no write access to {place}")


def read_checkpoint(folder):
    """The saved state as a dict, or None when the folder holds no checkpoint; a folder that could hold none is a
    CheckpointError (``check_folder``)."""
    check_folder(folder)
    path = Path(folder) / FILE_NAME
    if not path.exists():
        return None
    try:
        state = torch.load(path, weights_only=True)
    except Exception as error:          # torch raises many kinds for a damaged file
        raise CheckpointError(f"{path}: not a readable checkpoint (truncated or corrupted?): {error}") from None
    if not isinstance(state, dict) or state.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a learner checkpoint of this project")
    if state.get("version") != VERSION:
        raise CheckpointError(f"{path}: format version {state.get('version')!r}; this version reads {VERSION}")
    missing = [key for key in KEYS if key not in state]
    if missing:
        raise CheckpointError(f"{path}: incomplete, missing {', '.join(missing)}")
    return state


def _arrays(state: dict) -> tuple:
    """A checkpoint state's memory as ``EventMemory.from_arrays`` takes it (one written before counts: no counts)."""
    counts = state["counts"].numpy() if "counts" in state else None
    return state["events"].numpy(), state["labels"].numpy(), counts


def events_lost(before: dict, after: dict) -> list:
    """The events of checkpoint state ``before`` that ``after`` no longer holds, or holds with fewer outcomes of
    either kind (counts only grow: a collision never turns safe)."""
    kept, held = EventMemory.from_arrays(*_arrays(after)), EventMemory.from_arrays(*_arrays(before))
    return [event for event in map(tuple, held.arrays()[0].tolist())
            if event not in kept or any(now < then for now, then in zip(kept.outcomes(event), held.outcomes(event)))]


def restore(state: dict, trainer: Trainer, memory: EventMemory) -> dict:
    """Loads the trainer and an empty memory from ``state``; returns its ``run`` part."""
    trainer.load_state_dict(state["trainer"])
    memory.add_arrays(*_arrays(state))
    return state["run"]


def move_aside(folder):
    """Renames an existing checkpoint to checkpoint.pt.old-<unix time> (-2, -3 ... after it when that name is
    taken: never over an earlier one); returns the new path or None."""
    path = Path(folder) / FILE_NAME
    if not path.exists():
        return None
    aside = aside_name(path)
    path.rename(aside)
    return aside


def aside_name(path: Path) -> Path:
    """``<path>.old-<unix time>``, with -2, -3 ... after it when that name is taken: never an earlier one's."""
    stem = f"{path.name}.old-{int(time.time())}"
    aside, count = path.with_name(stem), 1
    while aside.exists():
        count += 1
        aside = path.with_name(f"{stem}-{count}")
    return aside
