"""The paper's self-learning loop in one process: gather events by random walk, learn from every collision.

One step: the window of readings and the speed form an event -> the veto judges it (only known events
while gathering) -> an action is drawn among the allowed ones -> the world steps -> a forward move
labels the event with its outcome -> memory stores it -> a collision triggers training on all of
memory, a reset to the start pose and the next speed of the schedule 1 -> 2 -> 3 -> 1.
"""

from dataclasses import asdict, dataclass
from typing import Optional

import numpy as np

from collision_learner.core.classifier import CollisionClassifier
from collision_learner.core.learner import LearnerCore, iteration_of
from collision_learner.core.memory import EventMemory
from collision_learner.core.model import ModelConfig
from collision_learner.core.policy import TEST_BUDGET, VETO_SCOPE, SafetyVeto, VetoDecision, choose_action
from collision_learner.core.training import TrainingConfig
from uav_grid_sim.motion import HEADING_COUNT, Action
from uav_grid_sim.runs import ReadingWindow, start_run
from uav_grid_sim.sensor import sensors_text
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


@dataclass
class _Uav:
    """One UAV of the fleet in this process: its world, its walk's random stream and where its run stands."""
    world: World
    rng: np.random.Generator
    step: int = 0                  # its world's step counter, as grid_sim's: every action and every reset
    run_moves: int = 0             # moves of its current run
    starting: bool = True          # its next move is a run's start: a reset
    decision: Optional[VetoDecision] = None


class SelfLearner(LearnerCore):
    """The learner core walking a fleet of ``World``s in this process (one world: the paper's loop). Each step
    reaches the core as it reaches the learner node (a step number, the reading, the pose), so both label and
    judge through the same code.

    The fleet moves in rounds, as the stack's does over ROS: every UAV makes one move (a reset that starts a
    run, one of the run's eight filling turns, or the walk's pick), then the core takes what came back in UAV
    order: the collisions first, one training phase for them all, then the steps, judged by the model that phase
    left. UAV ``i`` walks with the random stream ``seed + i``, as the stack's ``random_walk`` of ``uav<i>``."""

    def __init__(self, worlds, model_config: ModelConfig = ModelConfig(),
                 training_config: TrainingConfig = TrainingConfig(), seed: int = 0,
                 max_moves_per_collision: int = DEFAULT_MAX_MOVES_PER_COLLISION, veto_scope: str = VETO_SCOPE.default,
                 test_budget: float = TEST_BUDGET.default):
        """``worlds``: a ``World``, or one per UAV (the same map each, or maps of their own); ``veto_scope`` and
        ``test_budget``: the veto's (``policy.SafetyVeto``)."""
        worlds = [worlds] if isinstance(worlds, World) else list(worlds)
        for world in worlds:
            if world.sensors != model_config.sensor_list:
                raise ValueError(f"the world's sensors ({sensors_text(world.sensors)}) differ from the model's "
                                 f"({sensors_text(model_config.sensor_list)})")
        super().__init__(model_config, training_config, seed, veto_scope, uavs=len(worlds), test_budget=test_budget)
        self.fleet = [_Uav(world, np.random.default_rng(seed + i)) for i, world in enumerate(worlds)]
        self.max_moves_per_collision = max_moves_per_collision
        self.moves = 0           # actions taken by the whole fleet, as Fig. 3 counts them (filling turns included)
        self.view = None         # a rerun_view.RunView, or anything with its methods, to watch UAV 0

    def run_state(self) -> dict:
        return {**super().run_state(), "moves": self.moves,
                "uavs": [{"step": uav.step, "rng": uav.rng.bit_generator.state} for uav in self.fleet]}

    def restore_run(self, run: dict) -> None:
        """Every UAV starts a new run (one UAV's run ends at each collision anyway; a fleet's others start over)."""
        super().restore_run(run)
        self.moves = run["moves"]
        for uav, state in zip(self.fleet, run["uavs"]):
            uav.step, uav.starting, uav.rng.bit_generator.state = state["step"], True, state["rng"]

    def learn_next_collision(self) -> Optional[CollisionRecord]:
        """One UAV's: walk until a collision and learn it; None if none came within max_moves_per_collision
        moves."""
        if len(self.fleet) != 1:
            raise ValueError(f"a fleet of {len(self.fleet)} learns round by round: call learn_next_round")
        records = self.learn_next_round()
        return records[0] if records else None

    def learn_next_round(self) -> list:
        """Walk round by round until one with collisions, and learn them in one phase; their records, in UAV
        order (none if no collision came within max_moves_per_collision moves of the fleet)."""
        moves = 0
        while moves < self.max_moves_per_collision:
            collided, stepped = [], []
            for index, uav in enumerate(self.fleet):
                if uav.starting:
                    self._start_run(index, uav)
                    stepped.append((index, uav, None))
                    continue
                if uav.run_moves < HEADING_COUNT:
                    action = Action.ROTATE_LEFT
                else:                           # no decision (a window not yet full) forbids forward
                    action = choose_action(uav.decision is None or uav.decision.veto, uav.rng)
                result = uav.world.step(action)
                uav.run_moves += 1
                moves += 1
                self.moves += 1
                uav.step += 1
                (collided if result.collided else stepped).append((index, uav, result))
            records = self._learn(collided) if collided else []
            for index, uav, result in stepped:
                uav.decision = self.observe(uav.step, uav.world.readings, uav.world.pose, uav=index)
                if index == 0 and self.view is not None and result is not None:
                    self.view.step(self.moves, result.pose, result.readings,
                                   uav.decision.probability if uav.decision is not None else float("nan"),
                                   uav.world.mover_cells)
            if records:
                return records
        return []

    def _start_run(self, index: int, uav: _Uav) -> None:
        """A reset: the start follows no step, so a new window begins."""
        if index == 0 and self.view is not None:
            self.view.reset(self.moves)
        uav.world.reset()
        uav.world.set_speed(self.speed(index))
        uav.step += 1
        uav.run_moves, uav.starting = 0, False

    def _learn(self, collided: list) -> list:
        """The round's collisions, labelled in UAV order, then one training phase on them all."""
        stored = []
        for index, uav, result in collided:
            speed = self.speed(index)
            event = self.collided(uav.step, uav=index)
            uav.starting = True
            stored.append((speed, event, result.pose))
            if index == 0 and self.view is not None:
                self.view.collision(self.moves, result.pose, speed, event)
        if self.view is not None:
            self.view.training(self.moves, started=True)
        first = self.collisions + 1
        report = self.learn()
        records = [CollisionRecord(
            collision=first + k, iteration=iteration_of(first + k), speed=speed, moves=self.moves, event=event,
            pose=(pose.x, pose.y, pose.heading), safe_events=self.memory.safe_count,
            collision_events=self.memory.collision_count, training=asdict(report), metrics=self.metrics.summary())
            for k, (speed, event, pose) in enumerate(stored)]
        if self.view is not None:
            self.view.training(self.moves, started=False, summary=f"{report.epochs} epochs, loss {report.loss:.4f}")
            self.view.learnt(self.iteration, self.moves, records[-1].metrics, report.loss, report.seconds,
                             self.memory.safe_count, self.memory.collision_count, self.moves,
                             self.memory.contradicted_count, self.tests_made, self.tests_collided)
        return records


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
         max_collisions: Optional[int] = None) -> WalkReport:
    """About ``steps`` moves from the start at ``speed``, ``decide(event, rng)`` choosing each action; a
    collision restarts the run, and the ``max_collisions``-th ends the walk."""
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
            if collisions == max_collisions:
                break
            taken += start_run(world, window, speed)
        else:
            window.push(result.readings)
    return WalkReport(speed, taken, forward_moves, collisions)


def judging_decider(classifier: CollisionClassifier, precomputed: np.ndarray = None, judged: list = None):
    """``decide(event, rng)`` for ``walk``: the veto applied to every event, known or not, and a draw among the
    actions it allows. ``precomputed`` events (e.g. the all-events test set) are judged in one batch up front; each
    decision's probability is added to ``judged`` when given."""
    veto = SafetyVeto(classifier, EventMemory(), judge_all=True)
    if precomputed is not None:
        veto.precompute(precomputed)

    def decide(event, rng):
        decision = veto.decide(event)
        if judged is not None:
            judged.append(decision.probability)
        return choose_action(decision.veto, rng)
    return decide


def evaluation_walk(world: World, classifier: CollisionClassifier, steps: int, speed: int,
                    seed: int, precomputed: np.ndarray = None) -> WalkReport:
    """A random walk with the veto applied to every window, known or not; a collision restarts the run."""
    return walk(world, classifier.config.window_length, speed, steps, judging_decider(classifier, precomputed),
                np.random.default_rng(seed))
