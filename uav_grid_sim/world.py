"""The UAV in its world: one action per step, the readings after it, movers, and collisions.

A step, in this order: the UAV reads and chooses (the readings of the previous step), then every mover moves,
then the UAV's action is resolved against where everything is now. So a reading may be one mover step stale. A
forward move at speed s collides when any cell 1 to s ahead is blocked (an obstacle, the edge or a mover); the
UAV then stays put and the run ends. In the paper's world (no movers, exact readings) that is exactly "the
forward reading d <= s".
"""

from dataclasses import dataclass

import numpy as np

from uav_grid_sim import movers
from uav_grid_sim.grid import GridMap, MapSpec
from uav_grid_sim.motion import HEADING_COUNT, HEADING_VECTORS, SPEEDS, Action, Pose, check_speed
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.sensor import MAX_RANGE, SENSORS, Sensor, parse_sensors, range_table
from uav_grid_sim.settings import config_from_parameters

DEFAULT_MAX_RANGE = MAX_RANGE.default
DRAWS = 4096


@dataclass(frozen=True)
class StepResult:
    pose: Pose
    readings: tuple          # one per sensor, in the world's sensors' order
    collided: bool


class World:
    def __init__(self, grid: GridMap, max_range: int = DEFAULT_MAX_RANGE, speed: int = 1, sensors: tuple = None,
                 noise: NoiseModel = NoiseModel(), seed: int = 0):
        """``sensors``: ``sensor.parse_sensors``'s; the paper's one forward sensor of ``max_range`` by default.
        ``seed``: the random movers' and the noise's streams (two of their own, so noise leaves the movers' paths
        as they are)."""
        self.grid = grid
        self.max_range = max_range
        self.sensors = tuple(sensors) if sensors is not None else (Sensor(0, max_range),)
        tables = {cells: range_table(grid, cells) for cells in {sensor.max_range for sensor in self.sensors}}
        self._tables = [tables[sensor.max_range] for sensor in self.sensors]
        self._clearance = range_table(grid, max(SPEEDS) + 1)   # the cells free ahead, for the static part of a move
        self._free = frozenset(zip(*np.nonzero(~grid.blocked.T))) if grid.movers else frozenset()   # (x, y)
        self.noise = noise
        # the paper's UAV: its reading is one table lookup, and the world's step must cost no more than it did
        self._lookup_only = len(self.sensors) == 1 and not grid.movers and noise.exact
        self._lookup = np.roll(self._tables[0], -self.sensors[0].turns, axis=0)    # [UAV's heading, y, x]
        self.reseed(seed)
        self.speed = check_speed(speed)
        self.reset()

    def reseed(self, seed: int) -> None:
        """The random movers' and the noise's streams, afresh from ``seed``."""
        mover_seed, noise_seed = np.random.SeedSequence(seed).spawn(2)
        self._mover_rng, self._noise_rng = np.random.default_rng(mover_seed), np.random.default_rng(noise_seed)
        self._uniform, self._draws_left = [], 0

    @property
    def forward(self) -> int:
        """The index of the forward sensor in ``sensors`` and ``readings``."""
        return next(index for index, sensor in enumerate(self.sensors) if sensor.angle == 0)

    @property
    def reading(self) -> int:
        """The forward sensor's last reading."""
        return self.readings[self.forward]

    @property
    def mover_cells(self) -> list:
        return [state.cell for state in self.movers]

    def reset(self) -> tuple:
        """Back to the start pose, the movers to theirs; returns the readings there."""
        self.pose = self.grid.start
        self.crashed = False
        self.movers = [movers.start_state(spec) for spec in self.grid.movers]
        self.readings = self._read()
        return self.readings

    def set_speed(self, speed: int) -> None:
        self.speed = check_speed(speed)

    def step(self, action: Action) -> StepResult:
        if self.crashed:
            raise RuntimeError("the run ended in a collision; reset() the world before stepping again")
        if self.movers:
            self.movers = movers.move_all(self.grid.movers, self.movers, self._free, (self.pose.x, self.pose.y),
                                          self._draw)
        if action == Action.FORWARD:
            pose = self.pose
            if self._clearance[pose.heading, pose.y, pose.x] <= self.speed or (self.movers and self._mover_ahead()):
                self.crashed = True
            else:
                self.pose = pose.advanced(self.speed)
        else:
            self.pose = self.pose.rotated(action)
        pose = self.pose
        self.readings = (int(self._lookup[pose.heading, pose.y, pose.x]),) if self._lookup_only else self._read()
        return StepResult(pose, self.readings, self.crashed)

    @property
    def events_decide_outcomes(self) -> bool:
        """Whether the readings decide what a forward move does (no movers, exact readings): then the all-events
        test set's labels are the truth, and Table I means what the paper's does."""
        return not self.grid.movers and self.noise.exact

    def collision_probability(self) -> float:
        """The truth for the state the world is in: the probability that a forward move now, at the current speed,
        collides (0 or 1 unless random movers are near its path; exact, by enumerating their moves)."""
        if self._clearance[self.pose.heading, self.pose.y, self.pose.x] <= self.speed:
            return 1.0
        if not self.movers:
            return 0.0
        return movers.collision_probability(self.grid.movers, self.movers, self._free, (self.pose.x, self.pose.y),
                                            self._path())

    def _path(self) -> list:
        """The cells a forward move at the current speed crosses, 1 to speed ahead."""
        return [(cell.x, cell.y) for cell in (self.pose.advanced(k) for k in range(1, self.speed + 1))]

    def _mover_ahead(self) -> bool:
        """A mover on a cell 1 to speed ahead."""
        path = self._path()
        return any(state.cell in path for state in self.movers)

    def _draw(self, count: int) -> int:
        """One of ``count`` equally likely options, from uniform numbers drawn DRAWS at a time (one numpy call a
        move would cost more than the move)."""
        if self._draws_left == 0:
            self._uniform, self._draws_left = self._mover_rng.random(DRAWS).tolist(), DRAWS
        self._draws_left -= 1
        return int(self._uniform[self._draws_left] * count)

    def _read(self) -> tuple:
        x, y = self.pose.x, self.pose.y
        if self._lookup_only:
            return (int(self._lookup[self.pose.heading, y, x]),)
        readings = []
        for sensor, table in zip(self.sensors, self._tables):
            heading = (self.pose.heading + sensor.turns) % HEADING_COUNT
            reading = int(table[heading, y, x])
            if self.movers:
                reading = self._nearest_mover(x, y, heading, reading)
            if not self.noise.exact:
                reading = self.noise.read(reading, sensor.max_range, self._noise_rng)
            readings.append(reading)
        return tuple(readings)

    def _nearest_mover(self, x: int, y: int, heading: int, reading: int) -> int:
        """The reading with the movers: the nearest one on the ray, if nearer than the static reading."""
        dx, dy = HEADING_VECTORS[heading]
        for mover_x, mover_y, _ in self.movers:
            cells = max(abs(mover_x - x), abs(mover_y - y))
            if 1 <= cells < reading and (x + cells * dx, y + cells * dy) == (mover_x, mover_y):
                reading = cells
        return reading


def world_of_parameters(parameters: dict) -> World:
    """``grid_sim``'s world as a ROS parameters file gives it (its ``ros__parameters``; what it leaves out at
    the node's defaults): for a check beside the node, in process, of the world it simulates."""
    seed, max_range = int(parameters.get("seed", 0)), int(parameters.get(MAX_RANGE.name, MAX_RANGE.default))
    return World(config_from_parameters(MapSpec, parameters).build(seed), max_range,
                 sensors=parse_sensors(str(parameters.get(SENSORS.name, SENSORS.default)), max_range),
                 noise=config_from_parameters(NoiseModel, parameters), seed=seed)
