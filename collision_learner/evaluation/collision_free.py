"""The collision-free bar that means the same for every agent: its check walks against its own ideal's.

An agent is a walker whose decisions are a table over the test events:
- a vetoing walker (the self-learning method) draws uniformly among the actions its veto allows;
- a greedy walker (an RL policy) takes its greedy action, but a random rotation on a quarter of the steps,
  so that a deterministic policy does not replay one path.
Its ideal is the same walker with the ground truth in place of its answer to "is forward safe here?": the
true veto, or forward exactly where forward is safe (the agent's own rotation kept elsewhere). Both walk in
the same random stream, so an agent that is right on every event it meets makes exactly its ideal's walk,
and the bar asks every agent for the same: no collision, and at least 90% of the forward moves its ideal
makes. A fixed forward share instead asks a random walker for more than even a perfect veto gives it
(docs/peers.md).
"""

from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from collision_learner.core.events import all_events, true_labels
from collision_learner.core.policy import choose_action
from collision_learner.core.self_learning import WalkReport, walk
from uav_grid_sim.motion import ROTATIONS, SPEEDS, Action
from uav_grid_sim.runs import ReadingWindow, start_run
from uav_grid_sim.sensor import range_table
from uav_grid_sim.world import World

CHECK_STEPS = 10_000
FORWARD_KEPT = 0.9             # of the ideal's forward moves
RANDOM_ROTATION_SHARE = 0.25
VETOING, GREEDY = "vetoing", "greedy"


@dataclass(frozen=True, eq=False)     # a table is an array: compared by identity
class Walker:
    kind: str              # VETOING: table holds the veto per test event; GREEDY: the greedy action
    table: np.ndarray

    @property
    def forward(self) -> np.ndarray:
        """Where the walker's own choice, left to itself, would be to go forward."""
        return ~self.table.astype(bool) if self.kind == VETOING else self.table == Action.FORWARD

    def ideal(self, safe: np.ndarray) -> "Walker":
        if self.kind == VETOING:
            return Walker(VETOING, ~safe)
        rotation = np.where(self.table == Action.FORWARD, Action.ROTATE_LEFT, self.table)
        return Walker(GREEDY, np.where(safe, Action.FORWARD, rotation))

    def decider(self, row_of: dict, visited: set):
        """``decide(event, rng)`` for ``self_learning.walk``, noting the rows of the events it decides on."""
        table = self.table.tolist()
        if self.kind == VETOING:
            def decide(event, rng):
                row = row_of[event]
                visited.add(row)
                return choose_action(table[row], rng)
        else:
            def greedy(event):
                row = row_of[event]
                visited.add(row)
                return Action(table[row])
            decide = greedy_decider(greedy)
        return decide


def greedy_decider(choose):
    """``decide(event, rng)`` for ``self_learning.walk``: the greedy walker, ``choose(event)`` (its greedy action)
    but a random rotation on a quarter of the steps."""
    def decide(event, rng):
        if rng.random() < RANDOM_ROTATION_SHARE:
            return ROTATIONS[int(rng.integers(len(ROTATIONS)))]
        return choose(event)
    return decide


@dataclass(frozen=True)
class SpeedCheck:
    agent: WalkReport
    ideal: Optional[WalkReport]     # None when the agent collided: no need to walk the ideal

    @property
    def forward_kept(self) -> float:
        """The agent's forward moves over its ideal's; 0 after a collision."""
        if self.agent.collisions or self.ideal is None:
            return 0.0
        return self.agent.forward_moves / self.ideal.forward_moves if self.ideal.forward_moves else 1.0

    @property
    def passed(self) -> bool:
        return not self.agent.collisions and self.forward_kept >= FORWARD_KEPT


@dataclass(frozen=True)
class Verdict:
    speeds: tuple        # SpeedCheck per speed walked; the check stops at the first speed that fails

    @property
    def collision_free(self) -> bool:
        return len(self.speeds) == len(SPEEDS) and all(check.passed for check in self.speeds)

    @property
    def forward_kept(self) -> float:
        return min(check.forward_kept for check in self.speeds)


class CollisionFreeCheck:
    """The bar on one map for one run, and the agent's wrong decisions on the test events and the map's events.

    Every check of a run walks in the same random streams, ``(seed, speed)``, so a walk whose decisions are
    unchanged on the events it met is the same walk: it is reused rather than walked again."""

    def __init__(self, world: World, window_length: int, seed: int, steps: int = CHECK_STEPS):
        self.world, self.window_length, self.seed, self.steps = world, window_length, seed, steps
        self.events = all_events(window_length, world.max_range)
        self.keys = list(map(tuple, self.events.tolist()))
        self.row_of = {key: row for row, key in enumerate(self.keys)}
        self.safe = ~true_labels(self.events).astype(bool)
        on_map = set(map(tuple, events_on_map(world, window_length).tolist()))
        self.on_map = np.array([key in on_map for key in self.keys])
        self._walks = {}     # (role, kind, speed) -> (rows met, the table on them, WalkReport)

    def wrong(self, agent: Walker) -> tuple:
        """(wrong on all test events, wrong on the map's events): forward decided where it collides, or not
        decided where it is safe."""
        wrong = agent.forward != self.safe
        return int(wrong.sum()), int((wrong & self.on_map).sum())

    def check(self, agent: Walker) -> Verdict:
        agent_walks = []
        for speed in SPEEDS:                # the agent first: one collision settles it, with no ideal to walk
            agent_walks.append(self._walk("agent", agent, speed))
            if agent_walks[-1].collisions:
                return Verdict((SpeedCheck(agent_walks[-1], None),))
        ideal, speeds = agent.ideal(self.safe), []
        for agent_walk in agent_walks:
            speeds.append(SpeedCheck(agent_walk, self._walk("ideal", ideal, agent_walk.speed)))
            if not speeds[-1].passed:
                break
        return Verdict(tuple(speeds))

    def _walk(self, role: str, walker: Walker, speed: int) -> WalkReport:
        key = (role, walker.kind, speed)     # the kind too: a veto of False and a left turn are both 0
        known = self._walks.get(key)
        if known is not None and np.array_equal(walker.table[known[0]], known[1]):
            return known[2]
        visited = set()
        report = walk(self.world, self.window_length, speed, self.steps, walker.decider(self.row_of, visited),
                      np.random.default_rng([self.seed, speed]), max_collisions=1 if role == "agent" else None)
        rows = np.fromiter(visited, dtype=np.int64)
        self._walks[key] = (rows, walker.table[rows].copy(), report)
        return report


def events_on_map(world: World, window_length: int) -> np.ndarray:
    """Every event some walk from the start meets, at each speed (the limit of a long random walk): a search
    over (pose, window), since the readings depend only on the pose."""
    readings = range_table(world.grid, world.max_range)
    met = set()
    for speed in SPEEDS:
        window = ReadingWindow(window_length)
        start_run(world, window, speed)         # as every run starts: a reset and a full turn
        first = (world.pose, window.event(speed)[:-1])
        seen, frontier = {first}, deque([first])
        while frontier:
            pose, window = frontier.popleft()
            met.add((*window, speed))
            turns = tuple(pose.rotated(turn) for turn in ROTATIONS)
            successors = (*turns, pose.advanced(speed)) if window[-1] > speed else turns   # else forward collides
            for after in successors:
                state = (after, (*window[1:], int(readings[after.heading, after.y, after.x])))
                if state not in seen:
                    seen.add(state)
                    frontier.append(state)
    return np.array(sorted(met), dtype=np.int64)
