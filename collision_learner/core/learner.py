"""The learner core: what the paper's learner owns, whoever feeds it the world's steps.

It labels each step through ``EventLabeller``, answers "may the UAV move forward?" with ``SafetyVeto``, trains
on the whole memory after each collision, evaluates on the all-events test set, keeps the speed schedule and
writes and resumes its checkpoint. ``self_learning.SelfLearner`` is this core plus the in-process walk; the
``learner`` node is this core plus topics and a training thread.

A fleet shares one core: one memory and one model, and for each UAV its own labeller (its run's window) and
its own speed schedule. UAV ``i`` flies its runs at speeds 1 -> 2 -> 3 starting ``i`` places on, so a fleet
meets every speed from the start; the fleet's iterations count its collisions, three to an iteration, as one
UAV's do.
"""

from contextlib import nullcontext
from dataclasses import replace
from pathlib import Path
from typing import Optional

from collision_learner.core.checkpoint import FILE_NAME, CheckpointError, read_checkpoint, restore, write_checkpoint
from collision_learner.core.classifier import CollisionClassifier
from collision_learner.core.events import COLLISION, SAFE, Event, at_speed, test_events, tests_every_event, true_labels
from collision_learner.core.labelling import EventLabeller
from collision_learner.core.memory import EventMemory, save_memory
from collision_learner.core.metrics import Metrics
from collision_learner.core.model import ModelConfig
from collision_learner.core.policy import TEST_BUDGET, SafetyVeto, VetoDecision
from collision_learner.core.training import Trainer, TrainingConfig, TrainingReport
from uav_grid_sim.motion import SPEEDS, Pose
from uav_grid_sim.runs import speed_for_run


def iteration_of(collision_number: int) -> int:
    """One iteration is one collision learnt at each speed; collision numbers start at 1."""
    return (collision_number - 1) // len(SPEEDS) + 1


class LearnerCore:
    def __init__(self, model_config: ModelConfig = ModelConfig(), training_config: TrainingConfig = TrainingConfig(),
                 seed: int = 0, veto_scope: str = "trained", uavs: int = 1, test_budget: float = TEST_BUDGET.default):
        """``veto_scope``: which events the veto judges while gathering, ``test_budget``: the collisions per 1,000
        steps it may spend testing its vetoes (``policy.SafetyVeto``); ``uavs``: the fleet's size."""
        if uavs < 1:
            raise ValueError(f"a fleet has at least 1 UAV, got {uavs}")
        self.classifier = CollisionClassifier(model_config, seed)
        self.trainer = Trainer(self.classifier.network, training_config, seed)
        self.memory = EventMemory()
        self.veto = SafetyVeto(self.classifier, self.memory, scope=veto_scope, test_budget=test_budget)
        self.tests = [set() for _ in range(uavs)]   # per UAV: the events its last step's vetoes let through as tests
        self.tests_safe = self.tests_collided = 0    # forward moves made on a test, by outcome
        self.labellers = [EventLabeller(model_config.window_length, self.memory) for _ in range(uavs)]
        self.test_events = test_events(model_config.window_length, model_config.ranges)
        self.test_labels = true_labels(self.test_events, len(model_config.ranges), model_config.forward)
        self.collisions = 0          # collisions learnt by the fleet
        self.runs = [0] * uavs       # collisions learnt by each UAV: its speed schedule follows them
        self._unlearnt = []          # UAVs whose collision is stored but not yet trained on
        self.metrics: Optional[Metrics] = None              # on the test set, after the last training phase
        self.last_report: Optional[TrainingReport] = None

    def speed(self, uav: int = 0) -> int:
        """The speed of UAV ``uav``'s current run: one run per collision it learnt, 1 -> 2 -> 3 -> 1."""
        return speed_for_run(self.runs[uav] + uav)

    @property
    def iteration(self) -> int:
        """The iteration of the last collision learnt; 0 before the first."""
        return iteration_of(self.collisions) if self.collisions else 0

    def evaluate(self) -> Metrics:
        config = self.classifier.config
        every = tests_every_event(config.window_length, config.ranges)
        predicted = self.classifier.predict_all_events() if every else self.classifier.predict(self.test_events)
        return Metrics.of(predicted, self.test_labels)

    @property
    def tests_made(self) -> int:
        """Forward moves made on a veto let through as a test."""
        return self.tests_safe + self.tests_collided

    def describe(self) -> str:
        """What the learner chose (its window from its sensors) and how its veto works: for its log."""
        steps, sensors = self.classifier.config.window_length, len(self.classifier.config.sensor_list)
        return (f"events of {'1 step' if steps == 1 else f'{steps} steps'} of readings from "
                f"{'1 sensor' if sensors == 1 else f'{sensors} sensors'}; {self.veto.describe()}")

    def set_risk(self, risk: float) -> None:
        """A new risk level: the veto and the metrics follow it at once; the network is unchanged."""
        self.classifier.config = replace(self.classifier.config, risk=risk)
        if self.metrics is not None:
            self.metrics = self.evaluate()

    def observe(self, number: int, readings: tuple, pose: Pose, judging: bool = True,
                uav: int = 0) -> Optional[VetoDecision]:
        """Step ``number`` of UAV ``uav``'s world (``readings``: one per sensor): labels the previous forward move if
        it arrived, and returns the veto's decision on this step's event (None when not
        ``judging``). Readings the model cannot take are refused with a ValueError, and nothing of them is stored."""
        sensors = self.classifier.config.sensor_list
        if len(readings) != len(sensors):
            raise ValueError(f"a step of {len(readings)} readings, but the learner's sensors are {len(sensors)}: do "
                             f"the world's sensors match the learner's?")
        for reading, sensor in zip(readings, sensors):
            if not 1 <= reading <= sensor.max_range:
                raise ValueError(f"a reading of {reading} cells is outside 1..{sensor.max_range}: does the sensor's "
                                 f"max_range match the learner's?")
        labeller = self.labellers[uav]
        event = labeller.step(number, readings, pose, self.speed(uav), judging)
        if labeller.moved_safely in self.tests[uav]:
            self.tests_safe += 1
        self.tests[uav].clear()
        self.veto.step()
        return self._noted(uav, event, self.veto.decide(event)) if event is not None else None

    def _noted(self, uav: int, event: Event, decision: VetoDecision) -> VetoDecision:
        """The decision, its event kept when it is a test, so that its outcome is counted."""
        if decision.tested:
            self.tests[uav].add(event)
        return decision

    def decide_every_speed(self, uav: int = 0) -> tuple:
        """The veto's decision on UAV ``uav``'s last event's window at every speed 1, 2, 3; () with no event."""
        event = self.labellers[uav].last_event
        if event is None:
            return ()
        return tuple(self._noted(uav, at_speed(event, speed), decision)
                     for speed, decision in zip(SPEEDS, self.veto.decide_every_speed(event)))

    def collided(self, number: int, pose: Pose = None, speed: int = None, uav: int = 0) -> Optional[Event]:
        """A collision of UAV ``uav`` at step ``number`` (where it stayed, at which speed): the event it labels,
        or None if it fits no known event. The next training phase counts it."""
        event = self.labellers[uav].collision(number, pose, speed)
        if event is not None:
            self._unlearnt.append(uav)
            self._test_outcome(uav, event, collided=True)
        return event

    def _test_outcome(self, uav: int, event: Event, collided: bool) -> None:
        if event in self.tests[uav]:
            self._count_test(collided)
        self.tests[uav].clear()

    def _count_test(self, collided: bool) -> None:
        if collided:
            self.tests_collided += 1
            self.veto.test_collided()
        else:
            self.tests_safe += 1

    def forward_outcome(self, event: Event, collided: bool, uav: int = 0) -> None:
        """A forward move's outcome from ``event``, told whole by the caller rather than labelled from a stream of
        readings and poses (``shield``: an environment's step); a collision counts toward the next phase."""
        self.memory.store(event, COLLISION if collided else SAFE)
        self._test_outcome(uav, event, collided)
        if collided:
            self._unlearnt.append(uav)

    def learn(self, lock=None) -> TrainingReport:
        """A training phase on the whole memory, then the test-set metrics; it counts the collisions stored
        since the last phase (none for a retraining).

        ``lock`` guards memory, veto and counters against a caller's other threads; training runs outside it."""
        lock = lock or nullcontext()
        with lock:
            events, targets = self.memory.collision_frequencies()
        report = self.trainer.train(events, targets)
        metrics = self.evaluate()
        with lock:
            self.last_report, self.metrics = report, metrics
            self.classifier.class_weight = report.class_weight
            self.veto.model_changed()
            for uav in self._unlearnt:
                self.runs[uav] += 1
            self.collisions += len(self._unlearnt)
            self._unlearnt.clear()
        return report

    def run_state(self) -> dict:
        """What a resumed learner needs beyond trainer and memory."""
        return {"collisions": self.collisions, "runs": list(self.runs), "class_weight": self.classifier.class_weight}

    def restore_run(self, run: dict) -> None:
        runs = [int(count) for count in run.get("runs", [run["collisions"]])]   # older checkpoints: one UAV
        if len(runs) != len(self.runs):
            raise ValueError(f"the checkpoint is of a fleet of {len(runs)} UAVs, not {len(self.runs)}")
        self.collisions, self.runs = int(run["collisions"]), runs
        self.classifier.class_weight = float(run.get("class_weight", 1.0))

    def save_checkpoint(self, folder) -> Path:
        return write_checkpoint(folder, self.trainer, self.memory, self.run_state())

    def resume(self, folder, start_over: str = "fresh:=true, stack --fresh") -> bool:
        """Loads ``folder``'s checkpoint into this fresh core; False when there is none. A bad one raises
        ``CheckpointError`` saying how to start over (``start_over``); the core is then not to be used."""
        state = read_checkpoint(folder)
        if state is None:
            return False
        try:
            self.restore_run(restore(state, self.trainer, self.memory))
            self.veto.model_changed()       # events of another width (other sensors) fail only here
        except (RuntimeError, KeyError, ValueError) as error:   # weights of another shape, a foreign memory, fleet
            raise CheckpointError(f"{Path(folder) / FILE_NAME} was written by a learner of other settings "
                                  f"({str(error).splitlines()[0]}); start with those settings, or start over "
                                  f"({start_over})") from None
        self.metrics = self.evaluate()
        return True

    def export(self, folder) -> None:
        """``model.pt`` and ``memory.npz`` in ``folder`` (``load_classifier``, ``load_memory`` read them)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        self.classifier.save(folder / "model.pt")
        save_memory(self.memory, folder / "memory.npz")
