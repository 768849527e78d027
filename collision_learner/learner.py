"""The learner core: what the paper's learner owns, whoever feeds it the world's steps.

It labels each step through ``EventLabeller``, answers "may the UAV move forward?" with ``SafetyVeto``, trains
on the whole memory after each collision, evaluates on the all-events test set, keeps the speed schedule and
writes and resumes its checkpoint. ``self_learning.SelfLearner`` is this core plus the in-process walk; the
``learner`` node is this core plus topics and a training thread.
"""

from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Optional

from collision_learner.checkpoint import FILE_NAME, CheckpointError, read_checkpoint, restore, write_checkpoint
from collision_learner.classifier import CollisionClassifier
from collision_learner.events import Event, all_events, true_labels
from collision_learner.labelling import EventLabeller
from collision_learner.memory import EventMemory, save_memory
from collision_learner.metrics import Metrics
from collision_learner.model import ModelConfig
from collision_learner.policy import SafetyVeto, VetoDecision
from collision_learner.training import Trainer, TrainingConfig, TrainingReport
from uav_grid_sim.motion import SPEEDS, Pose
from uav_grid_sim.runs import speed_for_run


def iteration_of(collision_number: int) -> int:
    """One iteration is one collision learnt at each speed; collision numbers start at 1."""
    return (collision_number - 1) // len(SPEEDS) + 1


class LearnerCore:
    def __init__(self, model_config: ModelConfig = ModelConfig(), training_config: TrainingConfig = TrainingConfig(),
                 seed: int = 0, veto_scope: str = "trained"):
        """``veto_scope``: which events the veto judges while gathering (``policy.SafetyVeto``)."""
        self.classifier = CollisionClassifier(model_config, seed)
        self.trainer = Trainer(self.classifier.network, training_config, seed)
        self.memory = EventMemory()
        self.veto = SafetyVeto(self.classifier, self.memory, scope=veto_scope)
        self.labeller = EventLabeller(model_config.window_length, self.memory)
        self.test_events = all_events(model_config.window_length, model_config.max_range)
        self.test_labels = true_labels(self.test_events)
        self.collisions = 0          # collisions learnt; the speed schedule follows them
        self.metrics: Optional[Metrics] = None              # on the test set, after the last training phase
        self.last_report: Optional[TrainingReport] = None

    @property
    def speed(self) -> int:
        """The speed of the current run: one run per collision learnt, 1 -> 2 -> 3 -> 1."""
        return speed_for_run(self.collisions)

    @property
    def iteration(self) -> int:
        """The iteration of the last collision learnt; 0 before the first."""
        return iteration_of(self.collisions) if self.collisions else 0

    def evaluate(self) -> Metrics:
        return Metrics.of(self.classifier.predict(self.test_events), self.test_labels)

    def set_threshold(self, threshold: float) -> None:
        """A new decision threshold: the veto and the metrics follow it at once; the network is unchanged."""
        self.classifier.config = replace(self.classifier.config, threshold=threshold)
        if self.metrics is not None:
            self.metrics = self.evaluate()

    def observe(self, number: int, reading: int, pose: Pose, judging: bool = True) -> Optional[VetoDecision]:
        """Step ``number`` of the world: labels the previous forward move if it arrived, and returns the veto's
        decision on this step's event (None while the window fills, or when not ``judging``). A reading the
        model cannot take is refused with a ValueError, and nothing of it is stored."""
        max_range = self.classifier.config.max_range
        if not 1 <= reading <= max_range:
            raise ValueError(f"a reading of {reading} cells is outside 1..{max_range}: does the sensor's max_range "
                             f"match the learner's?")
        event = self.labeller.step(number, reading, pose, self.speed, judging)
        return self.veto.decide(event) if event is not None else None

    def collided(self, number: int, pose: Pose = None, speed: int = None) -> Optional[Event]:
        """A collision at step ``number`` (where the UAV stayed, at which speed): the event it labels, or None
        if it fits no known event."""
        return self.labeller.collision(number, pose, speed)

    def learn(self, after_collision: bool = True, lock=None) -> TrainingReport:
        """A training phase on the whole memory, then the test-set metrics; a phase after a collision counts it.

        ``lock`` guards memory, veto and counters against a caller's other threads; training runs outside it."""
        lock = lock or nullcontext()
        with lock:
            events, labels = self.memory.arrays()
        report = self.trainer.train(events, labels)
        metrics = self.evaluate()
        with lock:
            self.last_report, self.metrics = report, metrics
            self.veto.model_changed()
            if after_collision:
                self.collisions += 1
        return report

    def run_state(self) -> dict:
        """What a resumed learner needs beyond trainer and memory."""
        return {"collisions": self.collisions}

    def restore_run(self, run: dict) -> None:
        self.collisions = int(run["collisions"])

    def save_checkpoint(self, folder) -> Path:
        return write_checkpoint(folder, self.trainer, self.memory, self.run_state())

    def resume(self, folder) -> bool:
        """Loads ``folder``'s checkpoint into this fresh core; False when there is none. A bad one raises
        ``CheckpointError`` before anything is loaded."""
        state = read_checkpoint(folder)
        if state is None:
            return False
        try:
            run = restore(state, self.trainer, self.memory)
        except (RuntimeError, KeyError, ValueError) as error:      # weights of another shape, a foreign memory
            raise CheckpointError(f"{Path(folder) / FILE_NAME} was written by a learner of other settings "
                                  f"({str(error).splitlines()[0]}); start with those settings, or start over "
                                  f"(fresh:=true, stack --fresh)") from None
        self.restore_run(run)
        self.veto.model_changed()
        self.metrics = self.evaluate()
        return True

    def export(self, folder) -> None:
        """``model.pt`` and ``memory.npz`` in ``folder`` (``load_classifier``, ``load_memory`` read them)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.classifier.save(folder / "model.pt")
        save_memory(self.memory, folder / "memory.npz")
