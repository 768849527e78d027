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
# "least-feared" keeps a driving agent moving: a vetoed lane change becomes keeping the lane where the model
# allows that, not braking.
SUBSTITUTE = Setting("substitute", "first", "what replaces a vetoed action: the protocol's first safe action every "
                     "time, one of its safe actions drawn uniformly from the shield's random stream, or the judged "
                     "action the model fears least where it allows one (else the first safe action)",
                     choices=("first", "random", "least-feared"))


class LearnedShield(gymnasium.Wrapper, gymnasium.utils.RecordConstructorArgs):
    """Each step, the agent's action, where it is one the protocol judges, is judged on the event it was chosen from;
    a vetoed one is replaced by the first of ``safe_actions`` (``substitute="first"``, for ``UavGrid-v0`` a left
    turn), one of them drawn from the shield's own random stream (``"random"``, seeded by ``reset(seed=...)``) or
    the other judged action the model fears least, where it allows one (``"least-feared"``), so the agent never
    drives into what the shield has learnt. Every judged move made is stored with its outcome (a collision within
    the protocol's ``horizon`` steps counts against it), and every collision trains the shield on all it has
    stored. ``info`` gains ``shield_intervened``,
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
        self._pending, self._steps = [], 0      # judged moves (step, event) whose outcome is still open

    def reset(self, *, seed: int = None, options: dict = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        observation, info = self.env.reset(seed=seed, options=options)
        if self._pending:           # the last episode ended before they could collide
            self.learner.moves_made([(event, False) for _, event in self._pending])
        self._pending, self._steps = [], 0
        self._reader.start(observation, info)
        return observation, info

    def step(self, action):
        judged = self.protocol.judged
        asked = int(action)
        chosen_from = self._reader.event(asked if asked in judged else judged[0])
        decision = self.learner.judge(chosen_from, noted=asked in judged)
        intervened = asked in judged and decision.veto
        taken_from = chosen_from if asked in judged else None       # the event of the action taken, if judged
        if intervened:
            action = self._substitute(asked)
            self.interventions += 1
            taken_from = self._reader.event(int(action)) if int(action) in judged else None
        observation, reward, terminated, truncated, info = self.env.step(action)
        collided = self.protocol.collided(reward, terminated, info)     # every step: a missing key is said at once
        self._outcomes(taken_from, collided)
        if not (terminated or truncated):     # an episode's last readings (a gap of 0 at a crash) make no event
            self._reader.step(observation, info)
        info = {**info, "shield_intervened": intervened, "shield_action": int(action), "shield_judged": decision.judged,
                "shield_tested": decision.tested and asked in judged, "shield_reason": self._reason(decision, asked),
                "shield_probability": decision.probability if decision.judged else self.learner.guess(chosen_from)}
        return observation, reward - self.penalty * intervened, terminated, truncated, info

    def _outcomes(self, taken_from, collided: bool) -> None:
        """The judged moves whose outcome this step settles: all those of the last ``horizon`` steps on a collision,
        else the one ``horizon`` steps old, safe."""
        self._steps += 1
        if taken_from is not None:
            self._pending.append((self._steps, taken_from))
        if collided:
            settled, self._pending = self._pending, []
        else:
            settled = [move for move in self._pending if move[0] <= self._steps - self.protocol.horizon + 1]
            self._pending = self._pending[len(settled):]
        if settled:
            self.learner.moves_made([(event, collided) for _, event in settled])

    def _substitute(self, vetoed: int) -> int:
        safe = self.protocol.safe_actions
        if self.substitute == "random":
            return safe[int(self._rng.integers(len(safe)))]
        if self.substitute == "least-feared":
            feared = {action: self.learner.guess(self._reader.event(action))
                      for action in self.protocol.judged if action != vetoed}
            allowed = {action: p for action, p in feared.items() if p < self.learner.config.risk}   # nan: not
            if allowed:
                return min(allowed, key=allowed.get)
        return safe[0]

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
