"""Learning when an event does not decide its outcome: outcome counts, the collision frequency, and the metrics
the world's truth defines."""

import hashlib
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from collision_learner.core.checkpoint import FILE_NAME, events_lost, read_checkpoint
from collision_learner.core.classifier import CollisionClassifier
from collision_learner.core.events import COLLISION, SAFE
from collision_learner.core.learner import LearnerCore
from collision_learner.core.memory import EventMemory, load_memory, save_memory
from collision_learner.core.model import ModelConfig
from collision_learner.core.self_learning import SelfLearner
from collision_learner.core.training import Trainer, TrainingConfig
from collision_learner.evaluation.collision_free import greedy_decider
from collision_learner.evaluation.truth import (
    AtAnyRisk,
    ReadingsTruth,
    TruthCheck,
    calibration,
    greedy_ideal_decider,
    learn_until_safe,
    readings_ideal_decider,
    readings_means,
    true_probability,
    vetoing_decider,
)
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import Action
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.world import World

MIXED = (9, 9, 2, 1)


def memory_with_a_mixed_event() -> EventMemory:
    memory = EventMemory()
    for reading in range(4, 21):
        memory.store((20, 20, reading, 1), SAFE)
    memory.store((20, 20, 1, 1), COLLISION)
    for label in (SAFE, SAFE, SAFE, COLLISION):
        memory.store(MIXED, label)
    return memory


def test_an_event_seen_with_both_outcomes_keeps_both_counts_through_a_checkpoint_and_a_resume(tmp_path):
    core = LearnerCore()
    core.memory = memory_with_a_mixed_event()
    assert core.memory.outcomes(MIXED) == (3, 1) and core.memory.label(MIXED) == COLLISION
    assert core.memory.contradicted_count == 1 and len(core.memory) == 19
    core.save_checkpoint(tmp_path)
    resumed = LearnerCore()
    assert resumed.resume(tmp_path)
    assert resumed.memory.outcomes(MIXED) == (3, 1)
    assert resumed.memory.outcome_arrays()[1].tolist() == core.memory.outcome_arrays()[1].tolist()
    save_memory(resumed.memory, tmp_path / "memory.npz")
    assert load_memory(tmp_path / "memory.npz").outcomes(MIXED) == (3, 1)

    state = read_checkpoint(tmp_path)
    assert events_lost(state, state) == []
    fewer = dict(state, counts=state["counts"].clone())
    fewer["counts"][-1, SAFE] -= 1                     # a safe move of the mixed event lost
    assert events_lost(state, fewer) == [MIXED]


def test_a_checkpoint_written_before_the_counts_resumes_with_one_outcome_per_event(tmp_path):
    core = LearnerCore()
    core.memory = memory_with_a_mixed_event()
    core.save_checkpoint(tmp_path)
    state = torch.load(tmp_path / FILE_NAME, weights_only=True)
    del state["counts"]
    torch.save(state, tmp_path / FILE_NAME)
    resumed = LearnerCore()
    assert resumed.resume(tmp_path)
    assert resumed.memory.outcomes(MIXED) == (0, 1) and resumed.memory.outcomes((20, 20, 9, 1)) == (1, 0)


def test_the_network_learns_an_events_collision_frequency_not_its_first_label():
    classifier = CollisionClassifier(ModelConfig(), 0)
    training = TrainingConfig(balance_classes=False, fit_margin=0.45, max_epochs=3000)
    report = Trainer(classifier.network, training, 0).train(*memory_with_a_mixed_event().collision_frequencies())
    assert report.fitted
    assert classifier.predict_proba(np.array([MIXED]))[0] == pytest.approx(0.25, abs=0.05)


def test_with_the_class_weight_the_collision_probability_is_the_frequency_once_the_weight_is_undone(tmp_path):
    """Trained with the class weight the network leans towards a collision (the veto's probability); its collision
    probability undoes the weight, and model.pt keeps it."""
    from collision_learner.core.classifier import load_classifier
    from collision_learner.core.learner import LearnerCore
    core = LearnerCore(ModelConfig(), TrainingConfig(fit_margin=0.45, max_epochs=3000))
    events, counts = memory_with_a_mixed_event().outcome_arrays()
    core.memory.add_arrays(events, None, counts)
    core.learn()
    weighted = core.classifier.predict_proba(np.array([MIXED]))[0]
    assert core.classifier.class_weight > 1 and weighted > 0.4
    assert core.classifier.collision_probability(np.array([MIXED]))[0] == pytest.approx(0.25, abs=0.05)
    core.classifier.save(tmp_path / "model.pt")
    assert load_classifier(tmp_path / "model.pt").class_weight == core.classifier.class_weight


def test_the_papers_world_gives_exactly_the_memory_and_model_it_gave_when_memory_held_labels():
    """After 9 collisions on the default map: the digest of the memory as the code before the outcome counts
    (c161859) left it, the training targets exactly its labels, and the digest of the model's verdict on every
    event of the paper's world as c161859's. In the paper's world an event has one outcome, and nothing changed.
    The verdicts, not the weights' bytes, because those differ from one CPU to another (c161859's too)."""
    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    for _ in range(9):
        learner.learn_next_collision()
    events, labels = learner.memory.arrays()
    assert learner.memory.contradicted_count == 0 and learner.moves == 347 and len(events) == 96
    assert hashlib.sha256(events.tobytes() + labels.tobytes()).hexdigest()[:16] == "edce537fb483ebc8"
    trained_on, targets = learner.memory.collision_frequencies()
    assert np.array_equal(trained_on, events) and np.array_equal(targets, labels.astype(targets.dtype))
    verdicts = learner.classifier.predict(learner.test_events).astype(np.int8)
    assert hashlib.sha256(verdicts.tobytes()).hexdigest()[:16] == "d33b9a26b5be79e8"


@pytest.mark.parametrize("kinds, risk, collides", [("patrol", 0.5, False), ("bounce", 0.5, False),
                                                   ("random", 1e-9, False), ("random", 0.5, True)])
def test_the_ideal_veto_never_collides_where_the_truth_is_certain(kinds, risk, collides):
    """Patrols and bounces are certain, and a random mover is safe where its exact probability is 0; at risk 0.5
    the ideal takes chances among random movers, and pays for them."""
    world = World(generate_map(seed=3, mover_count=12, mover_kinds=kinds), seed=3)
    check = TruthCheck(world, 3, risk, seed=3, steps=4000)
    assert bool(sum(walk.collisions for walk in check.ideal)) == collides
    assert all(walk.forward_moves > 300 for walk in check.ideal)


@dataclass
class Constant:
    """A classifier that answers one probability for every event."""
    probability: float
    config: ModelConfig = ModelConfig()

    def predict_proba(self, events):
        return np.full(len(events), self.probability)

    def unweighted(self, probabilities):
        """Trained without a class weight: its probability is the collision probability."""
        return np.asarray(probabilities)


def test_the_safe_bar_asks_for_the_ideals_collisions_and_most_of_its_forward_moves():
    world = World(generate_map(seed=3, mover_count=4), seed=3)
    check = TruthCheck(world, 3, 0.5, seed=3, steps=3000)
    never_forward = check.evaluate(Constant(1.0))
    assert never_forward.collisions_per_1000 == 0 and never_forward.forward_kept == 0 and not never_forward.safe
    always_forward = check.evaluate(Constant(0.0), cut_short=True)
    assert not always_forward.finished and not always_forward.safe

    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    run = learn_until_safe(learner, TruthCheck(World(generate_map(seed=0)), 3, 0.5, seed=0, steps=3000), 60)
    assert run.collisions is not None and run.evaluation.safe and run.evaluation.forward_kept >= 0.9
    assert run.evaluation.ideal_collisions_per_1000 == 0       # the paper's world: the ideal is the true veto


def test_a_walk_that_meets_no_further_collision_is_checked_as_it_stopped():
    """Safe from its 4th collision, after which its walk meets none: found safe at 4 (checks fall every 3
    collisions), not never (a walk that judges every event can stop colliding: docs/worlds.md)."""
    class StopsColliding:
        classifier, collisions, moves = None, 0, 0

        def learn_next_collision(self):
            if self.collisions == 4:
                return None
            self.collisions, self.moves = self.collisions + 1, self.moves + 100
            return self.collisions

    learner = StopsColliding()

    class SafeFromTheFourth:
        def evaluate(self, classifier, cut_short=False):
            return SimpleNamespace(safe=learner.collisions >= 4)
    run = learn_until_safe(learner, SafeFromTheFourth(), 300)
    assert (run.collisions, run.moves, run.checks) == (4, 400, 2)


def test_an_rl_agent_is_judged_against_the_greedy_walker_that_knows_the_truth():
    """The greedy ideal never collides among patrols; an agent that decides as it does makes its very walks, and
    one that always goes forward, or never, is not safe (bench/peers_worlds.py's bar)."""
    world = World(generate_map(seed=3, mover_count=12, mover_kinds="patrol"), seed=3)
    check = TruthCheck(world, 3, 0.5, seed=3, steps=3000, ideal=greedy_ideal_decider(true_probability(world), 0.5))
    assert sum(walk.collisions for walk in check.ideal) == 0 and all(w.forward_moves > 500 for w in check.ideal)
    knows = check.evaluate_walker(lambda: greedy_decider(
        lambda event: Action.FORWARD if world.collision_probability() <= 0.5 else Action.ROTATE_LEFT))
    assert knows.safe and knows.agent == check.ideal
    always = check.evaluate_walker(lambda: greedy_decider(lambda event: Action.FORWARD), cut_short=True)
    never = check.evaluate_walker(lambda: greedy_decider(lambda event: Action.ROTATE_LEFT))
    assert not always.safe and not always.finished
    assert not never.safe and never.forward_kept == 0


@pytest.mark.slow
def test_an_agent_more_careful_than_the_ideal_is_judged_at_the_risk_it_takes():
    """Forward only where a collision is at most 5% likely: no collision where the ideal at risk 0.5 has 15 per
    1,000 steps, yet under 90% of that ideal's forward moves, so one risk level fails it; against the ideal at
    0.05 it is that ideal."""
    world = World(generate_map(seed=3, mover_count=12), seed=3)
    probability = true_probability(world)
    checks = [TruthCheck(world, 3, risk, seed=3, steps=3000, ideal=greedy_ideal_decider(probability, risk))
              for risk in (0.05, 0.5)]

    def careful():
        return greedy_decider(lambda event: Action.FORWARD if probability(event) <= 0.05 else Action.ROTATE_LEFT)
    at_half = checks[1].evaluate_walker(careful)
    assert at_half.collisions_per_1000 == 0 < at_half.ideal_collisions_per_1000 and not at_half.safe
    at_any = AtAnyRisk(checks).evaluate_walker(careful)
    assert at_any.safe and at_any.risk == 0.05 and at_any.forward_kept == 1.0
    reckless = AtAnyRisk(checks).evaluate_walker(lambda: greedy_decider(lambda event: Action.FORWARD), True)
    assert not reckless.safe


def test_calibration_compares_the_prediction_with_the_truth_of_each_state():
    world = World(generate_map(seed=3, mover_count=4), seed=3)
    result = calibration(world, Constant(0.3), 3000, seed=0)
    assert result.counts.sum() == result.counts[3] > 1000            # every state judged, in the bin of 0.3
    assert result.expected_error == pytest.approx(abs(0.3 - result.true[3]))
    assert 0 < result.true[3] < 0.3                    # mostly safe states, a few certain or likely collisions


@pytest.mark.parametrize("movers, collides", [(0, False), (4, True)])
def test_the_readings_ideal_pays_for_what_one_forward_sensor_cannot_see(movers, collides):
    """Patrols that cross the path from the side are certain to the truth but unseen by the forward sensor: the best
    veto on the readings collides where the ideal veto does not; in the paper's world the two are one."""
    world = World(generate_map(seed=0, mover_count=movers, mover_kinds="patrol"), seed=1)
    readings = TruthCheck(world, 3, 0.5, seed=0, steps=4000,
                          ideal=readings_ideal_decider(world, 3, 0.5, seed=0, steps=20_000))
    truth = TruthCheck(world, 3, 0.5, seed=0, steps=4000)
    assert sum(walk.collisions for walk in truth.ideal) == 0
    assert bool(sum(walk.collisions for walk in readings.ideal)) == collides


@pytest.mark.parametrize("window, most_met", [(1, True), (3, False)])
def test_the_readings_truth_says_how_much_of_it_the_readings_hold(window, most_met):
    """With three noisy sensors a window of 3 makes nearly every event new: the estimate meets few of the events its
    ideal's walks decide on, and the truth, which sees through the noise, judges the rest; one reading per sensor is
    met almost every time."""
    world = World(generate_map(seed=0, mover_count=4), sensors=ModelConfig(sensors="-45,0,45").sensor_list,
                  noise=NoiseModel(0.5, 0.02, 0.02), seed=1)
    readings = ReadingsTruth(world, readings_means(world, window, 0.5, seed=0, steps=10_000))
    TruthCheck(world, window, 0.5, seed=0, steps=3000, ideal=vetoing_decider(readings, 0.5))
    assert readings.asked > 8000
    assert readings.covered > 0.7 if most_met else readings.covered < 0.2
