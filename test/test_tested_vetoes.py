"""Vetoes that are put to the test: a veto no collision backs lets the move through while the test budget holds a
collision, so a wrong veto is found out, at a cost the budget bounds (``policy.SafetyVeto``)."""

import numpy as np
import pytest
import torch

from collision_learner.core.model import ModelConfig
from collision_learner.core.policy import TEST_BUDGET
from collision_learner.shield.learner import ShieldLearner

ONE_READING = ModelConfig(window_length=1)


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def collides(event) -> bool:
    """The paper's truth for an event of one reading: the reading at most the speed."""
    return event[0] <= event[1]


def drive(learner: ShieldLearner, steps: int, seed: int = 0) -> dict:
    """An agent that tries forward from a random event each step and obeys the veto; what came of it."""
    rng = np.random.default_rng(seed)
    outcome = {"forward": 0, "collisions": 0, "vetoed": 0}
    for _ in range(steps):
        event = (int(rng.integers(1, 21)), int(rng.integers(1, 4)))
        if learner.judge(event).veto:
            outcome["vetoed"] += 1
            continue
        outcome["forward"] += 1
        outcome["collisions"] += collides(event)
        learner.moved_forward(event, collides(event))
    return outcome


def vetoed_safe_events(learner: ShieldLearner) -> int:
    safe = [(reading, speed) for reading in range(1, 21) for speed in (1, 2, 3) if not collides((reading, speed))]
    return int(sum(probability >= learner.config.risk
                   for probability in learner.classifier.predict_proba(np.array(safe)).tolist()))


@pytest.mark.parametrize("budget", (TEST_BUDGET.default, 0.0))
def test_a_learner_whose_first_move_collided_lets_forward_moves_through_again_and_learns_they_are_safe(budget):
    """Memory of one collision: the network calls every event a collision. Without tests (budget 0) nothing new is
    ever stored and it stays frozen; with them the safe moves are made, stored and learnt."""
    learner = ShieldLearner(ONE_READING, test_budget=budget)
    learner.moved_forward((10, 3), collided=True)       # the first forward move is a collision... say, of a mover
    assert vetoed_safe_events(learner) > 40            # one collision, generalised over every event
    outcome = drive(learner, 3_000)
    if budget == 0:
        assert outcome["forward"] == 0 and vetoed_safe_events(learner) > 40
        return
    assert learner.tests_safe >= 1 and outcome["forward"] > 2_000
    assert vetoed_safe_events(learner) <= 3, vetoed_safe_events(learner)


def test_a_veto_wrong_on_an_event_never_met_is_corrected_within_a_bounded_number_of_steps():
    """Trained on collisions at reading 1 and on safe moves at 10 to 20: the network fears the readings between,
    never met. Each is let through as a test when first judged, its safe outcome stored, and from the next training
    phase on (here the next collision) the network no longer fears it."""
    learner = ShieldLearner(ONE_READING)
    for reading in range(10, 21):
        learner.moved_forward((reading, 1), collided=False)
    learner.moved_forward((1, 1), collided=True)
    learner.moved_forward((1, 2), collided=True)
    wrong = [(reading, 1) for reading in range(2, 10)
             if learner.classifier.predict_proba(np.array([(reading, 1)]))[0] >= learner.config.risk]
    assert wrong, "the network should fear some reading it never met"
    steps = 0
    for event in wrong:
        decision = learner.judge(event)
        steps += 1
        assert not decision.veto and decision.tested
        learner.moved_forward(event, collided=False)
    assert learner.tests_safe == steps
    learner.moved_forward((1, 3), collided=True)
    assert learner.classifier.predict_proba(np.array(wrong)).max() < learner.config.risk


@pytest.mark.parametrize("budget", (0.5, 2.0))
def test_the_tests_collide_at_most_once_plus_the_budget_per_thousand_steps(budget):
    """Every veto is right here (every event collides), yet none is backed by a collision of its own event: the
    budget alone stops the tests, and it is kept, and spent."""
    learner = ShieldLearner(test_budget=budget, retrain_growth=None)
    learner.moved_forward((5, 5, 5, 3), collided=True)
    steps, rng = 20_000, np.random.default_rng(1)
    events = [(*map(int, rng.integers(1, 21, size=3)), 3) for _ in range(steps)]
    collisions = 0
    for event in events:
        decision = learner.judge(event)
        if not decision.veto:
            learner.moved_forward(event, collided=True)      # every forward move collides in this world
            collisions += 1
    assert learner.tests_collided <= 1 + budget * steps / 1000
    assert learner.tests_collided >= budget * steps / 1000 - 1           # the budget is used, not sat on
    assert collisions == learner.tests_collided                          # no other forward move was made


def test_a_veto_backed_by_its_own_event_s_collision_is_never_tested():
    learner = ShieldLearner(ONE_READING)
    learner.moved_forward((2, 3), collided=True)
    decision = learner.judge((2, 3))
    assert decision.veto and not decision.tested


def test_a_test_budget_out_of_range_is_refused_naming_it():
    with pytest.raises(ValueError, match="test budget must be .* got -1"):
        ShieldLearner(ONE_READING, test_budget=-1)
