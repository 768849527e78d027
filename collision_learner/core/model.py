"""The paper's classifier: a many-to-one LSTM over (x1, ..., xn, speed), one feature per time step (with m sensors,
each step's m readings in turn: n * m + 1 time steps)."""

from dataclasses import asdict, dataclass
from functools import cached_property

import numpy as np
import torch
from torch import nn

from collision_learner.core import lstm_kernel
from uav_grid_sim.motion import SPEEDS
from uav_grid_sim.sensor import MAX_RANGE, SENSORS, parse_sensors
from uav_grid_sim.settings import Setting, check_settings

WINDOW_LENGTH = Setting("window_length", 0, "readings per event (n; the paper's Fig. 1 draws n = 3); 0: 3 from one "
                        "sensor, 1 from several, where a window of 3 makes nearly every event one never met",
                        low=0, high=20, flag="--window")
PAPER_WINDOW, SEVERAL_SENSORS_WINDOW = 3, 1
HIDDEN_SIZE = Setting("hidden_size", 10, "LSTM units", low=1, high=1024, flag="--hidden")
RISK = Setting("risk", 0.5, "collision probability at or above which an event is called a collision and forward is "
               "vetoed (the paper's threshold); takes effect at once", low=0.0, high=1.0, above_low=True,
               below_high=True, runtime=True)
# Cells per input unit, for readings and speed alike, so "reading <= speed" stays a straight line in input space;
# 0.5 learnt fastest of the scales tried (docs/design-notes.md).
INPUT_SCALE = Setting("input_scale", 0.5, "cells per network input unit: readings and speed (both in cells) are "
                      "divided by it before the LSTM", low=0.0, high=1000.0, above_low=True)


@dataclass(frozen=True)
class ModelConfig:
    window_length: int = WINDOW_LENGTH.field()
    max_range: int = MAX_RANGE.field()
    hidden_size: int = HIDDEN_SIZE.field()
    risk: float = RISK.field()
    input_scale: float = INPUT_SCALE.field()
    sensors: str = SENSORS.field()
    # The values an event's last element takes, 1..moves: the speeds; a shield judging more actions than there are
    # speeds ends its events with the action's place among them (shield.protocol), so it is not a setting.
    moves: int = len(SPEEDS)

    def __post_init__(self):
        check_settings(self)
        if not (isinstance(self.moves, int) and self.moves >= 1):
            raise ValueError(f"ModelConfig: moves must be a whole number of 1 or more, got {self.moves!r}")
        if self.window_length == 0:        # frozen: the chosen window is set once, here
            chosen = PAPER_WINDOW if len(self.sensor_list) == 1 else SEVERAL_SENSORS_WINDOW
            object.__setattr__(self, "window_length", chosen)

    @cached_property
    def sensor_list(self) -> tuple:
        """``sensor.Sensor``s, in the order their readings take in each step of an event."""
        return parse_sensors(self.sensors, self.max_range)

    @property
    def ranges(self) -> tuple:
        return tuple(sensor.max_range for sensor in self.sensor_list)

    @property
    def forward(self) -> int:
        """Where the forward sensor's reading is in each step of an event."""
        return next(index for index, sensor in enumerate(self.sensor_list) if sensor.angle == 0)

    @property
    def event_width(self) -> int:
        return self.window_length * len(self.sensor_list) + 1

    def to_dict(self) -> dict:
        return asdict(self)


class CollisionLSTM(nn.Module):
    """The network as PyTorch modules (what model.pt holds, for a user's own tools), whose parameters are views of
    one flat float32 array that the C kernel (``lstm_kernel``) reads and trains in place."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        self.lstm = nn.LSTM(input_size=1, hidden_size=config.hidden_size, batch_first=True)
        self.head = nn.Linear(config.hidden_size, 1)
        self._flat = None

    def forward(self, scaled: torch.Tensor) -> torch.Tensor:
        """(B, n+1) scaled inputs -> (B,) logits; the sigmoid is folded into the loss for stability."""
        outputs, _ = self.lstm(scaled.unsqueeze(-1))
        return self.head(outputs[:, -1]).squeeze(-1)

    def flat_parameters(self) -> np.ndarray:
        """Every parameter in one float32 array, in ``named_parameters()`` order, which the module's tensors are views
        of; packed afresh when they are not (after a deep copy, or once a parameter's tensor was replaced)."""
        parameters = list(self.parameters())
        if not self._shares_flat(parameters):
            self._flat = np.concatenate([p.detach().cpu().numpy().astype(np.float32).ravel() for p in parameters])
            offset = 0
            for parameter in parameters:
                parameter.data = torch.from_numpy(self._flat[offset:offset + parameter.numel()]).view(parameter.shape)
                offset += parameter.numel()
        return self._flat

    def logits(self, inputs: np.ndarray) -> np.ndarray:
        """Logits of scaled events (``scale_events``), one per row, from the C kernel."""
        return lstm_kernel.logits(self.flat_parameters(), self.config.hidden_size, inputs)

    def logits_of_all_events(self) -> np.ndarray:
        """Logits of ``events.all_events(n, max_range)``, in that order, each shared prefix computed once."""
        readings, speeds = scaled_readings_and_speeds(self.config)
        return lstm_kernel.logits_of_all_events(self.flat_parameters(), self.config.hidden_size, readings,
                                                self.config.window_length, speeds)

    def _shares_flat(self, parameters) -> bool:
        if self._flat is None or sum(p.numel() for p in parameters) != self._flat.size:
            return False
        address = self._flat.ctypes.data
        for parameter in parameters:
            if parameter.dtype != torch.float32 or not parameter.is_contiguous() or parameter.data_ptr() != address:
                return False
            address += 4 * parameter.numel()
        return True


def _scaled(values: np.ndarray, config: ModelConfig) -> np.ndarray:
    return np.asarray(values, dtype=np.float32) / np.float32(config.input_scale)


def scale_events(events, config: ModelConfig) -> np.ndarray:
    """Raw integer events (N, n*m+1) -> float32 inputs for the network, checking shape and value ranges."""
    events = np.asarray(events)
    width = config.event_width
    if events.ndim != 2 or events.shape[1] != width:
        readings = "n readings" if width == config.window_length + 1 else "n x m readings"
        raise ValueError(f"events must have shape (N, {width}) = (N, {readings} + speed), got {events.shape}")
    if events.size:
        if not np.issubdtype(events.dtype, np.number) or np.issubdtype(events.dtype, np.complexfloating):
            raise ValueError(f"events must be integer readings and speeds, got an array of {events.dtype}")
        bad = ~np.isfinite(events) | (events != np.round(events))
        if bad.any():
            raise ValueError(f"events must be whole numbers, got {events[bad.any(axis=1)][0].tolist()}")
        speeds = events[:, -1]
        _check_readings(events[:, :-1], config)
        if speeds.min() < 1 or speeds.max() > config.moves:
            raise ValueError(f"speeds must lie in 1..{config.moves}, got {speeds.min()}..{speeds.max()}")
    scaled = _scaled(events, config)
    # The speed enters negated: every time step shares the LSTM's input weights, and only the sign lets
    # them tell the speed step from a reading step (without it the network leans on the older readings;
    # docs/design-notes.md).
    scaled[:, -1] = -scaled[:, -1]
    return scaled


def _check_readings(readings: np.ndarray, config: ModelConfig) -> None:
    for index, sensor in enumerate(config.sensor_list):
        column = readings[:, index::len(config.sensor_list)]
        if column.min() < 1 or column.max() > sensor.max_range:
            which = "" if len(config.sensor_list) == 1 else f" of the sensor at {sensor.angle} degrees"
            raise ValueError(f"readings{which} must lie in 1..{sensor.max_range}, got {column.min()}..{column.max()}")


def scaled_readings_and_speeds(config: ModelConfig) -> tuple[np.ndarray, np.ndarray]:
    """Every reading and every speed as scale_events puts them in an event: the inputs of the all-events test set
    (of one sensor)."""
    return _scaled(np.arange(1, config.ranges[0] + 1), config), -_scaled(np.array(SPEEDS), config)


def sigmoid(logits: np.ndarray) -> np.ndarray:
    """The logistic function, without overflow for logits of either sign."""
    exponential = np.exp(-np.abs(logits))
    return np.where(logits >= 0, 1 / (1 + exponential), exponential / (1 + exponential))
