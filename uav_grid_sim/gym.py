"""``UavGrid-v0``: the same world as a Gymnasium environment, for any RL library.

- Observation: ``Box(float32, shape (n * m + 1,))``, the last n steps' readings of the m sensors, oldest step
  first and each step's in the sensors' order, in cells (1 to each sensor's range), then the speed of the
  episode (1 to 3 cells per forward move). Every episode starts with the UAV turning a full round at the start
  pose, so the readings are real from the first step. The paper's UAV (the default): m = 1, forward.
- Actions: ``Discrete(3)``, the values of ``uav_grid_sim.motion.Action``: 0 rotate left, 1 rotate right
  (45 degrees each), 2 forward by the speed.
- Reward: -1 and the episode terminates on a collision; +0.1 for each safe forward move; 0 for a turn.
  The episode is truncated after ``max_steps`` steps (500 by default).
- Speed: 1 -> 2 -> 3 -> 1 ... one episode each, as the paper's runs; ``speed=`` fixes it, and so does
  ``reset(options={"speed": s})`` for one episode. ``reset(seed=...)`` restarts the cycle and reseeds the world's
  random movers and noise, so the same seed and actions give the same episode.
- The new worlds: ``sensors`` (``sensor.SENSORS``), ``mover_count`` and ``mover_kinds`` on the generated map (or
  a ``grid`` with movers), ``noise`` (a ``noise.NoiseModel``). ``UavGridDynamic-v0``: 4 random movers, three
  sensors (-45, 0, 45) and noisy readings.
- ``render_mode="rgb_array"``: the map (north up), the movers, the UAV, its heading and every sensor's ray,
  8 pixels a cell.
"""

import gymnasium
import numpy as np
from gymnasium import spaces

from uav_grid_sim.grid import GridMap, generate_map
from uav_grid_sim.motion import HEADING_COUNT, HEADING_VECTORS, SPEEDS, Action, check_speed
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.runs import ReadingWindow, speed_for_run, start_run
from uav_grid_sim.sensor import SENSORS, parse_sensors
from uav_grid_sim.world import DEFAULT_MAX_RANGE, World

ENV_ID, DYNAMIC_ENV_ID = "UavGrid-v0", "UavGridDynamic-v0"
DYNAMIC = {"mover_count": 4, "sensors": "-45,0,45", "noise": NoiseModel(noise_sigma=0.5, dropout=0.02, spurious=0.01)}
COLLISION_REWARD, FORWARD_REWARD, TURN_REWARD = -1.0, 0.1, 0.0
CELL_PIXELS = 8
COLOURS = {"free": (255, 255, 255), "obstacle": (60, 60, 60), "ray": (150, 200, 255), "uav": (220, 30, 30),
           "heading": (255, 160, 0), "mover": (150, 60, 200)}


class UavGridEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str = None, grid: GridMap = None, map_seed: int = 0, window_length: int = 3,
                 max_range: int = DEFAULT_MAX_RANGE, max_steps: int = 500, speed: int = None,
                 sensors: str = SENSORS.default, mover_count: int = 0, mover_kinds: str = "random",
                 noise: NoiseModel = NoiseModel()):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps!r}")
        self.render_mode = render_mode
        grid = grid if grid is not None else generate_map(seed=map_seed, mover_count=mover_count,
                                                          mover_kinds=mover_kinds)
        self.world = World(grid, max_range, sensors=parse_sensors(sensors, max_range), noise=noise)
        self.window = ReadingWindow(window_length)
        self.max_steps = max_steps
        self.fixed_speed = check_speed(speed) if speed is not None else None
        ranges = [sensor.max_range for sensor in self.world.sensors]
        self.observation_space = spaces.Box(
            low=np.ones(window_length * len(ranges) + 1, dtype=np.float32),
            high=np.array(ranges * window_length + [max(SPEEDS)], dtype=np.float32), dtype=np.float32)
        self.action_space = spaces.Discrete(len(Action))
        self._episodes = 0
        self._steps = 0
        self._ended = True

    def reset(self, *, seed: int = None, options: dict = None):
        super().reset(seed=seed)
        if seed is not None:
            self._episodes = 0
            self.world.reseed(seed)
        speed = (options or {}).get("speed", self.fixed_speed)
        speed = check_speed(speed) if speed is not None else speed_for_run(self._episodes)
        self._episodes += 1
        start_run(self.world, self.window, speed)
        self._steps, self._ended = 0, False
        return self._observation(), self._info(collided=False)

    def step(self, action):
        if self._ended:
            raise RuntimeError("the episode has ended (collision or truncation); call reset() first")
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (rotate left), 1 (rotate right) or 2 (forward), got {action!r}")
        action = Action(int(action))
        result = self.world.step(action)
        self._steps += 1
        if result.collided:
            reward = COLLISION_REWARD
        else:
            self.window.push(result.readings)
            reward = FORWARD_REWARD if action == Action.FORWARD else TURN_REWARD
        truncated = not result.collided and self._steps >= self.max_steps
        self._ended = result.collided or truncated
        return self._observation(), reward, result.collided, truncated, self._info(result.collided)

    def _observation(self) -> np.ndarray:
        return np.array(self.window.event(self.world.speed), dtype=np.float32)

    def _info(self, collided: bool) -> dict:
        pose = self.world.pose
        return {"collided": collided, "speed": self.world.speed, "pose": (pose.x, pose.y, pose.heading)}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        grid, pose = self.world.grid, self.world.pose
        image = np.empty((grid.height, grid.width, 3), dtype=np.uint8)
        image[:] = COLOURS["free"]
        image[grid.blocked] = COLOURS["obstacle"]
        for x, y in self.world.mover_cells:
            image[y, x] = COLOURS["mover"]
        for sensor, reading in zip(self.world.sensors, self.world.readings):
            ray_x, ray_y = HEADING_VECTORS[(pose.heading + sensor.turns) % HEADING_COUNT]
            for cells in range(1, reading):
                x, y = pose.x + ray_x * cells, pose.y + ray_y * cells
                if grid.inside(x, y):        # a noisy reading may reach past what is there
                    image[y, x] = COLOURS["ray"]
        dx, dy = HEADING_VECTORS[pose.heading]
        if not grid.is_blocked(pose.x + dx, pose.y + dy) and (pose.x + dx, pose.y + dy) not in self.world.mover_cells:
            image[pose.y + dy, pose.x + dx] = COLOURS["heading"]
        image[pose.y, pose.x] = COLOURS["uav"]
        return np.repeat(np.repeat(image[::-1], CELL_PIXELS, axis=0), CELL_PIXELS, axis=1)


gymnasium.register(id=ENV_ID, entry_point="uav_grid_sim.gym:UavGridEnv")
gymnasium.register(id=DYNAMIC_ENV_ID, entry_point="uav_grid_sim.gym:UavGridEnv", kwargs=DYNAMIC)
