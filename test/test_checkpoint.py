"""The learner's checkpoint: a resumed run continues exactly, and a bad file is refused, never overwritten."""

import numpy as np
import pytest
import torch

from collision_learner.core.checkpoint import FILE_NAME, CheckpointError, move_aside, read_checkpoint, write_checkpoint
from collision_learner.core.memory import EventMemory
from collision_learner.core.self_learning import SelfLearner
from uav_grid_sim.grid import generate_map
from uav_grid_sim.world import World


def learner():
    torch.set_num_threads(1)
    return SelfLearner(World(generate_map(seed=0)), seed=0)


def test_a_run_resumed_from_its_own_checkpoint_learns_what_the_uninterrupted_run_learns(tmp_path):
    straight = learner()
    for _ in range(6):
        straight.learn_next_collision()

    first = learner()
    for _ in range(4):
        first.learn_next_collision()
    first.save_checkpoint(tmp_path)
    resumed = learner()
    assert resumed.resume(tmp_path) and resumed.collisions == 4
    for _ in range(2):
        resumed.learn_next_collision()

    for events_a, events_b in zip(straight.memory.arrays(), resumed.memory.arrays()):
        assert np.array_equal(events_a, events_b)
    assert (resumed.moves, resumed.fleet[0].step, resumed.collisions) == \
        (straight.moves, straight.fleet[0].step, straight.collisions)
    assert np.allclose(resumed.classifier.predict_proba(resumed.test_events),
                       straight.classifier.predict_proba(straight.test_events), atol=1e-6)


def test_no_checkpoint_reads_as_none_and_a_fresh_start_moves_the_old_one_aside(tmp_path):
    assert read_checkpoint(tmp_path) is None and move_aside(tmp_path) is None
    write_checkpoint(tmp_path, learner().trainer, EventMemory(), {"collisions": 0})
    aside = move_aside(tmp_path)
    assert aside.name.startswith(f"{FILE_NAME}.old-") and read_checkpoint(aside.parent) is None
    asides = [aside]
    for collisions in (1, 2):          # within the same second: each keeps a name of its own
        write_checkpoint(tmp_path, learner().trainer, EventMemory(), {"collisions": collisions})
        asides.append(move_aside(tmp_path))
    assert len(set(asides)) == 3 and all(path.is_file() for path in asides)
    assert sorted(torch.load(path, weights_only=True)["run"]["collisions"] for path in asides) == [0, 1, 2]


@pytest.mark.parametrize("damage, message", [
    (lambda path: path.write_bytes(path.read_bytes()[:200]), "not a readable checkpoint"),
    (lambda path: path.write_bytes(b"\x00garbage" * 10), "not a readable checkpoint"),
    (lambda path: torch.save({"weights": torch.zeros(3)}, path), "not a learner checkpoint"),
    (lambda path: torch.save({**torch.load(path, weights_only=True), "version": 99}, path), "format version 99"),
])
def test_a_damaged_foreign_or_newer_checkpoint_is_refused_and_left_alone(tmp_path, damage, message):
    path = write_checkpoint(tmp_path, learner().trainer, EventMemory(), {"collisions": 0})
    damage(path)
    before = path.read_bytes()
    with pytest.raises(CheckpointError, match=message) as refused:
        read_checkpoint(tmp_path)
    assert str(path) in str(refused.value) and path.read_bytes() == before


def test_a_checkpoint_folder_that_is_a_file_or_behind_one_is_refused_before_any_run(tmp_path):
    (tmp_path / "a_file").write_text("")
    for folder in (tmp_path / "a_file", tmp_path / "a_file" / "below"):
        with pytest.raises(CheckpointError, match=f"the checkpoint folder {folder} cannot be made: "
                                                  f"{tmp_path / 'a_file'} is a file, not a folder"):
            read_checkpoint(folder)
    assert read_checkpoint(tmp_path / "not_yet" / "made") is None


def test_a_checkpoint_that_cannot_be_written_leaves_the_previous_one_and_no_temporary_file(tmp_path, monkeypatch):
    first = write_checkpoint(tmp_path, learner().trainer, EventMemory(), {"collisions": 1})
    before = first.read_bytes()

    def disk_full(state, file):
        file.write(b"partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", disk_full)
    with pytest.raises(OSError, match="No space left"):
        write_checkpoint(tmp_path, learner().trainer, EventMemory(), {"collisions": 2})
    assert first.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == [FILE_NAME]


def test_a_checkpoint_of_other_model_settings_is_refused_with_what_to_do(tmp_path):
    from collision_learner.core.learner import LearnerCore
    from collision_learner.core.model import ModelConfig
    learner().save_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="was written by a learner of other settings .*fresh:=true"):
        LearnerCore(ModelConfig(hidden_size=7)).resume(tmp_path)
