"""``ShieldLearner``: the learner core fed by an agent's own steps instead of a random walk (no Gymnasium here;
``shield.LearnedShield`` is its adapter). It judges each forward move before it is made, stores the outcome of
each one that is made, trains on the whole memory after every collision and, with a checkpoint folder, writes
its checkpoint after every phase and resumes from it."""

from pathlib import Path
from typing import Optional

from collision_learner.events import Event
from collision_learner.learner import LearnerCore
from collision_learner.model import ModelConfig
from collision_learner.policy import VetoDecision
from collision_learner.training import TrainingConfig, TrainingReport


class ShieldLearner(LearnerCore):
    def __init__(self, model_config: ModelConfig = ModelConfig(), training_config: TrainingConfig = TrainingConfig(),
                 seed: int = 0, checkpoint_dir=None, judge_unseen: bool = True):
        """``judge_unseen``: once trained, judge the events it was not trained on too, trusting the network to
        generalise (False: explore them, as the learner's walk does; an agent that roams meets far more events
        than a random walk does, and would collide once on each: docs/shield.md)."""
        super().__init__(model_config, training_config, seed)
        self.checkpoint_dir = Path(checkpoint_dir) if checkpoint_dir is not None else None
        self.judge_unseen = judge_unseen
        self.forward_moves = 0          # forward moves made and stored, collisions among them
        if self.checkpoint_dir is not None:
            self.resume(self.checkpoint_dir, start_over="another checkpoint_dir, or none")
            self._judge_once_trained()

    def _judge_once_trained(self) -> None:
        self.veto.judge_all = self.judge_unseen and self.collisions > 0

    def judge(self, event: Event) -> VetoDecision:
        """May the agent move forward from ``event`` (its readings, then its speed, as ints)? Unless
        ``judge_unseen``, events the model was not trained on are explored, as the learner's walk explores them:
        that is how the shield meets its collisions."""
        return self.veto.decide(event)

    def guess(self, event: Event) -> float:
        """The model's answer for an event it does not judge (nan where it cannot take the event)."""
        try:
            return self.veto.probability(event)
        except ValueError:
            return float("nan")

    def moved_forward(self, event: Event, collided: bool) -> Optional[TrainingReport]:
        """A forward move made from ``event`` and its outcome; after a collision, the training phase's report."""
        self.forward_moves += 1
        self.forward_outcome(event, collided)
        if not collided:
            return None
        report = self.learn()
        self._judge_once_trained()
        self.save()
        return report

    def save(self) -> None:
        """The checkpoint now, with the outcomes stored since the last phase (it is written after each phase)."""
        if self.checkpoint_dir is not None:
            self.save_checkpoint(self.checkpoint_dir)

    def run_state(self) -> dict:
        return {**super().run_state(), "forward_moves": self.forward_moves}

    def restore_run(self, run: dict) -> None:
        super().restore_run(run)
        self.forward_moves = int(run.get("forward_moves", 0))
