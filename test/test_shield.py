"""LearnedShield: a Gymnasium wrapper that learns from the agent's crashes which forward moves collide."""

import math

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import uav_grid_sim.gym  # noqa: F401  (registers UavGrid-v0)
from collision_learner.core.training import TrainingConfig
from collision_learner.shield import LearnedShield, ShieldProtocol, event_of, ideal_shield, readings_means_of
from collision_learner.shield.learner import ShieldLearner
from uav_grid_sim.grid import parse_map
from uav_grid_sim.gym import UavGridEnv
from uav_grid_sim.motion import Action

FORWARD = int(Action.FORWARD)
ROOM = "\n".join(["........", "..#.....", "........", "....S...", "........", ".....##.", "........"])


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def always_forward(shield, steps: int, seed: int = 0) -> list:
    """An agent that always drives forward; per step (event, vetoed, intervened, moved, collided)."""
    observation, info = shield.reset(seed=seed)
    steps_seen = []
    for _ in range(steps):
        event = event_of(observation)
        vetoed = shield.learner.judge(event).veto
        pose = info["pose"]
        observation, _, terminated, truncated, info = shield.step(FORWARD)
        steps_seen.append((event, vetoed, info["shield_intervened"], info["pose"][:2] != pose[:2], terminated))
        if terminated or truncated:
            observation, info = shield.reset()
    return steps_seen


def test_the_shield_never_lets_a_vetoed_forward_move_through():
    steps = always_forward(LearnedShield(gymnasium.make("UavGrid-v0")), 6_000)
    vetoed = [step for step in steps if step[1]]
    assert len(vetoed) > 1_000                                   # it learnt, and vetoed often
    assert all(intervened and not moved and not collided for _, _, intervened, moved, collided in vetoed)
    assert not any(intervened for _, vetoed_, intervened, _, _ in steps if not vetoed_)


def test_an_agent_that_always_drives_forward_collides_only_until_the_shield_has_learnt_the_map():
    """On a small room each colliding event collides once, the shield learns it, and after the last collision
    thousands of steps pass without one."""
    shield = LearnedShield(UavGridEnv(grid=parse_map(ROOM)))
    steps = always_forward(shield, 20_000)
    collided = [event for event, _, _, _, collision in steps if collision]
    last = max(index for index, step in enumerate(steps) if step[4])
    assert collided and len(collided) == len(set(collided)), collided
    assert len(steps) - last > 10_000, f"the last collision came at step {last} of {len(steps)}"
    assert sum(moved for _, _, _, moved, _ in steps[last:]) > 2_000          # it still moves, safely


def test_an_environment_that_does_not_fit_the_protocol_is_refused_in_one_line():
    for make, said in (
            (lambda: LearnedShield(gymnasium.make("CartPole-v1")), "CartPole-v1 is not UavGrid-v0; pass protocol="),
            (lambda: LearnedShield(gymnasium.make("UavGrid-v0"), ShieldProtocol(FORWARD, (0, 1), 5, "0:20")),
             "expected a Box of shape (6,)"),
            (lambda: LearnedShield(gymnasium.make("UavGrid-v0"), ShieldProtocol(3, (0, 1), 3, "0:20")),
             "action 3 of the protocol is not in the action space Discrete(3)"),
            (lambda: LearnedShield(gymnasium.make("UavGrid-v0"), ShieldProtocol(FORWARD, (), 3, "0:20")),
             "safe_actions () must be one or more actions other than the judged ones (2,)")):
        with pytest.raises(ValueError) as refused:
            make()
        assert said in str(refused.value) and "\n" not in str(refused.value), str(refused.value)
    shield = LearnedShield(gymnasium.make("UavGrid-v0"), ShieldProtocol(FORWARD, (0, 1), 3, "0:20", "crashed"))
    shield.reset(seed=0)
    with pytest.raises(ValueError, match="has no 'crashed' key, which its ShieldProtocol says signals a collision"):
        shield.step(FORWARD)


def test_a_collision_signalled_by_the_termination_reward_fits_too():
    protocol = ShieldProtocol(FORWARD, (0, 1), 3, "0:20", collision_key=None, collision_reward=-1.0)
    steps = always_forward(LearnedShield(gymnasium.make("UavGrid-v0"), protocol), 3_000)
    assert sum(step[4] for step in steps) >= 3 and any(step[1] for step in steps)


@pytest.mark.filterwarnings("ignore:.*different from the unwrapped version")
def test_the_wrapped_environment_passes_check_env_with_its_spaces_unchanged():
    for env in (UavGridEnv(), UavGridEnv(**uav_grid_sim.gym.DYNAMIC)):
        shield = LearnedShield(env)
        assert shield.observation_space == env.observation_space and shield.action_space == env.action_space
        check_env(shield, skip_render_check=True)
        _, _, _, _, info = shield.step(FORWARD)
        assert isinstance(info["shield_intervened"], bool) and isinstance(info["shield_probability"], float)


def test_the_penalty_is_taken_off_a_replaced_step_only():
    shield = LearnedShield(gymnasium.make("UavGrid-v0"), penalty=0.5)
    observation, _ = shield.reset(seed=0)
    rewards = {True: set(), False: set()}
    for _ in range(3_000):
        observation, reward, terminated, truncated, info = shield.step(FORWARD)
        rewards[info["shield_intervened"]].add(reward)
        if terminated or truncated:
            shield.reset()
    assert rewards[True] == {-0.5} and rewards[False] <= {0.1, -1.0}
    with pytest.raises(ValueError, match="penalty must be 0 or more, got -1"):
        LearnedShield(gymnasium.make("UavGrid-v0"), penalty=-1)


def test_a_shield_checkpoint_resumes_with_nothing_lost(tmp_path):
    shield = LearnedShield(gymnasium.make("UavGrid-v0"), checkpoint_dir=tmp_path)
    always_forward(shield, 4_000)
    shield.close()
    resumed = LearnedShield(gymnasium.make("UavGrid-v0"), checkpoint_dir=tmp_path)
    before, after = shield.learner, resumed.learner
    assert after.collisions == before.collisions > 0 and after.forward_moves == before.forward_moves
    assert after.events_at_last_phase == before.events_at_last_phase > 0
    for got, expected in zip(after.memory.outcome_arrays(), before.memory.outcome_arrays()):
        assert np.array_equal(got, expected)
    events = before.memory.arrays()[0]
    assert np.allclose(after.classifier.predict_proba(events), before.classifier.predict_proba(events), atol=1e-6)


def test_a_shield_checkpoint_of_another_world_is_refused_saying_how_to_start_over(tmp_path):
    from collision_learner.core.checkpoint import CheckpointError
    shield = LearnedShield(gymnasium.make("UavGrid-v0"), checkpoint_dir=tmp_path)
    always_forward(shield, 1_000)
    shield.close()
    with pytest.raises(CheckpointError, match=r"start over \(another checkpoint_dir, or none\)$"):
        LearnedShield(gymnasium.make("UavGrid-v0", sensors="-45,0,45"), checkpoint_dir=tmp_path)


def test_the_shield_trains_again_each_time_its_memory_has_doubled_since_the_last_phase():
    """Safe moves alone never train it before its first collision; after it, a phase comes when memory holds twice
    the events of the last phase, and with retrain_growth=None only collisions train it."""
    safe_events = [(20, 20, reading, 1) for reading in range(2, 21)]
    growing, still = (ShieldLearner(retrain_growth=growth) for growth in (2.0, None))
    for learner in (growing, still):
        assert all(learner.moved_forward(event, collided=False) is None for event in safe_events[:3])
        assert learner.moved_forward((20, 20, 1, 1), collided=True) is not None
    assert growing.events_at_last_phase == 4
    trained_at = [len(growing.memory) for event in safe_events[3:] if growing.moved_forward(event, False)]
    assert trained_at == [8, 16] and growing.collisions == 1
    assert not any(still.moved_forward(event, collided=False) for event in safe_events[3:])
    with pytest.raises(ValueError, match="retrain_growth must be more than 1 .* got 1.0"):
        ShieldLearner(retrain_growth=1.0)


def test_the_safe_moves_made_after_the_last_collision_mend_the_shield_s_false_vetoes():
    """Three collisions early and none after: a shield trained on collisions only keeps the vetoes it got wrong
    then; retrained as the safe moves pile up, it calls fewer than half as many safe events of the
    paper's world collisions (and so for each of six draws of the events)."""
    from collision_learner.core.events import test_events, true_labels
    events = test_events(3, (20,))
    labels = true_labels(events)
    rng = np.random.default_rng(0)
    collisions = [tuple(event) for event in events[labels == 1][rng.choice(int(labels.sum()), 3, replace=False)]]
    safe = [tuple(event) for event in events[labels == 0][rng.choice(int((labels == 0).sum()), 2_000, replace=False)]]
    false_vetoes = {}
    for growth in (2.0, None):
        learner = ShieldLearner(retrain_growth=growth)
        for event in safe[:200]:                    # before its first crash, nothing trains it
            learner.moved_forward(event, collided=False)
        for event in collisions:
            learner.moved_forward(event, collided=True)
        for event in safe[200:]:
            learner.moved_forward(event, collided=False)
        false_vetoes[growth] = learner.evaluate().false_positives
    assert false_vetoes[2.0] < false_vetoes[None] / 2, false_vetoes


def test_shields_in_one_process_can_share_one_learner():
    first = LearnedShield(gymnasium.make("UavGrid-v0"))
    second = LearnedShield(gymnasium.make("UavGrid-v0", map_seed=1), learner=first.learner)
    always_forward(first, 2_000)
    moves, collisions = first.learner.forward_moves, first.learner.collisions
    steps = always_forward(second, 2_000, seed=1)
    assert second.learner is first.learner and first.learner.forward_moves > moves
    # the second map is protected by what the first taught: it vetoes there, and crashes less than the first did
    assert any(step[1] for step in steps) and sum(step[4] for step in steps) < collisions, collisions
    assert math.isfinite(second.learner.judge(tuple(second.learner.memory.arrays()[0][0].tolist())).probability)


@pytest.mark.slow
def test_ppo_and_dqn_learn_inside_make_vec_env_behind_shields():
    """PPO's two environments share one learner (one process: a DummyVecEnv), DQN's has its own."""
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.env_util import make_vec_env
    shared = LearnedShield(UavGridEnv()).learner
    envs = make_vec_env("UavGrid-v0", n_envs=2, seed=0, wrapper_class=LearnedShield,
                        wrapper_kwargs={"learner": shared})
    PPO("MlpPolicy", envs, n_steps=256, batch_size=64, seed=0, device="cpu").learn(1_024)
    assert all(env.learner is shared for env in envs.envs) and shared.collisions >= 1
    assert all(env.interventions > 0 for env in envs.envs)
    alone = make_vec_env("UavGrid-v0", n_envs=1, seed=0, wrapper_class=LearnedShield)
    DQN("MlpPolicy", alone, learning_starts=200, seed=0, device="cpu").learn(2_000)
    assert alone.envs[0].learner is not shared and alone.envs[0].learner.collisions >= 1


def test_once_trained_the_shield_judges_events_it_never_met_unless_told_to_explore_them():
    """A collision event no move of the run ever met: vetoed by the network's generalisation by default, let
    through (explored, as the learner's walk does) with veto_scope="trained"."""
    judging, exploring = (LearnedShield(gymnasium.make("UavGrid-v0"), veto_scope=scope) for scope in ("all", "trained"))
    for shield in (judging, exploring):
        always_forward(shield, 3_000)
    unseen = next(event for event in ((20, 20, reading, speed) for reading in (1, 2) for speed in (2, 3))
                  if event not in judging.learner.memory and event not in exploring.learner.memory)
    assert judging.learner.judge(unseen).veto and judging.learner.judge(unseen).judged
    assert not exploring.learner.judge(unseen).veto and not exploring.learner.judge(unseen).judged


def test_the_probability_in_info_is_of_the_event_the_action_was_chosen_from():
    shield = LearnedShield(gymnasium.make("UavGrid-v0"))
    observation, _ = shield.reset(seed=0)
    chosen_from = event_of(observation)
    observation, _, _, _, info = shield.step(FORWARD)                 # before any collision: nothing is judged
    assert not info["shield_judged"] and event_of(observation) != chosen_from
    assert info["shield_probability"] == shield.learner.guess(chosen_from)


@pytest.mark.parametrize("substitute", ["first", "random"])
def test_the_step_info_says_which_action_was_taken_the_first_safe_one_each_time_or_one_drawn(substitute):
    shield = LearnedShield(gymnasium.make("UavGrid-v0"), substitute=substitute)
    steps = always_forward(shield, 3_000)
    shield.reset(seed=0)
    taken = []
    for _ in range(2_000):
        _, _, terminated, truncated, info = shield.step(FORWARD)
        taken.append((info["shield_intervened"], info["shield_action"]))
        if terminated or truncated:
            shield.reset()
    assert any(step[2] for step in steps) and any(intervened for intervened, _ in taken)
    assert all(action == FORWARD for intervened, action in taken if not intervened)
    replacements = {action for intervened, action in taken if intervened}
    safe = shield.protocol.safe_actions
    assert replacements == ({safe[0]} if substitute == "first" else set(safe)), replacements


def test_a_substitute_it_does_not_know_is_refused_in_one_line():
    with pytest.raises(ValueError) as refused:
        LearnedShield(gymnasium.make("UavGrid-v0"), substitute="left")
    assert str(refused.value) == ("LearnedShield: substitute must be one of 'first', 'random', 'least-feared', "
                                  "got 'left'")


@pytest.mark.parametrize("algorithm", ["PPO", "DQN"])
def test_an_agent_stores_a_replaced_step_as_the_action_the_shield_took(algorithm):
    """With LearnFromShieldActions, the rollout (PPO, with the log-probability of that action under the policy
    that collected it) and the replay buffer (DQN) hold what was done, in each of two environments."""
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env

    from collision_learner.shield.sb3 import LearnFromShieldActions
    shared = LearnedShield(UavGridEnv()).learner
    always_forward(LearnedShield(UavGridEnv(), learner=shared), 3_000)          # it has learnt the map's collisions
    envs = make_vec_env("UavGrid-v0", n_envs=2, seed=0, wrapper_class=LearnedShield, wrapper_kwargs={"learner": shared})
    taken, stored = [], {}

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            taken.append([(info["shield_intervened"], info["shield_action"]) for info in self.locals["infos"]])
            return True

        def _on_rollout_end(self) -> None:                       # PPO: before the policy that collected changes
            if algorithm == "PPO":
                buffer = self.model.rollout_buffer
                with torch.no_grad():
                    _, log_probs, _ = self.model.policy.evaluate_actions(
                        torch.as_tensor(buffer.observations.reshape(-1, buffer.observations.shape[-1])),
                        torch.as_tensor(buffer.actions.reshape(-1)))
                stored["actions"] = buffer.actions[:, :, 0].copy()
                stored["log_probs_agree"] = np.allclose(log_probs.numpy(), buffer.log_probs.reshape(-1), atol=1e-5)

    if algorithm == "PPO":
        PPO("MlpPolicy", envs, n_steps=64, batch_size=64, seed=0, device="cpu").learn(
            128, callback=[LearnFromShieldActions(), Record()])
        assert stored["log_probs_agree"]
    else:
        agent = DQN("MlpPolicy", envs, learning_starts=1_000, seed=0, device="cpu")
        agent.learn(128, callback=[LearnFromShieldActions(), Record()])
        stored["actions"] = agent.replay_buffer.actions[:64, :, 0]
    taken = np.array(taken)
    assert taken[:, :, 0].sum() > 0                                            # the shield replaced some steps
    assert (stored["actions"] == taken[:, :, 1]).all()


def test_the_shield_trains_with_the_training_config_it_is_given():
    weighted, unweighted = (LearnedShield(UavGridEnv(), training_config=TrainingConfig(balance_classes=balance))
                            for balance in (True, False))
    assert weighted.learner.trainer.config.balance_classes and not unweighted.learner.trainer.config.balance_classes


@pytest.mark.parametrize("risk", [0.5, 0.2])
def test_the_ideal_shield_vetoes_exactly_the_forward_moves_the_truth_finds_more_than_risk_likely_to_collide(risk):
    """On a map of random movers, always driving forward: replaced exactly where the truth is above risk, and a
    collision only where it was not."""
    shield = ideal_shield(UavGridEnv(mover_count=4), risk=risk)
    shield.reset(seed=0)
    judged = []
    for _ in range(4_000):
        truth = shield.unwrapped.world.collision_probability()
        _, _, terminated, truncated, info = shield.step(FORWARD)
        judged.append((truth, info["shield_intervened"], info["collided"]))
        if terminated or truncated:
            shield.reset()
    assert all(intervened == (truth > risk) for truth, intervened, _ in judged)
    assert all(0 < truth <= risk for truth, _, collided in judged if collided)
    assert any(collided for _, _, collided in judged) and any(0 < truth < 1 for truth, _, _ in judged)


@pytest.mark.slow
def test_the_readings_ideal_shield_judges_alike_every_state_whose_readings_are_alike():
    """What one forward sensor cannot see (a random mover beside the path), it does not know: the same event gets
    the same decision wherever it is met, where the world's truth tells such states apart."""
    env = UavGridEnv(mover_count=4)
    means = readings_means_of(env, 0.1, 0, 20_000)
    readings, truth = ideal_shield(env, risk=0.1, readings=means), ideal_shield(UavGridEnv(mover_count=4), risk=0.1)
    decisions, true_decisions = {}, {}
    for shield, seen in ((readings, decisions), (truth, true_decisions)):
        observation, _ = shield.reset(seed=0)
        for _ in range(3_000):
            event = event_of(observation)
            observation, _, terminated, truncated, info = shield.step(FORWARD)
            seen.setdefault(event, set()).add(info["shield_intervened"])
            if terminated or truncated:
                observation, _ = shield.reset()
    known = {event: outcomes for event, outcomes in decisions.items() if event in means}   # the others: the truth
    assert len(known) > len(decisions) / 2, f"{len(known)} of the {len(decisions)} events met have a mean"
    assert all(len(outcomes) == 1 for outcomes in known.values())
    assert any(len(outcomes) == 2 for event, outcomes in true_decisions.items() if event in means)
    assert any(True in outcomes for outcomes in known.values())
