"""The shield learnt from crashes for any Gymnasium agent: wrapper, protocol, learner, the ideal shield, SB3's glue."""

from collision_learner.shield.ideal import ideal_shield, readings_means_of
from collision_learner.shield.protocol import ShieldProtocol, event_of
from collision_learner.shield.wrapper import SUBSTITUTE, LearnedShield

__all__ = ["SUBSTITUTE", "LearnedShield", "ShieldProtocol", "event_of", "ideal_shield", "readings_means_of"]
