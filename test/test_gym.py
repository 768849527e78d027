"""UavGrid-v0: the Gymnasium environment over the same world."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from uav_grid_sim.runs import ReadingWindow, start_run
from uav_grid_sim.grid import generate_map, parse_map
from uav_grid_sim.gym import COLOURS, CELL_PIXELS, DYNAMIC_ENV_ID, ENV_ID, UavGridEnv
from uav_grid_sim.motion import Action
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.world import World

LEFT, RIGHT, FORWARD = Action.ROTATE_LEFT, Action.ROTATE_RIGHT, Action.FORWARD


def test_registered_env_passes_the_gymnasium_checker():
    env = gymnasium.make(ENV_ID, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    assert env.observation_space.shape == (4,) and env.observation_space.dtype == np.float32
    assert list(env.observation_space.high) == [20, 20, 20, 3] and env.action_space.n == 3


def test_first_observation_is_the_window_after_the_core_full_turn():
    env = UavGridEnv(map_seed=0)
    observation, info = env.reset(seed=3)
    window = ReadingWindow(3)
    start_run(World(generate_map(seed=0)), window, speed=1)
    assert observation.tolist() == list(window.event(1)) and info["speed"] == 1


def test_speed_cycles_per_episode_and_a_seed_restarts_the_cycle():
    env = UavGridEnv()
    speeds = [env.reset(seed=0 if k == 0 else None)[1]["speed"] for k in range(4)]
    assert speeds == [1, 2, 3, 1]
    assert env.reset(seed=0)[1]["speed"] == 1
    assert env.reset(options={"speed": 3})[0][-1] == 3
    assert [UavGridEnv(speed=2).reset()[1]["speed"] for _ in range(2)] == [2, 2]


def test_rewards_termination_and_truncation(box_map):
    env = UavGridEnv(grid=box_map, max_range=20, max_steps=4)
    observation, _ = env.reset(options={"speed": 3})
    assert observation[-2] == 6                       # facing east after the full turn, 6 cells to the wall
    assert env.step(int(LEFT))[1:4] == (0.0, False, False)
    assert env.step(int(RIGHT))[1:4] == (0.0, False, False)
    observation, reward, terminated, truncated, info = env.step(int(FORWARD))
    assert (observation[-2], reward, terminated, truncated) == (3, pytest.approx(0.1), False, False)
    observation, reward, terminated, truncated, info = env.step(int(FORWARD))   # reading 3 <= speed 3
    assert (reward, terminated, truncated, info["collided"]) == (-1.0, True, False, True)
    env.reset(options={"speed": 1})
    results = [env.step(int(LEFT)) for _ in range(4)]
    assert [r[3] for r in results] == [False, False, False, True] and not any(r[2] for r in results)


def test_same_seed_and_actions_give_the_same_episode():
    def episode():
        env = UavGridEnv()
        observations = [env.reset(seed=7)[0]]
        actions = np.random.default_rng(1).integers(3, size=200)
        for action in actions:
            observation, _, terminated, truncated, _ = env.step(int(action))
            observations.append(observation)
            if terminated or truncated:
                observations.append(env.reset()[0])
        return np.array(observations)

    assert np.array_equal(episode(), episode())


def test_bad_input_is_refused_with_the_value_named():
    env = UavGridEnv()
    env.reset()
    with pytest.raises(ValueError, match="got 3"):
        env.step(3)
    with pytest.raises(ValueError, match="speed must be one of .* got 4"):
        env.reset(options={"speed": 4})
    with pytest.raises(ValueError, match="max_steps must be at least 1, got 0"):
        UavGridEnv(max_steps=0)
    with pytest.raises(ValueError, match="render_mode"):
        UavGridEnv(render_mode="human")
    ended = UavGridEnv(max_steps=1)
    ended.reset()
    ended.step(int(LEFT))
    with pytest.raises(RuntimeError, match="call reset"):
        ended.step(int(LEFT))


def test_rgb_frame_shows_the_uav_its_heading_and_ray(box_map):
    env = UavGridEnv(grid=box_map, render_mode="rgb_array")
    env.reset()
    frame = env.render()
    assert frame.shape == (5 * CELL_PIXELS, 7 * CELL_PIXELS, 3) and frame.dtype == np.uint8

    def cell(x, y):        # row 0 of the frame is the northern row
        return tuple(frame[(box_map.height - 1 - y) * CELL_PIXELS, x * CELL_PIXELS])

    assert cell(1, 1) == COLOURS["uav"] and cell(2, 1) == COLOURS["heading"]
    assert cell(3, 1) == COLOURS["ray"] and cell(6, 1) == COLOURS["ray"]
    assert cell(1, 3) == COLOURS["free"]


@pytest.mark.parametrize("options", [
    {"id": DYNAMIC_ENV_ID},
    {"id": ENV_ID, "mover_count": 6, "mover_kinds": "patrol,bounce", "sensors": "0,90:8,-90:8"},
    {"id": ENV_ID, "noise": NoiseModel(noise_sigma=1.0, dropout=0.1, spurious=0.1)},
])
def test_the_new_worlds_pass_the_gymnasium_checker_and_observe_every_sensor(options):
    options = dict(options)
    env = gymnasium.make(options.pop("id"), render_mode="rgb_array", **options)
    check_env(env.unwrapped, skip_render_check=False)
    sensors = env.unwrapped.world.sensors
    assert env.observation_space.shape == (3 * len(sensors) + 1,)
    assert list(env.observation_space.high) == [sensor.max_range for sensor in sensors] * 3 + [3]


def test_a_dynamic_episode_is_the_same_for_the_same_seed_and_actions():
    def episode():
        env = gymnasium.make(DYNAMIC_ENV_ID)
        observations = [env.reset(seed=7)[0]]
        for action in np.random.default_rng(1).integers(3, size=300):
            observation, _, terminated, truncated, _ = env.step(int(action))
            observations.append(observation)
            if terminated or truncated:
                observations.append(env.reset()[0])
        return np.array(observations), env.unwrapped.world.mover_cells

    (first, movers), (second, movers_again) = episode(), episode()
    assert np.array_equal(first, second) and movers == movers_again


def test_rgb_frame_shows_the_movers_and_every_ray():
    grid = parse_map(".......\n.......\n.S.....\n.......\n.......\n" + "mover patrol 6 3 N 1\n")
    env = UavGridEnv(grid=grid, render_mode="rgb_array", sensors="0,90")
    env.reset()
    frame = env.render()

    def cell(x, y):
        return tuple(frame[(grid.height - 1 - y) * CELL_PIXELS, x * CELL_PIXELS])

    mover_x, mover_y = env.unwrapped.world.mover_cells[0]
    assert cell(mover_x, mover_y) == COLOURS["mover"]
    assert cell(1, 3) == COLOURS["ray"] and cell(1, 4) == COLOURS["ray"]          # the left sensor, north
    assert cell(3, 2) == COLOURS["ray"] and cell(mover_x + 1, 2) == COLOURS["free"]   # forward, up to the mover
