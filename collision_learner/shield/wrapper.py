"""``LearnedShield``: a Gymnasium wrapper that learns from the agent's own crashes which forward moves collide, and
replaces a forward move it has learnt to fear with a turn, for any RL library (docs/shield.md).

The environment fits it through a ``ShieldProtocol``: which action is forward, which actions may replace it,
how an observation is an event (its last ``window_length`` steps' readings of each sensor, then the speed), and
how a collision is signalled (an ``info`` key, or termination with a given reward). ``UavGrid-v0`` and
``UavGridDynamic-v0`` fit out of the box (``protocol_of``); another environment passes its own, and one that does
not fit is refused with a ValueError in one line.
"""

from dataclasses import dataclass
from typing import Optional

import gymnasium
import numpy as np
from gymnasium import spaces

from collision_learner.core.model import RISK, ModelConfig
from collision_learner.core.training import TrainingConfig
from collision_learner.shield.learner import RETRAIN_GROWTH, ShieldLearner
from uav_grid_sim.motion import ROTATIONS, Action
from uav_grid_sim.sensor import sensors_text
from uav_grid_sim.settings import Setting

# The same replacement each time makes a vetoed forward move answer alike, as a wall does, which an RL agent can
# learn; a random one made half of PPO's runs on one map settle in worse loops (docs/shield.md).
SUBSTITUTE = Setting("substitute", "first", "what replaces a vetoed forward move: the protocol's first safe action "
                     "every time, or one of its safe actions drawn uniformly from the shield's random stream",
                     choices=("first", "random"))


@dataclass(frozen=True)
class ShieldProtocol:
    forward_action: int
    safe_actions: tuple             # what may replace a vetoed forward move (the first, or one drawn: SUBSTITUTE)
    window_length: int
    sensors: str                    # the ``sensors`` setting, each with its range: "0:20", "-45:20,0:20,45:20"
    collision_key: Optional[str] = "collided"   # info[collision_key] is true on a collision
    collision_reward: Optional[float] = None    # without a key: a termination with this reward is a collision

    def __post_init__(self):
        if (self.collision_key is None) == (self.collision_reward is None):
            raise ValueError("a ShieldProtocol signals a collision one way: collision_key (an info key) or "
                             "collision_reward (a termination with that reward)")

    def model_config(self, risk: float) -> ModelConfig:
        return ModelConfig(window_length=self.window_length, sensors=self.sensors, risk=risk)

    def collided(self, reward: float, terminated: bool, info: dict) -> bool:
        if self.collision_key is None:
            return bool(terminated and reward == self.collision_reward)
        if self.collision_key not in info:
            raise ValueError(f"the environment's step info has no {self.collision_key!r} key, which its "
                             f"ShieldProtocol says signals a collision (it has: {', '.join(sorted(info)) or 'none'})")
        return bool(info[self.collision_key])


def protocol_of(env: gymnasium.Env) -> ShieldProtocol:
    """``UavGrid-v0``'s protocol, read from the environment itself (its window and sensors); a ValueError for any
    other environment, which must pass its own."""
    from uav_grid_sim.gym import UavGridEnv
    grid_env = env.unwrapped
    if not isinstance(grid_env, UavGridEnv):
        name = env.spec.id if env.spec is not None else type(grid_env).__name__
        raise ValueError(f"LearnedShield: {name} is not UavGrid-v0; pass protocol=ShieldProtocol(...) saying its "
                         f"forward action, the actions that may replace it, its observation's window and sensors, "
                         f"and how a collision is signalled")
    return ShieldProtocol(forward_action=int(Action.FORWARD), safe_actions=tuple(int(a) for a in ROTATIONS),
                          window_length=grid_env.window.length, sensors=sensors_text(grid_env.world.sensors))


def event_of(observation) -> tuple:
    """An observation as the event the learner stores and judges: its readings, then the speed, as ints."""
    return tuple(int(value) for value in observation)


def check_fits(env: gymnasium.Env, protocol: ShieldProtocol, config: ModelConfig) -> None:
    """A ValueError in one line saying what does not fit."""
    actions, observations = env.action_space, env.observation_space
    if not isinstance(actions, spaces.Discrete):
        raise ValueError(f"LearnedShield: the action space is {actions}, expected Discrete (one action is forward)")
    for action in (protocol.forward_action, *protocol.safe_actions):
        if not actions.contains(action):
            raise ValueError(f"LearnedShield: action {action} of the protocol is not in the action space {actions}")
    if not protocol.safe_actions or protocol.forward_action in protocol.safe_actions:
        raise ValueError(f"LearnedShield: safe_actions {protocol.safe_actions} must be one or more actions other "
                         f"than forward ({protocol.forward_action})")
    if not isinstance(observations, spaces.Box) or observations.shape != (config.event_width,):
        raise ValueError(f"LearnedShield: the observation space is {observations}, expected a Box of shape "
                         f"({config.event_width},): {config.window_length} steps x {len(config.sensor_list)} "
                         f"sensors' readings, then the speed")


class LearnedShield(gymnasium.Wrapper):
    """Each step, the agent's forward move is judged on the observation it was chosen from; a vetoed one is replaced
    by the first of ``safe_actions`` (``substitute="first"``, for ``UavGrid-v0`` a left turn) or one of them drawn
    from the shield's own random stream (``"random"``, seeded by ``reset(seed=...)``), so the agent never drives
    into what the shield has learnt. Every forward move made is stored with its outcome, and
    every collision trains the shield on all it has stored. ``info`` gains ``shield_intervened``, ``shield_action``
    (the action taken: the agent's, or what replaced it), ``shield_judged`` (false where the shield does not judge:
    before its first collision, or an event it was not trained on with ``veto_scope="trained"``) and
    ``shield_probability`` (the model's collision probability of a forward move from where the action was chosen,
    its guess where it does not judge). ``penalty`` is taken off the reward of a replaced step (0: the agent
    does not see the shield).

    ``learner``: a ``ShieldLearner`` to share (several environments in one process, e.g. a DummyVecEnv, learn one
    memory and one model together: a collision in any of them protects all), or ``ideal_shield``'s
    ``shield.ideal.IdealShieldLearner``; by default the shield makes its
    own, resumed from and saved to ``checkpoint_dir`` when given, judging the events of ``veto_scope``,
    retraining as its memory grows with ``retrain_growth`` (``ShieldLearner``) and training with
    ``training_config`` (where an event does not decide its outcome, ``balance_classes=False`` keeps its
    probability the frequency it saw: docs/shield.md)."""

    def __init__(self, env: gymnasium.Env, protocol: ShieldProtocol = None, learner: ShieldLearner = None,
                 risk: float = RISK.default, penalty: float = 0.0, checkpoint_dir=None, seed: int = 0,
                 veto_scope: str = "all", retrain_growth: Optional[float] = RETRAIN_GROWTH,
                 training_config: TrainingConfig = TrainingConfig(), substitute: str = SUBSTITUTE.default):
        super().__init__(env)
        self.protocol = protocol if protocol is not None else protocol_of(env)
        config = self.protocol.model_config(risk) if learner is None else learner.config
        check_fits(env, self.protocol, config)
        self.learner = learner if learner is not None else ShieldLearner(
            config, training_config, seed=seed, checkpoint_dir=checkpoint_dir, veto_scope=veto_scope,
            retrain_growth=retrain_growth)
        if not penalty >= 0:
            raise ValueError(f"LearnedShield: penalty must be 0 or more, got {penalty!r}")
        if not SUBSTITUTE.fits(substitute):
            raise ValueError(f"LearnedShield: substitute must be {SUBSTITUTE.expected()}, got {substitute!r}")
        self.penalty = penalty
        self.substitute = substitute
        self.interventions = 0
        self._rng = np.random.default_rng(seed)
        self._event = None

    def reset(self, *, seed: int = None, options: dict = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        observation, info = self.env.reset(seed=seed, options=options)
        self._event = event_of(observation)
        return observation, info

    def step(self, action):
        chosen_from = self._event
        decision = self.learner.judge(chosen_from)
        intervened = int(action) == self.protocol.forward_action and decision.veto
        if intervened:
            choices = self.protocol.safe_actions
            action = choices[0] if self.substitute == "first" else choices[int(self._rng.integers(len(choices)))]
            self.interventions += 1
        observation, reward, terminated, truncated, info = self.env.step(action)
        if int(action) == self.protocol.forward_action:
            self.learner.moved_forward(chosen_from, self.protocol.collided(reward, terminated, info))
        self._event = event_of(observation)
        info = {**info, "shield_intervened": intervened, "shield_action": int(action), "shield_judged": decision.judged,
                "shield_probability": decision.probability if decision.judged else self.learner.guess(chosen_from)}
        return observation, reward - self.penalty * intervened, terminated, truncated, info

    def close(self):
        """The shield's checkpoint written (with a ``checkpoint_dir``), then the environment closed."""
        self.learner.save()
        super().close()
