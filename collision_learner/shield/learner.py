"""``ShieldLearner``: the learner core fed by an agent's own steps instead of a random walk (no Gymnasium here;
``shield.LearnedShield`` is its adapter). It judges each forward move before it is made, stores the outcome of
each one that is made, trains on the whole memory after every collision (and as memory grows) and, with a
checkpoint folder, writes its checkpoint after every phase and resumes from it."""

from pathlib import Path
from typing import Optional

from collision_learner.core.events import Event
from collision_learner.core.learner import LearnerCore
from collision_learner.core.model import ModelConfig
from collision_learner.core.policy import TEST_BUDGET, VetoDecision
from collision_learner.core.training import TrainingConfig, TrainingReport

RETRAIN_GROWTH = 2.0


class ShieldLearner(LearnerCore):
    def __init__(self, model_config: ModelConfig = ModelConfig(), training_config: TrainingConfig = TrainingConfig(),
                 seed: int = 0, checkpoint_dir=None, veto_scope: str = "all",
                 retrain_growth: Optional[float] = RETRAIN_GROWTH, test_budget: float = TEST_BUDGET.default):
        """``veto_scope``: "all" judges, once trained, the events it was not trained on too, trusting the network to
        generalise ("trained": explore them, as the learner's walk does; an agent that roams meets far more events
        than a random walk does, and would collide once on each: docs/shield.md).

        ``retrain_growth``: once it has collided, a training phase also whenever memory holds this many times the
        events it held at the last phase (None: after collisions only). A veto on an event never met is never
        put to the test, since the move is not made, so only training on the safe moves made since can mend it."""
        if retrain_growth is not None and not retrain_growth > 1:
            raise ValueError(f"retrain_growth must be more than 1 (or None: train after collisions only), "
                             f"got {retrain_growth!r}")
        super().__init__(model_config, training_config, seed, veto_scope, test_budget=test_budget)
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        self.retrain_growth = retrain_growth
        self.forward_moves = 0          # forward moves made and stored, collisions among them
        self.events_at_last_phase = 0
        if self.checkpoint_dir is not None:
            self.resume(self.checkpoint_dir, start_over="another checkpoint_dir, or none")

    @property
    def config(self) -> ModelConfig:
        return self.classifier.config

    def judge(self, event: Event, noted: bool = True) -> VetoDecision:
        """May the agent move forward from ``event`` (its readings, then its speed, as ints)? Events outside the
        veto's scope are explored, as the learner's walk explores them: that is how the shield meets its
        collisions. Each call is a step of the agent's: the veto's test budget grows with them. A test is
        ``noted`` until its outcome comes (not for a move the agent did not ask for)."""
        self.veto.step()
        decision = self.veto.decide(event)
        return self._noted(0, event, decision) if noted else decision

    def guess(self, event: Event) -> float:
        """The model's answer for an event it does not judge (nan where it cannot take the event)."""
        try:
            return self.veto.probability(event)
        except ValueError:
            return float("nan")

    def moved_forward(self, event: Event, collided: bool) -> Optional[TrainingReport]:
        """A forward move made from ``event`` and its outcome; the training phase's report after a collision, or once
        memory has grown by ``retrain_growth``."""
        return self.moves_made([(event, collided)])

    def moves_made(self, outcomes: list) -> Optional[TrainingReport]:
        """Judged moves made, as (event, collided) pairs, stored together: one training phase for them all
        (``moved_forward``'s)."""
        for event, collided in outcomes:
            self.forward_moves += 1
            self.forward_outcome(event, collided)
        if not (any(collided for _, collided in outcomes) or self._memory_grown()):
            return None
        report = self.learn()
        self.events_at_last_phase = len(self.memory)
        self.save()
        return report

    def _test_outcome(self, uav: int, event: Event, collided: bool) -> None:
        """A test's outcome may come steps later (``ShieldProtocol.horizon``): only its own event leaves the tests."""
        if event in self.tests[uav]:
            self.tests[uav].discard(event)
            self._count_test(collided)

    def _memory_grown(self) -> bool:
        return (self.retrain_growth is not None and self.collisions > 0
                and len(self.memory) >= self.retrain_growth * self.events_at_last_phase)

    def save(self) -> None:
        """The checkpoint now, with the outcomes stored since the last phase (it is written after each phase)."""
        if self.checkpoint_dir is not None:
            self.save_checkpoint(self.checkpoint_dir)

    def run_state(self) -> dict:
        return {**super().run_state(), "forward_moves": self.forward_moves,
                "events_at_last_phase": self.events_at_last_phase}

    def restore_run(self, run: dict) -> None:
        super().restore_run(run)
        self.forward_moves = int(run.get("forward_moves", 0))
        self.events_at_last_phase = int(run.get("events_at_last_phase", len(self.memory)))  # older: as if just now
