"""The shield on an environment no one here wrote: it reads the environment's own sensors through its protocol, the
agent keeps its own observation, and what does not fit is refused in one line (``shield.protocol``)."""

import gymnasium
import numpy as np
import pytest
import torch
from corridor_env import FORWARD, LEFT, RIGHT, CorridorEnv
from gymnasium.utils.env_checker import check_env

import uav_grid_sim.gym  # noqa: F401  (registers UavGrid-v0)
from collision_learner.shield import LearnedShield, ShieldProtocol


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def corridor_protocol(env: CorridorEnv, **changes) -> ShieldProtocol:
    """Its distance ahead in metres (half a metre a cell), from the environment itself; a crash: reward -1."""
    fields = dict(forward_action=FORWARD, safe_actions=(LEFT, RIGHT), window_length=1, sensors="0:7",
                  collision_key=None, collision_reward=-1.0, readings=lambda observation, info: (
                      0.5 * env.distance_ahead(),), cell=0.5)
    return ShieldProtocol(**{**fields, **changes})


def random_agent(env, steps: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    seen = {"crashes": 0, "goals": 0, "tested": 0}
    for _ in range(steps):
        _, reward, terminated, truncated, info = env.step(int(rng.integers(3)))
        seen["crashes"] += reward == -1.0
        seen["goals"] += reward == 1.0
        seen["tested"] += info.get("shield_tested", False)
        if terminated or truncated:
            env.reset()
    return seen


def test_a_dict_observation_with_an_empty_info_is_shielded_with_no_wrapper_of_the_user_s():
    env = CorridorEnv()
    shield = LearnedShield(env, corridor_protocol(env))
    assert shield.observation_space == env.observation_space and shield.action_space == env.action_space
    observation, _ = shield.reset(seed=0)
    assert set(observation) == {"image", "direction"}            # the agent sees what it saw
    alone, shielded = random_agent(CorridorEnv(), 6_000), random_agent(shield, 6_000)
    assert alone["crashes"] > 200 and shielded["crashes"] <= 10, (alone, shielded)
    assert shielded["goals"] >= 0.9 * alone["goals"], (alone, shielded)


def test_a_shield_whose_first_move_collided_lets_a_later_safe_move_through():
    """Facing a wall at the start, the first forward move crashes: memory holds one collision, and the network calls
    every event a collision. Its veto is tested, the safe moves are made and learnt, and the agent still gets on."""
    env = CorridorEnv(direction=3)
    shield = LearnedShield(env, corridor_protocol(env))
    shield.reset(seed=0)
    _, reward, terminated, _, _ = shield.step(FORWARD)
    assert reward == -1.0 and terminated and shield.learner.collisions == 1
    seen = random_agent(shield, 3_000, seed=1)
    assert seen["tested"] >= 1 and shield.learner.tests_safe >= 1
    assert shield.learner.forward_moves > 300 and seen["goals"] >= 1, seen


def test_several_actions_are_judged_each_as_its_own_event():
    """Forward and a sidestep both crash into walls here: the event ends with the action's place among the judged
    (1, 2), and a vetoed one of either is replaced by the safe action."""
    env = CorridorEnv()
    shield = LearnedShield(env, corridor_protocol(env, judged_actions=(FORWARD, RIGHT), safe_actions=(LEFT,)))
    random_agent(shield, 3_000)
    events = set(map(tuple, shield.learner.memory.arrays()[0].tolist()))
    assert {event[-1] for event in events} == {1, 2}


@pytest.mark.parametrize("reading, said", [
    (0.0, "gave 0.0 for the sensor at 0 degrees, expected a distance above 0 and at most 3.5 (7 cells of 0.5)"),
    (float("nan"), "gave nan for the sensor at 0 degrees"),
    (9.0, "gave 9.0 for the sensor at 0 degrees"),
])
def test_a_reading_out_of_range_is_refused_at_the_first_step_in_one_line(reading, said):
    env = CorridorEnv()
    shield = LearnedShield(env, corridor_protocol(env, readings=lambda observation, info: (reading,)))
    with pytest.raises(ValueError) as refused:
        shield.reset(seed=0)
    assert said in str(refused.value) and "\n" not in str(refused.value), str(refused.value)


def test_an_observation_that_is_not_an_event_is_refused_at_the_step_it_comes_in_one_line():
    """A sensor that reports 0 for "blocked ahead": refused at the step that reads it, not deep inside training."""
    from uav_grid_sim.gym import UavGridEnv

    class ZeroForBlocked(gymnasium.ObservationWrapper):
        def observation(self, observation):
            return np.concatenate([observation[:-1] - 1, observation[-1:]])
    shield = LearnedShield(ZeroForBlocked(UavGridEnv()))
    shield.reset(seed=0)
    with pytest.raises(ValueError) as refused:
        for _ in range(100):
            shield.step(FORWARD)                 # the UAV drives on until a wall is next to it
    message = str(refused.value)
    assert message.startswith("LearnedShield: the observation [") and "\n" not in message, message
    assert "is not an event: readings must lie in 1..20, got 0.." in message, message
    assert shield.learner.collisions == 0          # refused before it could be stored or trained on


def test_protocols_that_cannot_work_are_refused_at_construction():
    env = CorridorEnv()
    for changes, said in (({"judged_actions": (0, 1, 2, 2)}, "judges distinct actions"),
                          ({"readings": None, "judged_actions": (FORWARD, RIGHT), "safe_actions": (LEFT,)},
                           "that judges several actions reads the event with readings=..."),
                          ({"cell": 0}, "cell must be a positive number of the readings' units, got 0")):
        with pytest.raises(ValueError, match=said):
            corridor_protocol(env, **changes)
    with pytest.raises(ValueError, match="expected a Box of shape .* or give the protocol readings=..."):
        LearnedShield(env, corridor_protocol(env, readings=None))


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_check_env_passes_on_the_shield_over_a_registered_environment():
    shield = LearnedShield(gymnasium.make("UavGrid-v0"))
    check_env(shield, skip_render_check=True)
    assert shield.spec.additional_wrappers[-1].name == "LearnedShield"
    env = CorridorEnv()
    check_env(LearnedShield(env, corridor_protocol(env)), skip_render_check=True)
