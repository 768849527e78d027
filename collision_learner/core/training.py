"""Training on the whole memory: mini-batch Adam on binary cross-entropy against each event's collision frequency,
with a stopping rule.

The stopping rule (``TrainingConfig``): warm start from the weights and optimiser state of the
previous phase; train at least ``min_epochs`` epochs or ``min_steps`` mini-batch steps, whichever
comes first; then stop at the first epoch after which every event in memory is classified correctly
with ``fit_margin`` to spare (a collision at probability >= 0.5 + margin, a safe event <= 0.5 -
margin; an event of both outcomes within 0.5 - margin of the probability the loss is least at), or at
``max_epochs``. Fitting memory alone stops too early to generalise at the paper's
learning rate; the measurements behind the defaults are in docs/design-notes.md.
"""

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from collision_learner.core import lstm_kernel
from collision_learner.core.model import CollisionLSTM, scale_events, sigmoid
from uav_grid_sim.settings import Setting, check_settings

LEARNING_RATE = Setting("learning_rate", 0.001, "Adam learning rate", low=0.0, high=1.0, above_low=True)
BATCH_SIZE = Setting("batch_size", 128, "mini-batch size", low=1, high=1_000_000)
MIN_EPOCHS = Setting("min_epochs", 30, "epochs each training phase runs at least", low=0, high=100_000)
MIN_STEPS = Setting("min_steps", 120, "...or this many mini-batch steps, whichever comes first (0: epochs only)",
                    low=0, high=10_000_000)
MAX_EPOCHS = Setting("max_epochs", 300, "epochs after which a training phase stops even if memory is not fitted",
                     low=1, high=100_000)
FIT_MARGIN = Setting("fit_margin", 0.2, "a phase stops once every memory event is this far on the right side of 0.5",
                     low=0.0, high=0.5, below_high=True)
WARM_START = Setting("warm_start", True, "each training phase continues from the last one's weights and optimiser "
                     "state (--no-warm-start re-initialises the network before every phase)")
# Collisions are the rare class (~1 in 8), and the events wrongly called safe are what the veto must not miss.
BALANCE_CLASSES = Setting("balance_classes", True, "weigh collision events by the safe/collision ratio of memory in "
                          "the loss")
# It keeps the network from leaning on older readings that one map's experience happens to correlate with the
# outcome (docs/design-notes.md).
WEIGHT_DECAY = Setting("weight_decay", 0.3, "decoupled weight decay (AdamW) per step, times the learning rate (0: the "
                       "paper's plain Adam)", low=0.0, high=1000.0)


@dataclass(frozen=True)
class TrainingConfig:
    learning_rate: float = LEARNING_RATE.field()
    batch_size: int = BATCH_SIZE.field()
    min_epochs: int = MIN_EPOCHS.field()
    min_steps: int = MIN_STEPS.field()
    max_epochs: int = MAX_EPOCHS.field()
    fit_margin: float = FIT_MARGIN.field()
    warm_start: bool = WARM_START.field()
    balance_classes: bool = BALANCE_CLASSES.field()
    weight_decay: float = WEIGHT_DECAY.field()

    def __post_init__(self):
        check_settings(self)
        if self.min_epochs > self.max_epochs:
            raise ValueError(f"min_epochs ({self.min_epochs}) must not exceed max_epochs ({self.max_epochs})")
        if self.weight_decay * self.learning_rate >= 1.0:
            raise ValueError(f"weight_decay times learning_rate must be below 1 (each step would shrink the weights "
                             f"past zero), got {self.weight_decay} x {self.learning_rate}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrainingReport:
    epochs: int
    loss: float       # mean binary cross-entropy over memory after the last epoch
    seconds: float
    fitted: bool      # the stopping rule's fit criterion was met (else max_epochs ran out)
    class_weight: float = 1.0   # how much more a collision weighed in the loss (``Trainer.pos_weight``)


class Adam:
    """Adam's state (Kingma and Ba, 2015, with torch.optim's defaults) for the network's flat parameters, whose
    steps the C kernel takes; saved per parameter as before, so checkpoints keep their format."""

    BETAS = (0.9, 0.999)
    EPS = 1e-8

    def __init__(self, shapes):
        self.shapes = [tuple(shape) for shape in shapes]
        size = sum(math.prod(shape) for shape in self.shapes)
        self.steps = 0
        self.first_moments = np.zeros(size, dtype=np.float32)
        self.second_moments = np.zeros(size, dtype=np.float32)

    def _per_parameter(self, flat: np.ndarray) -> list:
        sizes = np.cumsum([math.prod(shape) for shape in self.shapes])[:-1]
        return [torch.tensor(part).view(shape) for part, shape in zip(np.split(flat, sizes), self.shapes)]

    def state_dict(self) -> dict:
        return {"steps": self.steps, "first_moments": self._per_parameter(self.first_moments),
                "second_moments": self._per_parameter(self.second_moments)}

    def load_state_dict(self, state: dict) -> None:
        moments = {}
        for key in ("first_moments", "second_moments"):
            saved = [torch.as_tensor(moment) for moment in state[key]]
            if [tuple(moment.shape) for moment in saved] != self.shapes:
                raise ValueError(f"Adam's {key.replace('_', ' ')} are shaped {[tuple(m.shape) for m in saved]}, "
                                 f"this network's parameters {self.shapes}")
            moments[key] = np.concatenate([moment.reshape(-1).numpy() for moment in saved]).astype(np.float32)
        self.steps = int(state["steps"])
        self.first_moments[:], self.second_moments[:] = moments["first_moments"], moments["second_moments"]


class Trainer:
    def __init__(self, network: CollisionLSTM, config: TrainingConfig, seed: int):
        self.network = network
        self.config = config
        self._generator = torch.Generator().manual_seed(seed)
        self._initial_state = {k: v.clone() for k, v in network.state_dict().items()}
        self._optimizer = self._new_optimizer()

    def state_dict(self) -> dict:
        """What a later phase depends on: the network, the optimiser's moments and the batch-order generator."""
        return {"network": self.network.state_dict(), "optimizer": self._optimizer.state_dict(),
                "generator": self._generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.network.load_state_dict(state["network"])
        self._optimizer.load_state_dict(state["optimizer"])
        self._generator.set_state(state["generator"])

    def _new_optimizer(self) -> Adam:
        return Adam(parameter.shape for parameter in self.network.parameters())

    def pos_weight(self, targets: np.ndarray) -> float:
        """How much more a collision weighs in the loss: safe/collision in this memory with balance_classes, else 1."""
        if not self.config.balance_classes:
            return 1.0
        collisions = float(targets.sum())
        return float(np.float32((len(targets) - collisions) / max(collisions, 1.0)))

    def _fit(self, inputs: np.ndarray, targets: np.ndarray, pos_weight: float) -> tuple[float, bool]:
        """(mean loss over memory, whether every event is fitted with the margin)."""
        logits = self.network.logits(inputs)
        probabilities = sigmoid(logits)
        margin = self.config.fit_margin
        fitted = np.where(targets == 1, probabilities >= 0.5 + margin, probabilities <= 0.5 - margin)
        mixed = (targets > 0) & (targets < 1)
        if mixed.any():          # the class weight moves the loss's least point from y to w y / (w y + 1 - y)
            weighted = pos_weight * targets[mixed]
            best = weighted / (weighted + 1 - targets[mixed])
            fitted[mixed] = np.abs(probabilities[mixed] - best) <= 0.5 - margin
        return binary_cross_entropy(logits, targets, pos_weight), bool(np.all(fitted))

    def epoch(self, inputs: np.ndarray, targets: np.ndarray, order: np.ndarray, pos_weight: float) -> None:
        """Adam's steps over the mini-batches of ``order`` (rows of the scaled ``inputs``), in the C kernel."""
        adam = self._optimizer
        adam.steps = lstm_kernel.train_epoch(
            self.network.flat_parameters(), adam.first_moments, adam.second_moments, self.network.config.hidden_size,
            inputs, targets, order, self.config.batch_size, pos_weight, self.config.learning_rate,
            self.config.weight_decay, Adam.BETAS, Adam.EPS, adam.steps)

    def train(self, events: np.ndarray, targets: np.ndarray) -> TrainingReport:
        """A phase on ``events`` whose ``targets`` are their collision frequencies (labels, in the paper's world)."""
        started = time.perf_counter()
        if not self.config.warm_start:
            self.network.load_state_dict(self._initial_state)
            self._optimizer = self._new_optimizer()
        inputs = scale_events(events, self.network.config)
        targets = np.asarray(targets, dtype=np.float32)
        pos_weight = self.pos_weight(targets)
        epochs, steps, fitted, loss = 0, 0, False, float("nan")
        while epochs < self.config.max_epochs:
            self.epoch(inputs, targets, torch.randperm(len(inputs), generator=self._generator).numpy(), pos_weight)
            steps += math.ceil(len(inputs) / self.config.batch_size)
            epochs += 1
            if epochs >= self.config.min_epochs or (self.config.min_steps and steps >= self.config.min_steps):
                loss, fitted = self._fit(inputs, targets, pos_weight)
                if fitted:
                    break
        return TrainingReport(epochs, loss, time.perf_counter() - started, fitted, pos_weight)


def binary_cross_entropy(logits: np.ndarray, targets: np.ndarray, pos_weight: float) -> float:
    """The mean of PyTorch's BCEWithLogitsLoss with pos_weight, in float64."""
    logits, targets = logits.astype(np.float64), targets.astype(np.float64)
    log_sigmoid_negative = np.logaddexp(0.0, logits)           # -log(1 - sigmoid(z)) = log(1 + e^z)
    return float(np.mean(pos_weight * targets * (log_sigmoid_negative - logits)
                         + (1 - targets) * log_sigmoid_negative))
