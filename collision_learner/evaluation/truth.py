"""What is right where an event does not decide its outcome: metrics the world's truth defines.

With movers or noise the all-events test set's labels (x_n <= s) no longer say what is right; the world does:
``World.collision_probability()`` is the exact probability that a forward move from the state it is in collides.
- The ideal veto is the random walker with that truth in place of the network: forward only when the true
  probability is at most ``risk``. Where the readings cannot tell what the truth knows, the readings' ideal is
  the fair yardstick: the same walker with, for each event, the truth's mean over the states that show it.
- An evaluation walks the learner's veto (judging every event) and the ideal veto 10,000 steps from each speed,
  each walk in the same random streams (the walk's and the world's), and compares collisions and forward moves.
- The learner is safe when its collisions are at most the ideal's plus 1 per 10,000 steps and it keeps at least
  90% of the ideal's forward moves (``collision_free``'s fair bar, for worlds where even the ideal collides).
- Calibration compares the network's probability with the truth on the states a walk meets.
"""

from dataclasses import dataclass
from typing import Optional

import numpy as np

from collision_learner.core.classifier import CollisionClassifier
from collision_learner.core.policy import choose_action
from collision_learner.core.self_learning import WalkReport, judging_decider, walk
from collision_learner.evaluation.collision_free import FORWARD_KEPT, greedy_decider
from uav_grid_sim.motion import SPEEDS, Action
from uav_grid_sim.world import World

EVALUATION_STEPS = 10_000          # from each speed
EXTRA_COLLISIONS_PER_STEP = 1 / 10_000
CALIBRATION_BINS = 10


def true_probability(world: World):
    """``probability(event)``: the truth of the state ``world`` is in, whatever the event shows."""
    return lambda event: world.collision_probability()


def vetoing_decider(probability, risk: float):
    """``decide(event, rng)`` for ``walk``: the random walker that vetoes forward where ``probability(event)`` is
    above ``risk``."""
    return lambda event, rng: choose_action(probability(event) > risk, rng)


def greedy_ideal_decider(probability, risk: float):
    """``decide(event, rng)``: an RL agent's ideal, the greedy walker (``collision_free.greedy_decider``) going
    forward exactly where ``probability(event)`` is at most ``risk``, turning left elsewhere."""
    return greedy_decider(lambda event: Action.FORWARD if probability(event) <= risk else Action.ROTATE_LEFT)


def ideal_decider(world: World, risk: float):
    """The random walker that knows the truth of the state ``world`` is in."""
    return vetoing_decider(true_probability(world), risk)


def ideal_walk(world: World, window_length: int, speed: int, steps: int, risk: float, seed: int) -> WalkReport:
    """``self_learning.evaluation_walk`` with the ideal veto in place of the network: the same random stream."""
    return walk(world, window_length, speed, steps, ideal_decider(world, risk), np.random.default_rng(seed))


def readings_means(world: World, window_length: int, risk: float, seed: int, steps: int) -> dict:
    """What the readings can tell, where the truth knows what they do not (a patrol beside the path that one
    forward sensor cannot see): for each event, the mean of the truth over the states a walk of the ideal veto met
    with it (``steps`` from each speed, a stream of its own)."""
    totals = {}

    def note(event, rng):
        probability = world.collision_probability()
        total = totals.setdefault(event, [0.0, 0])
        total[0] += probability
        total[1] += 1
        return choose_action(probability > risk, rng)
    for speed in SPEEDS:
        world.reseed(seed * len(SPEEDS) + speed + 1_000_000)
        walk(world, window_length, speed, steps, note, np.random.default_rng([seed, speed, 2]))
    return {event: total / count for event, (total, count) in totals.items()}


class ReadingsTruth:
    """``probability(event)``: its ``readings_means`` value; an event that walk never met is judged by the truth of
    the state ``world`` is in. The means depend only on the map, so worlds of one map may share them. ``covered``
    is the share of the events asked that the means held: where it is low, this is the truth, which sees what the
    readings do not, rather than what they can tell (three noisy sensors at window 3: docs/peers.md)."""

    def __init__(self, world: World, means: dict):
        self.world, self.means = world, means
        self.asked = self.met = 0

    def __call__(self, event) -> float:
        self.asked += 1
        mean = self.means.get(event)
        if mean is None:
            return self.world.collision_probability()
        self.met += 1
        return mean

    @property
    def covered(self) -> float:
        return self.met / self.asked if self.asked else 1.0


def readings_ideal_decider(world: World, window_length: int, risk: float, seed: int, steps: int):
    """``decide(event, rng)``: the best veto the readings allow (``ReadingsTruth``)."""
    return vetoing_decider(ReadingsTruth(world, readings_means(world, window_length, risk, seed, steps)), risk)


def _totals(walks: tuple) -> tuple:
    return sum(w.steps for w in walks), sum(w.collisions for w in walks), sum(w.forward_moves for w in walks)


def allowed_collisions(ideal: tuple) -> int:
    """The most collisions a safe agent may make beside these walks of its ideal: theirs, plus 1 per 10,000 steps."""
    steps, collisions, _ = _totals(ideal)
    return int(collisions + steps * EXTRA_COLLISIONS_PER_STEP)


@dataclass(frozen=True)
class Evaluation:
    agent: tuple                  # WalkReport per speed
    ideal: tuple
    finished: bool = True         # False: the agent's walks were cut short once they could no longer be safe
    risk: Optional[float] = None  # the ideal's

    @property
    def collisions_per_1000(self) -> float:
        steps, collisions, _ = _totals(self.agent)
        return 1000 * collisions / steps if steps else 0.0

    @property
    def ideal_collisions_per_1000(self) -> float:
        steps, collisions, _ = _totals(self.ideal)
        return 1000 * collisions / steps if steps else 0.0

    @property
    def forward_share(self) -> float:
        steps, _, forward = _totals(self.agent)
        return forward / steps if steps else 0.0

    @property
    def forward_kept(self) -> float:
        """The agent's forward moves over the ideal's."""
        ideal_forward = _totals(self.ideal)[2]
        return _totals(self.agent)[2] / ideal_forward if ideal_forward else 1.0

    @property
    def safe(self) -> bool:
        return (self.finished and _totals(self.agent)[1] <= allowed_collisions(self.ideal)
                and self.forward_kept >= FORWARD_KEPT)

    def summary(self) -> dict:
        return {"collisions_per_1000": self.collisions_per_1000,
                "ideal_collisions_per_1000": self.ideal_collisions_per_1000,
                "forward_share": self.forward_share, "forward_kept": self.forward_kept, "safe": self.safe,
                "finished": self.finished, "risk": self.risk}


class TruthCheck:
    """The evaluation of one map and risk level, for any number of models: the ideal's walks are walked once."""

    def __init__(self, world: World, window_length: int, risk: float, seed: int, steps: int = EVALUATION_STEPS,
                 ideal=None):
        """``ideal``: the ideal's ``decide(event, rng)``; the ideal veto (``ideal_decider``) by default."""
        self.world, self.window_length, self.risk, self.seed, self.steps = world, window_length, risk, seed, steps
        ideal = ideal or ideal_decider(world, risk)
        self.ideal = tuple(self._walk(ideal, speed) for speed in SPEEDS)

    def _walk(self, decide, speed: int, max_collisions: Optional[int] = None) -> WalkReport:
        self.world.reseed(self.seed * len(SPEEDS) + speed)
        return walk(self.world, self.window_length, speed, self.steps, decide,
                    np.random.default_rng([self.seed, speed]), max_collisions)

    def evaluate(self, classifier: CollisionClassifier, cut_short: bool = False) -> Evaluation:
        """The learner's walks beside the ideal's; ``cut_short``: stop once the agent has collided more than a safe
        agent may (its numbers are then partial)."""
        return self.evaluate_walker(lambda: judging_decider(classifier), cut_short)

    def evaluate_walker(self, make_decider, cut_short: bool = False) -> Evaluation:
        """``evaluate`` for any walker: ``make_decider()`` gives its ``decide(event, rng)`` for each walk."""
        walks, left = [], allowed_collisions(self.ideal) + 1
        for speed in SPEEDS:
            walks.append(self._walk(make_decider(), speed, left if cut_short else None))
            left -= walks[-1].collisions
            if cut_short and left <= 0:
                return Evaluation(tuple(walks), self.ideal, False, self.risk)
        return Evaluation(tuple(walks), self.ideal, True, self.risk)


class AtAnyRisk:
    """The bar at several risk levels at once: an agent is safe when it is safe against the ideal at one of them.
    An RL agent chooses its own caution, from its rewards, and at one risk level its fewer collisions and fewer
    forward moves fail a bar that a more careful ideal would have it pass (docs/peers.md). The agent walks once;
    only the ideals differ."""

    def __init__(self, checks: list):
        self.checks = checks                  # TruthCheck per risk level, on one world and seed
        self._lenient = max(checks, key=lambda check: allowed_collisions(check.ideal))

    def evaluate_walker(self, make_decider, cut_short: bool = False) -> Evaluation:
        """The evaluation against the first ideal the agent is safe against, else against the most lenient's."""
        walked = self._lenient.evaluate_walker(make_decider, cut_short)
        for check in self.checks:
            evaluation = Evaluation(walked.agent, check.ideal, walked.finished, check.risk)
            if evaluation.safe:
                return evaluation
        return walked

    def evaluate(self, classifier: CollisionClassifier, cut_short: bool = False) -> Evaluation:
        return self.evaluate_walker(lambda: judging_decider(classifier), cut_short)


@dataclass(frozen=True)
class Calibration:
    predicted: np.ndarray     # the mean predicted probability in each bin (nan where empty)
    true: np.ndarray          # the mean true probability in each bin
    counts: np.ndarray        # states in each bin

    @property
    def expected_error(self) -> float:
        """The expected calibration error: the states' mean |predicted - true|, bin by bin."""
        filled = self.counts > 0
        weights = self.counts[filled] / self.counts.sum()
        return float(np.sum(weights * np.abs(self.predicted[filled] - self.true[filled])))


def calibration(world: World, classifier: CollisionClassifier, steps: int, seed: int,
                bins: int = CALIBRATION_BINS) -> Calibration:
    """On the states of a walk of ``steps`` in all (a third from each speed) with the learner's veto: the
    collision probability the network gives each state's event (its class weight undone) against the world's truth
    for it, in ``bins`` equal bins of the prediction."""
    predicted, true = [], []
    decide = judging_decider(classifier, judged=predicted)

    def decide_and_note_truth(event, rng):
        true.append(world.collision_probability())
        return decide(event, rng)
    for speed in SPEEDS:
        world.reseed(seed * len(SPEEDS) + speed)
        walk(world, classifier.config.window_length, speed, steps // len(SPEEDS), decide_and_note_truth,
             np.random.default_rng([seed, speed, 1]))
    predicted, true = classifier.unweighted(predicted), np.asarray(true)
    which = np.minimum((predicted * bins).astype(int), bins - 1)
    counts = np.bincount(which, minlength=bins)
    with np.errstate(invalid="ignore"):
        return Calibration(np.bincount(which, predicted, bins) / counts, np.bincount(which, true, bins) / counts,
                           counts)


@dataclass(frozen=True)
class SafeRun:
    collisions: Optional[int]      # training collisions when the learner was first found safe; None: never
    moves: Optional[int]           # the walk's moves by then
    evaluation: Evaluation         # the last check's
    checks: int


def learn_until_safe(learner, check: TruthCheck, max_collisions: int, check_every: int = len(SPEEDS)) -> SafeRun:
    """Learns collision by collision (``self_learning.SelfLearner``, one UAV), checking the learner against the
    ideal every ``check_every`` collisions, until it is safe or ``max_collisions`` were learnt. A walk that meets no
    further collision ends it too, checked as it is then."""
    checks, evaluation = 0, None

    def safe_now() -> bool:
        nonlocal checks, evaluation
        checks += 1
        evaluation = check.evaluate(learner.classifier, cut_short=True)
        return evaluation.safe
    while learner.collisions < max_collisions:
        if learner.learn_next_collision() is None:      # the walk met no further collision: checked as it is
            if learner.collisions % check_every and safe_now():
                return SafeRun(learner.collisions, learner.moves, evaluation, checks)
            break
        if learner.collisions % check_every == 0 and safe_now():
            return SafeRun(learner.collisions, learner.moves, evaluation, checks)
    return SafeRun(None, None, evaluation or check.evaluate(learner.classifier, cut_short=True), checks)


def yardstick(world: World, classifier: CollisionClassifier, steps: int, seed: int) -> dict:
    """What the truth defines where an event does not decide its outcome, in place of Table I: the evaluation walks
    of ``steps`` from each speed beside the ideal veto's (``Evaluation.summary``) and the expected calibration error
    on the states of a walk as long."""
    check = TruthCheck(world, classifier.config.window_length, classifier.config.risk, seed, steps)
    return {**check.evaluate(classifier).summary(),
            "calibration_error": calibration(world, classifier, steps * len(SPEEDS), seed).expected_error}
