"""Training on the whole memory: mini-batch Adam on binary cross-entropy, with a stopping rule.

The stopping rule (``TrainingConfig``): warm start from the weights and optimiser state of the
previous phase; train at least ``min_epochs`` epochs or ``min_steps`` mini-batch steps, whichever
comes first; then stop at the first epoch after which every event in memory is classified correctly
with ``fit_margin`` to spare (a collision at probability >= 0.5 + margin, a safe event <= 0.5 -
margin), or at ``max_epochs``. Fitting memory alone stops too early to generalise at the paper's
learning rate; the measurements behind the defaults are in docs/design-notes.md.
"""

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn

from collision_learner.model import CollisionLSTM, scale_events
from uav_collision_common.settings import Setting, check_settings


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


class Adam:
    """Adam (Kingma and Ba, 2015; torch.optim's defaults) over a list of tensors.

    Not torch.optim.Adam: building any torch.optim optimiser imports torch._dynamo, which slows every learner
    start (docs/design-notes.md); the foreach updates keep a step as cheap as torch's own."""

    def __init__(self, parameters, learning_rate: float, betas=(0.9, 0.999), eps: float = 1e-8,
                 weight_decay: float = 0.0):
        self.parameters = list(parameters)
        self.learning_rate, self.betas, self.eps, self.weight_decay = learning_rate, betas, eps, weight_decay
        self.steps = 0
        self.first_moments = [torch.zeros_like(p) for p in self.parameters]
        self.second_moments = [torch.zeros_like(p) for p in self.parameters]

    def state_dict(self) -> dict:
        return {"steps": self.steps, "first_moments": [m.clone() for m in self.first_moments],
                "second_moments": [m.clone() for m in self.second_moments]}

    def load_state_dict(self, state: dict) -> None:
        self.steps = int(state["steps"])
        for mine, saved in ((self.first_moments, state["first_moments"]),
                            (self.second_moments, state["second_moments"])):
            for moment, value in zip(mine, saved, strict=True):
                moment.copy_(value)

    def zero_grad(self) -> None:
        for parameter in self.parameters:
            parameter.grad = None

    @torch.no_grad()
    def step(self) -> None:
        self.steps += 1
        beta1, beta2 = self.betas
        gradients = [p.grad for p in self.parameters]
        if self.weight_decay:
            torch._foreach_mul_(self.parameters, 1 - self.learning_rate * self.weight_decay)
        torch._foreach_lerp_(self.first_moments, gradients, 1 - beta1)
        torch._foreach_mul_(self.second_moments, beta2)
        torch._foreach_addcmul_(self.second_moments, gradients, gradients, 1 - beta2)
        denominators = torch._foreach_sqrt(self.second_moments)
        torch._foreach_div_(denominators, math.sqrt(1 - beta2 ** self.steps))
        torch._foreach_add_(denominators, self.eps)
        torch._foreach_addcdiv_(self.parameters, self.first_moments, denominators,
                                -self.learning_rate / (1 - beta1 ** self.steps))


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
        return Adam(self.network.parameters(), self.config.learning_rate, weight_decay=self.config.weight_decay)

    def _loss_for(self, targets: torch.Tensor) -> nn.BCEWithLogitsLoss:
        """Binary cross-entropy; with balance_classes, collisions weigh safe/collision times more in this memory."""
        if not self.config.balance_classes:
            return nn.BCEWithLogitsLoss()
        collisions = float(targets.sum())
        return nn.BCEWithLogitsLoss(pos_weight=torch.tensor((len(targets) - collisions) / max(collisions, 1.0)))

    def _fit(self, inputs: torch.Tensor, targets: torch.Tensor, loss_function) -> tuple[float, bool]:
        """(mean loss over memory, whether every event is fitted with the margin)."""
        with torch.no_grad():
            logits = self.network(inputs)
            probabilities = torch.sigmoid(logits)
        margin = self.config.fit_margin
        fitted = torch.where(targets > 0.5, probabilities >= 0.5 + margin, probabilities <= 0.5 - margin)
        return float(loss_function(logits, targets)), bool(torch.all(fitted))

    def train(self, events: np.ndarray, labels: np.ndarray) -> TrainingReport:
        started = time.perf_counter()
        if not self.config.warm_start:
            self.network.load_state_dict(self._initial_state)
            self._optimizer = self._new_optimizer()
        inputs = scale_events(events, self.network.config)
        targets = torch.as_tensor(labels, dtype=torch.float32)
        loss_function = self._loss_for(targets)
        epochs, steps, fitted, loss = 0, 0, False, float("nan")
        self.network.train()
        while epochs < self.config.max_epochs:
            for batch in torch.randperm(len(inputs), generator=self._generator).split(self.config.batch_size):
                self._optimizer.zero_grad()
                loss_function(self.network(inputs[batch]), targets[batch]).backward()
                self._optimizer.step()
                steps += 1
            epochs += 1
            if epochs >= self.config.min_epochs or (self.config.min_steps and steps >= self.config.min_steps):
                loss, fitted = self._fit(inputs, targets, loss_function)
                if fitted:
                    break
        self.network.eval()
        return TrainingReport(epochs, loss, time.perf_counter() - started, fitted)
