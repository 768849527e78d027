"""How an environment fits the shield: which actions can crash and which may replace them, how the event is read
(the observation itself, or the environment's own sensors through a function), and how a collision is signalled.
``UavGrid-v0`` fits out of the box (``protocol_of``); any other environment passes its own ``ShieldProtocol``,
and one that does not fit is refused in one line, at construction or at the first step."""

import math
from dataclasses import dataclass
from typing import Callable, Optional

import gymnasium
import numpy as np
from gymnasium import spaces

from collision_learner.core.model import ModelConfig, scale_events
from uav_grid_sim.motion import ROTATIONS, SPEEDS, Action
from uav_grid_sim.runs import ReadingWindow
from uav_grid_sim.sensor import sensors_text


@dataclass(frozen=True)
class ShieldProtocol:
    """``readings(observation, info)``: the environment's own sensors now, one value per sensor of ``sensors`` (a
    distance in any unit: ``cell`` of them make one cell of the learner's, so a value in (0, cell] is 1 cell); the
    agent keeps its own observation. Without it the observation is the event itself (its last ``window_length``
    steps' readings of each sensor in cells, then the speed), as ``UavGrid-v0``'s is.

    ``judged_actions``: the actions that can crash (by default ``forward_action`` alone). With ``readings`` the
    event ends with the action's place among them (1, 2, ...), as the paper's ends with the speed, so one model
    judges each.

    ``horizon``: a collision within this many steps of a judged move counts against it (1: only in the move's own
    step, the paper's). Where a crash follows a move some steps later (a car closing on the one ahead crashes
    after the brakes come on), the moves that led to it must be feared, not the last one alone."""
    forward_action: int
    safe_actions: tuple             # what may replace a vetoed action (the first, or one drawn: SUBSTITUTE)
    window_length: int
    sensors: str                    # the ``sensors`` setting, each with its range: "0:20", "-45:20,0:20,45:20"
    collision_key: Optional[str] = "collided"   # info[collision_key] is true on a collision
    collision_reward: Optional[float] = None    # without a key: a termination with this reward is a collision
    readings: Optional[Callable] = None
    cell: float = 1.0
    judged_actions: tuple = ()
    horizon: int = 1

    def __post_init__(self):
        if not (isinstance(self.horizon, int) and self.horizon >= 1):
            raise ValueError(f"a ShieldProtocol's horizon must be a whole number of steps, 1 or more, "
                             f"got {self.horizon!r}")
        if (self.collision_key is None) == (self.collision_reward is None):
            raise ValueError("a ShieldProtocol signals a collision one way: collision_key (an info key) or "
                             "collision_reward (a termination with that reward)")
        if not (isinstance(self.cell, (int, float)) and math.isfinite(self.cell) and self.cell > 0):
            raise ValueError(f"a ShieldProtocol's cell must be a positive number of the readings' units, "
                             f"got {self.cell!r}")
        judged = self.judged
        if len(set(judged)) != len(judged):
            raise ValueError(f"a ShieldProtocol judges distinct actions, got judged_actions {self.judged_actions}")
        if len(judged) > 1 and self.readings is None:
            raise ValueError("a ShieldProtocol that judges several actions reads the event with readings=...: "
                             "an observation that is the event ends with the speed, not the action")
        if set(judged) & set(self.safe_actions) or not self.safe_actions:
            raise ValueError(f"LearnedShield: safe_actions {tuple(self.safe_actions)} must be one or more actions "
                             f"other than the judged ones {judged}")

    @property
    def judged(self) -> tuple:
        return tuple(self.judged_actions) or (self.forward_action,)

    def model_config(self, risk: float) -> ModelConfig:
        moves = len(SPEEDS) if self.readings is None else len(self.judged)
        return ModelConfig(window_length=self.window_length, sensors=self.sensors, risk=risk, moves=moves)

    def collided(self, reward: float, terminated: bool, info: dict) -> bool:
        if self.collision_key is None:
            return bool(terminated and reward == self.collision_reward)
        if self.collision_key not in info:
            keys = ", ".join(sorted(info)) or "none"
            raise ValueError(f"LearnedShield: the environment's step info has no {self.collision_key!r} key, which "
                             f"its ShieldProtocol says signals a collision (it has: {keys})")
        return bool(info[self.collision_key])


def protocol_of(env: gymnasium.Env) -> ShieldProtocol:
    """``UavGrid-v0``'s protocol, read from the environment itself (its window and sensors); a ValueError for any
    other environment, which must pass its own."""
    from uav_grid_sim.gym import UavGridEnv
    grid_env = env.unwrapped
    if not isinstance(grid_env, UavGridEnv):
        name = env.spec.id if env.spec is not None else type(grid_env).__name__
        raise ValueError(f"LearnedShield: {name} is not UavGrid-v0; pass protocol=ShieldProtocol(...) saying its "
                         f"forward action, the actions that may replace it, its window and sensors (and, to read "
                         f"them from the environment, readings=...), and how a collision is signalled")
    return ShieldProtocol(forward_action=int(Action.FORWARD), safe_actions=tuple(int(a) for a in ROTATIONS),
                          window_length=grid_env.window.length, sensors=sensors_text(grid_env.world.sensors))


def event_of(observation) -> tuple:
    """An observation as the event the learner stores and judges: its readings, then the speed, as ints."""
    return tuple(int(value) for value in observation)


def check_fits(env: gymnasium.Env, protocol: ShieldProtocol, config: ModelConfig) -> None:
    """A ValueError in one line saying what does not fit."""
    actions, observations = env.action_space, env.observation_space
    if not isinstance(actions, spaces.Discrete):
        raise ValueError(f"LearnedShield: the action space is {actions}, expected Discrete")
    for action in (*protocol.judged, *protocol.safe_actions):
        if not actions.contains(action):
            raise ValueError(f"LearnedShield: action {action} of the protocol is not in the action space {actions}")
    if protocol.readings is None and (not isinstance(observations, spaces.Box)
                                      or observations.shape != (config.event_width,)):
        raise ValueError(f"LearnedShield: the observation space is {observations}, expected a Box of shape "
                         f"({config.event_width},): {config.window_length} steps x {len(config.sensor_list)} "
                         f"sensors' readings, then the speed; or give the protocol readings=... to read the "
                         f"environment's own sensors")


class EventReader:
    """The events of one episode as the protocol reads them; a value out of range is a ValueError in one line."""

    def __init__(self, protocol: ShieldProtocol, config: ModelConfig):
        self.protocol, self.config = protocol, config
        self.window = ReadingWindow(config.window_length)
        self._observed = None

    def start(self, observation, info: dict) -> None:
        """A new episode: with ``readings``, its window starts filled with its first readings."""
        self._observed = observation
        if self.protocol.readings is None:
            self._check(event_of(observation))
            return
        self.window.fill(self._cells(observation, info))

    def step(self, observation, info: dict) -> None:
        self._observed = observation
        if self.protocol.readings is None:
            self._check(event_of(observation))
        else:
            self.window.push(self._cells(observation, info))

    def event(self, action: int) -> tuple:
        """The event of ``action`` (one of the judged) from the last observation."""
        if self.protocol.readings is None:
            return event_of(self._observed)
        return self.window.event(self.protocol.judged.index(action) + 1)

    def _check(self, event: tuple) -> None:
        try:
            scale_events(np.array([event]), self.config)
        except ValueError as error:
            raise ValueError(f"LearnedShield: the observation {list(event)} is not an event: {error}") from None

    def _cells(self, observation, info: dict) -> tuple:
        values = tuple(self.protocol.readings(observation, info))
        sensors, cell = self.config.sensor_list, self.protocol.cell
        if len(values) != len(sensors):
            raise ValueError(f"LearnedShield: the protocol's readings gave {len(values)} values, expected one for "
                             f"each of the {len(sensors)} sensors {self.protocol.sensors!r}")
        cells = []
        for value, sensor in zip(values, sensors):
            top = sensor.max_range * cell
            if not (isinstance(value, (int, float, np.number)) and 0 < value <= top):
                raise ValueError(f"LearnedShield: the protocol's readings gave {value!r} for the sensor at "
                                 f"{sensor.angle} degrees, expected a distance above 0 and at most {top:g} "
                                 f"({sensor.max_range} cells of {cell:g})")
            cells.append(math.ceil(value / cell))
        return tuple(cells)
