"""The safety veto and the random walk that respects it: the two halves of every step's decision.

The learner side answers "may the UAV move forward from this event?"; the controller side picks an
action among those the answer allows. The in-process loop, the ROS nodes and the evaluation walk all
use these two pieces, so they decide identically.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from collision_learner.core.events import COLLISION, Event, at_speed
from collision_learner.core.memory import EventMemory
from uav_grid_sim.motion import ROTATIONS, SPEEDS, Action
from uav_grid_sim.settings import Setting

if TYPE_CHECKING:   # the controller node imports this module and needs no torch
    from collision_learner.core.classifier import CollisionClassifier

ALL_ACTIONS = (*ROTATIONS, Action.FORWARD)
VETO_SCOPE = Setting("veto_scope", "trained", "events the veto judges while gathering: those the model was trained on, "
                     "every event in memory (the paper's wording, which can freeze the UAV before the first "
                     "phase), or once the model has learnt a collision every event, those never met too; "
                     "others are explored", choices=("trained", "known", "all"))
TEST_BUDGET = Setting("veto_test_budget", 1.0, "collisions per 1,000 steps the veto may spend testing its own "
                      "vetoes where no collision backs them (the event itself never collided: the network "
                      "generalised, or it contradicts what was seen): such a veto lets the move through while "
                      "the budget holds one collision, so a wrong veto is found out; 0: vetoes are never tested",
                      low=0.0, high=1000.0)


@dataclass(frozen=True)
class VetoDecision:
    veto: bool           # forward is forbidden
    probability: float   # the model's collision probability (nan where the model was not asked)
    known: bool          # the event was in memory
    judged: bool = True  # the model judged the event; false: it is explored (or could not be judged)
    tested: bool = False  # the model vetoed it without a collision of its own to back it, and it is let through


class SafetyVeto:
    """While gathering, only events the model was trained on are judged (the memory at its last training phase,
    ``scope="trained"``) or, as the paper words it, every event in memory (``scope="known"``); other events are
    explored. ``scope="all"`` judges every event once the model was trained on a collision, trusting it to
    generalise to events never met (where nearly every event is new, as with three sensors, exploring each
    costs a collision on each that collides). ``judge_all`` judges every event, trained or not.

    Why "trained" is the default: before any phase, or for an event stored since the last one (safe, or a
    phase would have followed), the network's answer is noise, and one noisy veto on the event an open space
    always shows froze the UAV in place for good (docs/design-notes.md).

    Answers are cached per event until the model changes, because a walk revisits the same few
    thousand events many times and one batched forward pass is far cheaper than many single ones.
    """

    SCOPES = VETO_SCOPE.choices

    def __init__(self, classifier: CollisionClassifier, memory: EventMemory, judge_all: bool = False,
                 scope: str = "trained", test_budget: float = 0.0):
        if scope not in self.SCOPES:
            raise ValueError(f"the veto's scope must be one of {', '.join(self.SCOPES)}, got {scope!r}")
        if not TEST_BUDGET.fits(test_budget):
            raise ValueError(f"the veto's test budget must be {TEST_BUDGET.expected()}, got {test_budget!r}")
        self.classifier = classifier
        self.memory = memory
        self.judge_all = judge_all
        self.scope = scope
        self.test_budget = test_budget
        self.budget = 1.0 if test_budget > 0 else 0.0      # collisions the tests may still spend
        self._probabilities: dict[Event, float] = {}
        self._trained: frozenset = frozenset()
        self._learnt_a_collision = False

    def model_changed(self) -> None:
        """The model was trained on the memory as it is now: forget cached answers and pre-compute those for
        every event in memory in one batch."""
        self._probabilities.clear()
        events, labels = self.memory.arrays()
        self.precompute(events)
        self._trained = frozenset(map(tuple, events.tolist()))
        self._learnt_a_collision = bool(labels.any())

    def describe(self) -> str:
        """What it judges now and why, and how it tests its vetoes: for the learner's log."""
        judges = {"all": "judges every event once it has learnt a collision, those never met too",
                  "known": "judges the events in memory and explores the others",
                  "trained": "judges the events it was trained on and explores the others"}[self.scope]
        tests = (f"tests the vetoes no collision backs at up to {self.test_budget:g} collisions per 1,000 steps"
                 if self.test_budget > 0 else "never tests its vetoes")
        return f"the veto {judges}, and {tests}"

    def step(self) -> None:
        """One step of the world: the test budget grows by ``test_budget`` per 1,000 steps, up to one collision."""
        self.budget = min(1.0, self.budget + self.test_budget / 1000)

    def test_collided(self) -> None:
        """A move let through as a test collided: the veto was right, and the budget pays for it."""
        self.budget -= 1.0

    def precompute(self, events: np.ndarray) -> None:
        """Cache the model's answers for these (N, n+1) events in one batched forward pass."""
        if len(events):
            self._probabilities.update(zip(map(tuple, events.tolist()),
                                           self.classifier.predict_proba(events).tolist()))

    def probability(self, event: Event) -> float:
        probability = self._probabilities.get(event)
        if probability is None:
            probability = float(self.classifier.predict_proba(np.array([event]))[0])
            self._probabilities[event] = probability
        return probability

    def decide(self, event: Event) -> VetoDecision:
        """An event the model cannot judge (readings out of range, a speed it does not know) is vetoed."""
        known = event in self.memory
        if self.scope == "trained":
            judged = event in self._trained
        elif self.scope == "known":
            judged = known
        else:
            judged = self._learnt_a_collision
        if not (judged or self.judge_all):
            return VetoDecision(False, float("nan"), known, judged=False)
        try:
            probability = self.probability(event)
        except ValueError:
            return VetoDecision(True, float("nan"), known, judged=False)
        veto = probability >= self.classifier.config.risk
        if veto and self.budget >= 1.0 and not (known and self.memory.outcomes(event)[COLLISION]):
            return VetoDecision(False, probability, known, tested=True)
        return VetoDecision(veto, probability, known)

    def decide_every_speed(self, event: Event) -> tuple:
        """The decision on the event's window at each speed (``SPEEDS``), as ``decide`` gives it."""
        return tuple(self.decide(at_speed(event, speed)) for speed in SPEEDS)


def allowed_actions(veto: bool) -> tuple:
    return ROTATIONS if veto else ALL_ACTIONS


def choose_action(veto: bool, rng: np.random.Generator) -> Action:
    """Uniformly among the actions the veto allows."""
    actions = allowed_actions(veto)
    return actions[int(rng.integers(len(actions)))]
