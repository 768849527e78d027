"""``LearnedShield``: a Gymnasium wrapper that learns from the agent's own crashes which moves collide, and
replaces a move it has learnt to fear with a safe one, for any RL library (docs/shield.md). The environment fits it
through a ``protocol.ShieldProtocol``.
"""

from typing import Optional

import gymnasium
import numpy as np

from collision_learner.core.model import RISK
from collision_learner.core.policy import TEST_BUDGET
from collision_learner.core.training import TrainingConfig
from collision_learner.shield.learner import RETRAIN_GROWTH, ShieldLearner
from collision_learner.shield.protocol import EventReader, ShieldProtocol, check_fits, protocol_of
from uav_grid_sim.settings import Setting

# The same replacement each time makes a vetoed forward move answer alike, as a wall does, which an RL agent can
# learn; a random one made half of PPO's runs on one map settle in worse loops (docs/shield.md).
SUBSTITUTE = Setting("substitute", "first", "what replaces a vetoed forward move: the protocol's first safe action "
                     "every time, or one of its safe actions drawn uniformly from the shield's random stream",
                     choices=("first", "random"))


class LearnedShield(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """Each step, the agent's action, where it is one the protocol judges, is judged on the event it was chosen from;
    a vetoed one is replaced by the first of ``safe_actions`` (``substitute="first"``, for ``UavGrid-v0`` a left
    turn) or one of them drawn from the shield's own random stream (``"random"``, seeded by ``reset(seed=...)``),
    so the agent never drives into what the shield has learnt. Every judged move made is stored with its outcome,
    and every collision trains the shield on all it has stored. ``info`` gains ``shield_intervened``,
    ``shield_action`` (the action taken: the agent's, or what replaced it), ``shield_judged`` (false where the
    shield does not judge: before its first collision, or an event it was not trained on with
    ``veto_scope="trained"``), ``shield_tested`` (a veto no collision backs, let through as a test),
    ``shield_probability`` (the model's collision probability of the judged move from where the action was chosen,
    its guess where it does not judge) and ``shield_reason`` (why it replaced the action, or let it through).
    ``penalty`` is taken off the reward of a replaced step (0: the agent does not see the shield).

    ``learner``: a ``ShieldLearner`` to share (several environments in one process, e.g. a DummyVecEnv, learn one
    memory and one model together: a collision in any of them protects all), or ``ideal_shield``'s
    ``shield.ideal.IdealShieldLearner``; by default the shield makes its
    own, resumed from and saved to ``checkpoint_dir`` when given, judging the events of ``veto_scope``,
    testing the vetoes no collision backs within ``test_budget`` collisions per 1,000 steps, retraining as its
    memory grows with ``retrain_growth`` (``ShieldLearner``) and training with ``training_config``."""

    def __init__(self, env: gymnasium.Env, protocol: ShieldProtocol = None, learner: ShieldLearner = None,
                 risk: float = RISK.default, penalty: float = 0.0, checkpoint_dir=None, seed: int = 0,
                 veto_scope: str = "all", retrain_growth: Optional[float] = RETRAIN_GROWTH,
                 training_config: TrainingConfig = TrainingConfig(), substitute: str = SUBSTITUTE.default,
                 test_budget: float = TEST_BUDGET.default):
        gymnasium.utils.RecordConstructorArgs.__init__(
            self, protocol=protocol, learner=learner, risk=risk, penalty=penalty, checkpoint_dir=checkpoint_dir,
            seed=seed, veto_scope=veto_scope, retrain_growth=retrain_growth, training_config=training_config,
            substitute=substitute, test_budget=test_budget, _disable_deepcopy=True)
        super().__init__(env)
        self.protocol = protocol if protocol is not None else protocol_of(env)
        config = self.protocol.model_config(risk) if learner is None else learner.config
        check_fits(env, self.protocol, config)
        if not penalty >= 0:
            raise ValueError(f"LearnedShield: penalty must be 0 or more, got {penalty!r}")
        if not SUBSTITUTE.fits(substitute):
            raise ValueError(f"LearnedShield: substitute must be {SUBSTITUTE.expected()}, got {substitute!r}")
        self.learner = learner if learner is not None else ShieldLearner(
            config, training_config, seed=seed, checkpoint_dir=checkpoint_dir, veto_scope=veto_scope,
            retrain_growth=retrain_growth, test_budget=test_budget)
        self.penalty = penalty
        self.substitute = substitute
        self.interventions = 0
        self._rng = np.random.default_rng(seed)
        self._reader = EventReader(self.protocol, config)

    def reset(self, *, seed: int = None, options: dict = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        observation, info = self.env.reset(seed=seed, options=options)
        self._reader.start(observation, info)
        return observation, info

    def step(self, action):
        judged = self.protocol.judged
        asked = int(action)
        chosen_from = self._reader.event(asked if asked in judged else judged[0])
        decision = self.learner.judge(chosen_from)
        intervened = asked in judged and decision.veto
        if intervened:
            choices = self.protocol.safe_actions
            action = choices[0] if self.substitute == "first" else choices[int(self._rng.integers(len(choices)))]
            self.interventions += 1
        observation, reward, terminated, truncated, info = self.env.step(action)
        collided = self.protocol.collided(reward, terminated, info)     # every step: a missing key is said at once
        if int(action) in judged:
            self.learner.moved_forward(chosen_from, collided)
        self._reader.step(observation, info)
        info = {**info, "shield_intervened": intervened, "shield_action": int(action), "shield_judged": decision.judged,
                "shield_tested": decision.tested and asked in judged, "shield_reason": self._reason(decision, asked),
                "shield_probability": decision.probability if decision.judged else self.learner.guess(chosen_from)}
        return observation, reward - self.penalty * intervened, terminated, truncated, info

    def _reason(self, decision, asked: int) -> str:
        if asked not in self.protocol.judged:
            return "not an action the protocol judges"
        if not decision.judged:
            return "explored: the model does not judge this event yet"
        risk = self.learner.config.risk
        if decision.veto:
            return f"vetoed: collision probability {decision.probability:.2f}, at or above the risk {risk:g}"
        if decision.tested:
            return (f"a test of the veto (collision probability {decision.probability:.2f}): no collision "
                    f"of this event backs it")
        return f"allowed: collision probability {decision.probability:.2f}, below the risk {risk:g}"

    def close(self):
        """The shield's checkpoint written (with a ``checkpoint_dir``), then the environment closed."""
        self.learner.save()
        super().close()
