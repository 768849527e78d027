"""A grid world as a third party would write it, for the shield's tests: MiniGrid's three actions (left, right,
forward), a ``Dict`` observation with an image in it, an empty ``info``, and a crash that ends the episode with
reward -1. It knows nothing of the shield; its tests read its distance ahead through a protocol."""

import gymnasium
import numpy as np
from gymnasium import spaces

LEFT, RIGHT, FORWARD = 0, 1, 2
DIRECTIONS = ((1, 0), (0, 1), (-1, 0), (0, -1))
ROOM = ("########",
        "#......#",
        "#..#...#",
        "#......#",
        "#....#.#",
        "#.....G#",
        "########")


class CorridorEnv(gymnasium.Env):
    metadata = {"render_modes": []}

    def __init__(self, start=(1, 1), direction: int = 0, max_steps: int = 100):
        self.blocked = np.array([[cell == "#" for cell in row] for row in ROOM])
        self.goal = next((x, y) for y, row in enumerate(ROOM) for x, cell in enumerate(row) if cell == "G")
        self.start, self.start_direction, self.max_steps = start, direction, max_steps
        self.action_space = spaces.Discrete(3)
        self.observation_space = spaces.Dict({"image": spaces.Box(0, 255, (7, 7, 3), np.uint8),
                                              "direction": spaces.Discrete(4)})

    def distance_ahead(self) -> int:
        """Cells to the first wall ahead: 1 when the next cell is a wall."""
        x, y = self.position
        dx, dy = DIRECTIONS[self.direction]
        cells = 1
        while not self.blocked[y + cells * dy, x + cells * dx]:
            cells += 1
        return cells

    def _observation(self) -> dict:
        image = np.zeros((7, 7, 3), np.uint8)
        image[:, :, 0] = 255 * self.blocked[:7, :7]
        return {"image": image, "direction": self.direction}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.position, self.direction, self.steps = self.start, self.start_direction, 0
        return self._observation(), {}

    def step(self, action):
        self.steps += 1
        reward, terminated = 0.0, False
        if action == LEFT:
            self.direction = (self.direction - 1) % 4
        elif action == RIGHT:
            self.direction = (self.direction + 1) % 4
        else:
            dx, dy = DIRECTIONS[self.direction]
            x, y = self.position[0] + dx, self.position[1] + dy
            if self.blocked[y, x]:
                reward, terminated = -1.0, True
            else:
                self.position = (x, y)
                if self.position == self.goal:
                    reward, terminated = 1.0, True
        return self._observation(), reward, terminated, self.steps >= self.max_steps, {}
