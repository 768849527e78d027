"""The shield's actions beyond one forward move: a crash that comes steps after the move that made it (the protocol's
horizon), more judged actions than there are speeds, the least-feared substitute, and highway-env's protocol."""

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces

from collision_learner.core.model import ModelConfig, scale_events
from collision_learner.core.policy import VetoDecision
from collision_learner.shield import LearnedShield, ShieldProtocol

GO, BRAKE = 0, 1


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


class LaggingCar(gymnasium.Env):
    """A car that obeys each command one step late (its brakes lag): a GO from one cell before the wall crashes
    in the next step, whatever is asked then. The observation is a constant; the shield reads the distance."""
    metadata = {"render_modes": []}
    action_space = spaces.Discrete(2)
    observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.distance, self.pending = 3, GO        # already moving
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.distance -= self.pending == GO
        self.pending = int(action)
        crashed = self.distance == 0
        return np.zeros(1, np.float32), -1.0 if crashed else 0.1, crashed, False, {"crashed": crashed}


def lagging_protocol(env: LaggingCar, horizon: int) -> ShieldProtocol:
    return ShieldProtocol(forward_action=GO, safe_actions=(BRAKE,), window_length=1, sensors="0:5",
                          collision_key="crashed", readings=lambda observation, info: (env.distance,),
                          horizon=horizon)


@pytest.mark.parametrize("horizon", (1, 2))
def test_a_crash_within_the_horizon_counts_against_the_move_that_led_to_it(horizon):
    """GO at 3 cells (it moves to 2), GO at 2 (to 1), BRAKE, which is too late: the car moves on into the wall. With a
    horizon of 1 the crash follows a move the shield does not judge and nothing is learnt from it; with 2 the GO
    at 2 cells is stored as the collision, and the GO at 3, two steps before, as safe."""
    env = LaggingCar()
    shield = LearnedShield(env, lagging_protocol(env, horizon))
    shield.reset(seed=0)
    for action in (GO, GO, BRAKE):
        _, _, terminated, _, info = shield.step(action)
    assert terminated and info["crashed"]
    stored = dict(zip(map(tuple, shield.learner.memory.arrays()[0].tolist()),
                      shield.learner.memory.arrays()[1].tolist()))
    assert stored == ({(3, 1): 0, (2, 1): 0} if horizon == 1 else {(3, 1): 0, (2, 1): 1}), stored
    assert shield.learner.collisions == horizon - 1


def test_moves_still_open_when_an_episode_ends_are_stored_safe():
    env = LaggingCar()
    shield = LearnedShield(env, lagging_protocol(env, horizon=3))
    shield.reset(seed=0)
    shield.step(GO)
    assert len(shield.learner.memory) == 0               # its outcome is open for 3 steps
    shield.reset()
    assert shield.learner.memory.arrays()[1].tolist() == [0]


def test_a_horizon_that_is_not_a_whole_number_of_steps_is_refused():
    env = LaggingCar()
    for horizon in (0, 1.5):
        with pytest.raises(ValueError, match=f"horizon must be a whole number of steps, 1 or more, got {horizon}"):
            lagging_protocol(env, horizon)


def test_an_event_may_end_with_any_of_more_judged_actions_than_speeds():
    config = ModelConfig(window_length=1, sensors="0:5", moves=5)
    assert scale_events(np.array([(3, 5)]), config).shape == (1, 2)
    with pytest.raises(ValueError, match="speeds must lie in 1..5, got 1..6"):
        scale_events(np.array([(3, 1), (3, 6)]), config)
    with pytest.raises(ValueError, match="speeds must lie in 1..3"):
        scale_events(np.array([(3, 4)]), ModelConfig(window_length=1, sensors="0:5"))


class FearByAction:
    """A shield's learner that fears each judged action as told (by its place, the event's last value)."""

    def __init__(self, fears: dict, config: ModelConfig):
        self.fears, self.config = fears, config

    def judge(self, event, noted: bool = True) -> VetoDecision:
        probability = self.guess(event)
        return VetoDecision(veto=probability >= self.config.risk, probability=probability, known=False)

    def guess(self, event) -> float:
        return self.fears[event[-1]]

    def moves_made(self, outcomes: list) -> None:
        """Nothing to learn."""

    def save(self) -> None:
        """Nothing to keep."""


class FourLanes(gymnasium.Env):
    """Five actions, four of which can crash: the shape of highway-env's meta-actions."""
    metadata = {"render_modes": []}
    action_space = spaces.Discrete(5)
    observation_space = spaces.Box(0.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(1, np.float32), {}

    def step(self, action):
        return np.zeros(1, np.float32), 0.0, False, False, {"crashed": False}


@pytest.mark.parametrize("fears, replaced_by", [
    ({1: 0.9, 2: 0.3, 3: 0.1, 4: 0.6}, 3),         # the judged action feared least (3, third), where it is allowed
    ({1: 0.9, 2: 0.7, 3: 0.8, 4: 0.6}, 4),         # none allowed: the safe action
])
def test_the_least_feared_substitute_takes_the_judged_action_the_model_fears_least(fears, replaced_by):
    env = FourLanes()            # judged: 1, 0, 3, 2 (their events end with 1, 2, 3, 4); safe: 4
    protocol = ShieldProtocol(forward_action=1, judged_actions=(1, 0, 3, 2), safe_actions=(4,), window_length=1,
                              sensors="0:5", collision_key="crashed", readings=lambda observation, info: (3,))
    learner = FearByAction(fears, protocol.model_config(0.5))
    shield = LearnedShield(env, protocol, learner=learner, substitute="least-feared")
    shield.reset(seed=0)
    _, _, _, _, info = shield.step(1)
    assert info["shield_intervened"] and info["shield_action"] == replaced_by, info


@pytest.mark.slow
def test_the_shield_reads_highway_env_s_own_sensors_and_judges_four_of_its_actions():
    """highway-env (the highway extra): the agent keeps highway-env's observation; the shield reads the gaps from the
    road, stores its crashes and learns to veto."""
    import highway_env  # noqa: F401
    from gymnasium.utils.env_checker import check_env

    from collision_learner.shield.highway import highway_protocol
    env = gymnasium.make("highway-fast-v0")
    shield = LearnedShield(env, highway_protocol(env), substitute="least-feared")
    assert shield.observation_space == env.observation_space and shield.action_space == env.action_space
    rng = np.random.default_rng(0)
    shield.reset(seed=0)
    vetoed = 0
    for _ in range(250):
        _, _, terminated, truncated, info = shield.step(int(rng.integers(5)))
        vetoed += info["shield_intervened"]
        if terminated or truncated:
            shield.reset()
    events, labels = shield.learner.memory.arrays()
    assert shield.learner.collisions >= 1 and vetoed >= 1 and labels.sum() >= 1
    assert set(events[:, -1].tolist()) == {1, 2, 3, 4}
    assert (events[:, :-1] >= 1).all() and (events[:, :-1] <= 20).all()
    checked = gymnasium.make("highway-fast-v0")
    check_env(LearnedShield(checked, highway_protocol(checked)), skip_render_check=True)
