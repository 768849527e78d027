"""The paper's self-learning loop in one process: gather events by random walk, learn from every collision.

One step: the window of readings and the speed form an event -> the veto judges it (only known events
while gathering) -> an action is drawn among the allowed ones -> the world steps -> a forward move
labels the event with its outcome -> memory stores it -> a collision triggers training on all of
memory, a reset to the start pose and the next speed of the schedule 1 -> 2 -> 3 -> 1.
"""

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

from collision_learner.classifier import CollisionClassifier
from collision_learner.learner import LearnerCore
from collision_learner.memory import EventMemory
from collision_learner.model import ModelConfig
from collision_learner.policy import SafetyVeto, choose_action
from collision_learner.training import TrainingConfig
from uav_grid_sim.motion import HEADING_COUNT, Action
from uav_grid_sim.runs import ReadingWindow, start_run
from uav_grid_sim.world import World

DEFAULT_MAX_MOVES_PER_COLLISION = 500_000


@dataclass(frozen=True)
class CollisionRecord:
    collision: int           # 1-based, within the trial
    iteration: int
    speed: int
    moves: int               # cumulative moves of the trial (every action, the filling turns included)
    event: tuple             # (x1, ..., xn, speed) that collided
    pose: tuple              # (x, y, heading) where it collided
    safe_events: int         # memory after storing the collision
    collision_events: int
    training: dict           # TrainingReport fields
    metrics: dict            # Metrics.summary() on the all-events test set after training

    def to_dict(self) -> dict:
        return asdict(self)


class SelfLearner(LearnerCore):
    """The learner core walking a ``World`` in this process. Each step reaches the core as it reaches the
    learner node (a step number, the reading, the pose), so both label and judge through the same code."""

    def __init__(self, world: World, model_config: ModelConfig = ModelConfig(),
                 training_config: TrainingConfig = TrainingConfig(), seed: int = 0,
                 max_moves_per_collision: int = DEFAULT_MAX_MOVES_PER_COLLISION, veto_scope: str = "trained"):
        if world.max_range != model_config.max_range:
            raise ValueError(f"the world's max_range ({world.max_range}) differs from the model's "
                             f"({model_config.max_range})")
        super().__init__(model_config, training_config, seed, veto_scope)
        self.world = world
        self.rng = np.random.default_rng(seed)
        self.max_moves_per_collision = max_moves_per_collision
        self.moves = 0           # actions taken, as Fig. 3 counts them
        self.step = 0            # the world's step counter, as grid_sim's: every action and every reset
        self.view = None         # a rerun_view.RunView, or anything with its methods, to watch the run

    def run_state(self) -> dict:
        return {**super().run_state(), "moves": self.moves, "step": self.step, "rng": self.rng.bit_generator.state}

    def restore_run(self, run: dict) -> None:
        super().restore_run(run)
        self.moves, self.step, self.rng.bit_generator.state = run["moves"], run["step"], run["rng"]

    def _observe(self):
        self.step += 1
        return self.observe(self.step, self.world.reading(), self.world.pose)

    def learn_next_collision(self) -> Optional[CollisionRecord]:
        """Walk until a collision, learn it; None if none came within max_moves_per_collision moves. Each run
        starts with a reset and a full turn (``uav_grid_sim.runs.start_run`` in steps the core sees)."""
        speed = self.speed
        view, first_step = self.view, self.moves
        if view is not None:
            view.reset(first_step)
        self.world.reset()
        self.world.set_speed(speed)
        decision = self._observe()          # the start: it follows no step, so a new window begins
        run_moves = 0
        while run_moves < self.max_moves_per_collision:
            if run_moves < HEADING_COUNT:
                action = Action.ROTATE_LEFT
            else:                           # no decision (a window not yet full) forbids forward
                action = choose_action(decision is None or decision.veto, self.rng)
            result = self.world.step(action)
            run_moves += 1
            if result.collided:
                self.step += 1
                event = self.collided(self.step)
                self.moves += run_moves
                if view is not None:
                    view.collision(self.moves, result.pose, speed, event)
                return self._learn(event, result.pose, speed)
            decision = self._observe()
            if view is not None:
                view.step(first_step + run_moves, result.pose, result.reading,
                          decision.probability if decision is not None else float("nan"))
        self.moves += run_moves
        return None

    def _learn(self, event, pose, speed) -> CollisionRecord:
        if self.view is not None:
            self.view.training(self.moves, started=True)
        report = self.learn()
        record = CollisionRecord(
            collision=self.collisions, iteration=self.iteration, speed=speed, moves=self.moves,
            event=event, pose=(pose.x, pose.y, pose.heading), safe_events=self.memory.safe_count,
            collision_events=self.memory.collision_count, training=asdict(report),
            metrics=self.metrics.summary())
        if self.view is not None:
            self.view.training(self.moves, started=False, summary=f"{report.epochs} epochs, loss {report.loss:.4f}")
            self.view.learnt(record.iteration, self.moves, record.metrics, report.loss, report.seconds,
                             record.safe_events, record.collision_events, self.moves)
        return record


@dataclass(frozen=True)
class WalkReport:
    speed: int
    steps: int
    forward_moves: int
    collisions: int

    @property
    def forward_share(self) -> float:
        return self.forward_moves / self.steps if self.steps else 0.0


def walk(world: World, window_length: int, speed: int, steps: int, decide, rng: np.random.Generator,
         stop_at_collision: bool = False) -> WalkReport:
    """About ``steps`` moves from the start at ``speed``, ``decide(event, rng)`` choosing each action; a
    collision restarts the run, or ends the walk with ``stop_at_collision``."""
    window = ReadingWindow(window_length)
    taken = start_run(world, window, speed)
    forward_moves = collisions = 0
    while taken < steps:
        action = decide(window.event(speed), rng)
        result = world.step(action)
        taken += 1
        if action == Action.FORWARD:
            forward_moves += 1
        if result.collided:
            collisions += 1
            if stop_at_collision:
                break
            taken += start_run(world, window, speed)
        else:
            window.push(result.reading)
    return WalkReport(speed, taken, forward_moves, collisions)


def evaluation_walk(world: World, classifier: CollisionClassifier, steps: int, speed: int,
                    seed: int, precomputed: np.ndarray = None) -> WalkReport:
    """A random walk with the veto applied to every window, known or not; a collision restarts the run.

    ``precomputed`` events (e.g. the all-events test set) are judged in one batch up front."""
    veto = SafetyVeto(classifier, EventMemory(), judge_all=True)
    if precomputed is not None:
        veto.precompute(precomputed)
    return walk(world, classifier.config.window_length, speed, steps,
                lambda event, rng: choose_action(veto.decide(event).veto, rng), np.random.default_rng(seed))
