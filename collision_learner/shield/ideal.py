"""The shield that knows: ``LearnedShield`` with the world's truth, or what the readings can tell of it, in place
of the learnt model; the yardstick of a learnt shield where an event does not decide its outcome."""

from typing import Optional

import gymnasium

from collision_learner.core.model import RISK, ModelConfig
from collision_learner.core.policy import VetoDecision
from collision_learner.evaluation.truth import ReadingsTruth, readings_means, true_probability
from collision_learner.shield.protocol import protocol_of
from collision_learner.shield.wrapper import SUBSTITUTE, LearnedShield


class IdealShieldLearner:
    """A shield's learner that knows (``shield.ideal_shield``): ``probability(event)``, the truth
    (``true_probability``) or what the readings can tell of it (``ReadingsTruth``), in place of the network,
    vetoing forward where a collision is more than ``config.risk`` likely. It learns nothing; it is the yardstick
    of a learnt shield where an event does not decide its outcome."""

    def __init__(self, probability, config: ModelConfig):
        self.config = config
        self._probability = probability

    def judge(self, event, noted: bool = True) -> VetoDecision:
        probability = self._probability(event)
        return VetoDecision(veto=probability > self.config.risk, probability=probability, known=False)

    def guess(self, event) -> float:
        return self._probability(event)

    def moves_made(self, outcomes: list) -> None:
        """Nothing to learn: the truth is known."""

    def save(self) -> None:
        """Nothing to keep."""


def readings_means_of(env: gymnasium.Env, risk: float, seed: int, steps: int) -> dict:
    """``truth.readings_means`` on ``UavGrid-v0``'s world, with its window: for ``ideal_shield``'s ``readings``."""
    return readings_means(env.unwrapped.world, protocol_of(env).window_length, risk, seed, steps)


def ideal_shield(env: gymnasium.Env, risk: float = RISK.default, penalty: float = 0.0, seed: int = 0,
                 readings: Optional[dict] = None, substitute: str = SUBSTITUTE.default) -> LearnedShield:
    """The shield that knows: around ``UavGrid-v0``, the world's truth in place of the learnt model
    (``IdealShieldLearner``), vetoing exactly the forward moves more than ``risk`` likely to collide. It sees
    what the readings do not (a random mover beside the path); given ``readings`` (``readings_means_of`` this map),
    it knows only what the readings can tell, the best a shield on the readings can do."""
    protocol = protocol_of(env)
    config = protocol.model_config(risk)
    world = env.unwrapped.world
    probability = true_probability(world) if readings is None else ReadingsTruth(world, readings)
    return LearnedShield(env, protocol, learner=IdealShieldLearner(probability, config), penalty=penalty, seed=seed,
                         substitute=substitute)
