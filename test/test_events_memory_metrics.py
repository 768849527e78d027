import numpy as np
import pytest

from collision_learner.core.events import COLLISION, SAFE, all_events, true_labels
from collision_learner.core.memory import EventMemory
from collision_learner.core.metrics import Metrics
from uav_grid_sim.motion import Action, Pose
from uav_grid_sim.runs import ReadingWindow


def test_paper_test_set_has_24000_events_2400_collisions():
    events = all_events(window_length=3, max_range=20)
    labels = true_labels(events)
    assert events.shape == (24_000, 4)
    assert len({tuple(e) for e in events.tolist()}) == 24_000
    assert labels.sum() == 2_400 and (labels == 0).sum() == 21_600
    assert events[:, :3].min() == 1 and events[:, :3].max() == 20
    assert set(events[:, 3].tolist()) == {1, 2, 3}


def test_label_is_collision_iff_newest_reading_at_most_speed():
    events = np.array([[9, 9, 1, 1], [1, 1, 2, 1], [20, 5, 3, 3], [3, 3, 4, 3], [1, 2, 2, 2]])
    assert true_labels(events).tolist() == [1, 0, 1, 0, 1]


def test_window_keeps_the_last_n_readings():
    window = ReadingWindow(3)
    for reading in (5, 6):
        window.push((reading,))
    assert not window.full
    with pytest.raises(RuntimeError, match="holds 2 of 3"):
        window.event(1)
    window.push((7,))
    window.push((8,))
    assert window.event(2) == (6, 7, 8, 2)
    with pytest.raises(ValueError, match="at least 1, got 0"):
        ReadingWindow(0)


def test_memory_holds_each_event_once_and_a_collision_relabels_a_safe_event():
    memory = EventMemory()
    assert memory.store((5, 4, 3, 1), SAFE)
    assert not memory.store((5, 4, 3, 1), SAFE)              # duplicate: no change
    assert memory.store((5, 4, 3, 1), COLLISION)             # adverse outcome wins
    assert not memory.store((5, 4, 3, 1), SAFE)              # ...and is never undone
    memory.store((9, 9, 9, 2), SAFE)
    assert len(memory) == 2 and memory.collision_count == 1 and memory.safe_count == 1
    events, labels = memory.arrays()
    assert events.tolist() == [[5, 4, 3, 1], [9, 9, 9, 2]] and labels.tolist() == [1, 0]
    again = EventMemory.from_arrays(events, labels)
    assert again.label((5, 4, 3, 1)) == COLLISION and len(again) == 2
    with pytest.raises(ValueError, match="got 2"):
        memory.store((1, 1, 1, 1), 2)


def test_metrics_follow_the_papers_equation():
    predicted = np.array([1, 1, 1, 0, 0, 0, 0, 1], dtype=bool)
    actual = np.array([1, 1, 0, 0, 0, 0, 1, 1], dtype=bool)
    metrics = Metrics.of(predicted, actual)
    counts = (metrics.true_positives, metrics.false_positives, metrics.true_negatives, metrics.false_negatives)
    assert counts == (3, 1, 3, 1)
    assert metrics.precision == pytest.approx(3 / 4)
    assert metrics.recall == pytest.approx(3 / 4)
    assert metrics.accuracy == pytest.approx(6 / 8)
    assert metrics.misclassified == 2
    nothing_predicted = Metrics.of(np.zeros(4, bool), np.array([1, 0, 0, 0], bool))
    assert nothing_predicted.precision == 0.0 and nothing_predicted.recall == 0.0
    with pytest.raises(ValueError, match="do not match"):
        Metrics.of(np.zeros(3, bool), np.zeros(4, bool))


def test_labeller_stores_the_outcome_of_each_forward_move_and_never_glues_across_a_gap_or_a_reset():
    from collision_learner.core.labelling import EventLabeller
    from uav_grid_sim.motion import Pose
    memory = EventMemory()
    labeller = EventLabeller(3, memory)
    east = Pose(5, 5, 0)
    assert labeller.step(1, (9,), east.rotated(Action.ROTATE_LEFT), 1) == (9, 9, 9, 1)  # a run's first: hovered
    assert labeller.step(2, (8,), east, 1) == (9, 9, 8, 1)
    assert labeller.step(3, (7,), east.rotated(Action.ROTATE_RIGHT), 1) == (9, 8, 7, 1)
    assert labeller.step(4, (6,), east, 1) == (8, 7, 6, 1)      # a turn: no outcome stored
    assert labeller.step(5, (5,), east.advanced(1), 1) == (7, 6, 5, 1)
    assert memory.arrays()[0].tolist() == [[8, 7, 6, 1]] and memory.safe_count == 1
    assert labeller.step(7, (3,), east.advanced(3), 1) == (3, 3, 3, 1)    # step 6 was lost: the window starts over
    assert labeller.step(8, (2,), east.advanced(4), 1) == (3, 3, 2, 1)
    assert memory.label((3, 3, 3, 1)) == SAFE                     # the move from the new window's first step
    assert labeller.step(9, (9,), Pose(1, 1, 0), 1) == (9, 9, 9, 1)    # a jump to the start: a reset, not a move
    assert (3, 3, 2, 1) not in memory
    assert labeller.step(10, (8,), Pose(1, 1, 1), 1) == (9, 9, 8, 1)
    assert labeller.step(11, (7,), Pose(1, 1, 0), 1, judging=False) is None              # training
    assert labeller.step(12, (1,), Pose(1, 1, 1), 1) == (8, 7, 1, 1)
    assert labeller.collision(13) == (8, 7, 1, 1) and memory.collision_count == 1
    for step, reading in enumerate([9, 8, 7], start=14):
        labeller.step(step, (reading,), Pose(1, 1, step % 8), 1)
    assert labeller.collision(18) is None           # step 17 was lost: which event collided is unknown
    assert memory.collision_count == 1 and len(memory) == 3


def test_a_move_at_another_speed_than_the_learners_labels_the_window_at_the_speed_it_moved():
    """A controller behind safety_filter picks its own speed: its moves teach the learner those events."""
    from collision_learner.core.labelling import EventLabeller
    memory = EventMemory()
    labeller = EventLabeller(2, memory)
    east = Pose(5, 5, 0)
    labeller.step(1, (9,), east.rotated(Action.ROTATE_LEFT), 1)
    assert labeller.step(2, (8,), east, 1) == (9, 8, 1)
    labeller.step(3, (5,), east.advanced(3), 1)                     # moved 3 cells while the learner's speed is 1
    assert memory.label((9, 8, 3)) == SAFE and (9, 8, 1) not in memory
    assert labeller.collision(4, east.advanced(3), speed=2) == (8, 5, 2) and memory.label((8, 5, 2)) == COLLISION
