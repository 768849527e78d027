"""Benchmark of training and evaluation (issue 23): the project's C kernel side by side with plain PyTorch doing
the same work on the same data, in one run.

- the memory: what the in-process loop (seed 0, the paper's map) holds after --collisions collisions;
- a mini-batch step: the kernel's epochs (``lstm_kernel.train_epoch``, as ``Trainer.train`` calls it) against a
  plain PyTorch step of the same network from the same weights (``nn.LSTM`` + ``nn.Linear``, ``BCEWithLogitsLoss``
  with the class balance, ``torch.optim.AdamW``), on the same epochs of the same batches, alternated in blocks of
  --block epochs, --blocks times; medians per step and their ratio;
- a training phase: ``Trainer.train`` on that memory from the same starting state, against the same phase as a
  PyTorch loop (same batches, same number of epochs), --phases times each, medians;
- the all-events test set (24,000 events at the defaults): ``predict_all_events`` (the learner's evaluation),
  ``predict_proba`` on the events, and PyTorch's forward of the modules on them, medians of --evaluations.

Run: scripts/ros-env .venv/bin/python bench/training.py [--report-only]; writes results/training/<variant>/.
"""

import copy
import statistics
import time

import numpy as np
import torch
from harness import Report, at_least, bench_parser, parse_into_variant, save_and_report
from torch import nn

from collision_learner.core.model import CollisionLSTM, scale_events
from collision_learner.core.self_learning import SelfLearner
from collision_learner.core.training import Trainer
from uav_grid_sim.grid import generate_map
from uav_grid_sim.world import World


def gathered(collisions: int) -> SelfLearner:
    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    for _ in range(collisions):
        learner.learn_next_collision()
    return learner


class KernelTraining:
    """Epochs as Trainer.train runs them (``Trainer.epoch``: one kernel call per epoch), on a Trainer of its own."""

    def __init__(self, network: CollisionLSTM, config, inputs, targets, pos_weight: float):
        self.trainer = Trainer(network, config, seed=0)
        self.inputs, self.targets, self.pos_weight = inputs, targets, pos_weight

    def epoch(self, order: np.ndarray) -> None:
        self.trainer.epoch(self.inputs, self.targets, order, self.pos_weight)


class PlainPytorchTraining:
    """The same network as PyTorch's own modules and optimiser build it, from the same weights."""

    def __init__(self, network: CollisionLSTM, config, inputs, targets, pos_weight: float):
        self.lstm = nn.LSTM(input_size=1, hidden_size=network.config.hidden_size, batch_first=True)
        self.head = nn.Linear(network.config.hidden_size, 1)
        self.lstm.load_state_dict(network.lstm.state_dict())
        self.head.load_state_dict(network.head.state_dict())
        self.optimizer = torch.optim.AdamW([*self.lstm.parameters(), *self.head.parameters()], lr=config.learning_rate,
                                           weight_decay=config.weight_decay)
        self.loss = nn.BCEWithLogitsLoss(pos_weight=torch.tensor(pos_weight))
        self.inputs, self.targets = torch.from_numpy(inputs), torch.from_numpy(targets)
        self.batch_size = config.batch_size

    def epoch(self, order: np.ndarray) -> None:
        for batch in torch.from_numpy(order).split(self.batch_size):
            self.optimizer.zero_grad()
            outputs, _ = self.lstm(self.inputs[batch].unsqueeze(-1))
            self.loss(self.head(outputs[:, -1]).squeeze(-1), self.targets[batch]).backward()
            self.optimizer.step()


def trainings(learner: SelfLearner) -> dict:
    trainer = learner.trainer
    events, labels = learner.memory.arrays()
    inputs, targets = scale_events(events, trainer.network.config), labels.astype(np.float32)
    network = copy.deepcopy(trainer.network)
    pos_weight = trainer.pos_weight(targets)
    return {name: kind(network, trainer.config, inputs, targets, pos_weight)
            for name, kind in (("kernel", KernelTraining), ("plain_pytorch", PlainPytorchTraining))}


def seconds_per_step(training, orders, batch_size: int) -> float:
    started = time.perf_counter()
    for order in orders:
        training.epoch(order)
    return (time.perf_counter() - started) / sum(-(-len(order) // batch_size) for order in orders)


def steps_side_by_side(learner, blocks: int, block: int) -> dict:
    config, memory_events = learner.trainer.config, len(learner.memory)
    sides = trainings(learner)
    generator = torch.Generator().manual_seed(0)
    times = {name: [] for name in sides}
    for _ in range(blocks):
        orders = [torch.randperm(memory_events, generator=generator).numpy() for _ in range(block)]
        for name, training in sides.items():
            times[name].append(seconds_per_step(training, orders, config.batch_size))
    medians = {name: statistics.median(values) for name, values in times.items()}
    return {"memory_events": memory_events, "batch_size": config.batch_size,
            "step_us": {name: round(1e6 * value, 1) for name, value in medians.items()},
            "kernel_over_plain_pytorch": round(medians["kernel"] / medians["plain_pytorch"], 3)}


def phases_side_by_side(learner, phases: int) -> dict:
    events, labels = learner.memory.arrays()
    kernel, pytorch = [], []
    for _ in range(phases):
        trainer = copy.deepcopy(learner.trainer)
        report = trainer.train(events, labels)
        kernel.append(report.seconds)
        reference = trainings(learner)["plain_pytorch"]
        generator = torch.Generator().manual_seed(1)
        started = time.perf_counter()
        for _ in range(report.epochs):
            reference.epoch(torch.randperm(len(events), generator=generator).numpy())
        pytorch.append(time.perf_counter() - started)
    return {"phase_epochs": report.epochs, "phase_s": {"kernel": round(statistics.median(kernel), 4),
                                                       "plain_pytorch": round(statistics.median(pytorch), 4)}}


def median_ms(function, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        function()
        times.append(time.perf_counter() - started)
    return round(1e3 * statistics.median(times), 2)


def evaluations_side_by_side(learner, repeats: int) -> dict:
    classifier, events = learner.classifier, learner.test_events
    inputs = torch.from_numpy(scale_events(events, classifier.config))

    def plain_pytorch():
        with torch.no_grad():
            torch.sigmoid(classifier.network(inputs))
    return {"test_events": len(events), "evaluation_ms": {
        "predict_all_events": median_ms(classifier.predict_all_events, repeats),
        "predict_proba": median_ms(lambda: classifier.predict_proba(events), repeats),
        "plain_pytorch": median_ms(plain_pytorch, repeats)}}


def table(result: dict) -> str:
    step, phase, evaluation = result["step_us"], result["phase_s"], result["evaluation_ms"]
    rows = [("a mini-batch step", f"{step['kernel']:g} us", f"{step['plain_pytorch']:g} us"),
            (f"a training phase ({result['phase_epochs']} epochs)", f"{1e3 * phase['kernel']:.1f} ms",
             f"{1e3 * phase['plain_pytorch']:.1f} ms"),
            (f"the {result['test_events']:,}-event evaluation", f"{evaluation['predict_all_events']:g} ms",
             f"{evaluation['plain_pytorch']:g} ms")]
    lines = [f"Medians, on the memory after {result['collisions']} collisions ({result['memory_events']:,} events, "
             f"batches of {result['batch_size']}), torch {result['torch']}:", "",
             "| work | the C kernel | plain PyTorch | kernel / PyTorch |", "|---|---|---|---|"]
    for (what, kernel, pytorch), ratio in zip(rows, (step["kernel"] / step["plain_pytorch"],
                                                     phase["kernel"] / phase["plain_pytorch"],
                                                     evaluation["predict_all_events"] / evaluation["plain_pytorch"])):
        lines.append(f"| {what} | {kernel} | {pytorch} | {ratio:.3f} |")
    return "\n".join(lines) + "\n"


def headline(result: dict) -> str:
    return (f"a mini-batch step {result['step_us']['kernel']:g} us against {result['step_us']['plain_pytorch']:g} us "
            f"for plain PyTorch ({result['kernel_over_plain_pytorch']:g}x)")


REPORT = Report(table=table, headline=headline)
MARKED = ("collisions", "blocks", "block", "phases", "evaluations")


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--collisions", type=at_least(1), default=30, help="collisions gathered before measuring")
    parser.add_argument("--blocks", type=at_least(1), default=15, help="alternated blocks of epochs")
    parser.add_argument("--block", type=at_least(1), default=30, help="epochs per block")
    parser.add_argument("--phases", type=at_least(1), default=5, help="training phases timed")
    parser.add_argument("--evaluations", type=at_least(1), default=30, help="test-set evaluations timed")
    arguments, variant = parse_into_variant(parser, "training", MARKED, REPORT)
    torch.set_num_threads(1)        # as the learner runs
    learner = gathered(arguments.collisions)
    result = {"torch": torch.__version__, "collisions": arguments.collisions,
              **steps_side_by_side(learner, arguments.blocks, arguments.block),
              **phases_side_by_side(learner, arguments.phases),
              **evaluations_side_by_side(learner, arguments.evaluations)}
    save_and_report(variant, result, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
