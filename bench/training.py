"""Benchmark of training and evaluation (issue 23): what one mini-batch step, one training phase and the
all-events evaluation cost, side by side with a plain PyTorch step of the same network.

- the memory: what the in-process loop (seed 0, the paper's map) holds after --collisions collisions;
- a mini-batch step of the project's ``Trainer`` (``CollisionLSTM``, class-balanced BCE, its own Adam with the
  decoupled weight decay) against a plain PyTorch step of the same network and batch (``nn.LSTM`` + ``nn.Linear``,
  ``BCEWithLogitsLoss``, ``torch.optim.AdamW``), alternated in blocks of --block steps, --blocks times, on
  the same batches; medians per step and their ratio;
- a training phase: ``Trainer.train`` on that memory from the same starting state, --phases times, median;
- the evaluation of the all-events test set (24,000 events at the defaults): ``predict_proba``, median of
  --evaluations.

Run: scripts/ros-env .venv/bin/python bench/training.py; writes bench/out/training.json.
"""

import argparse
import copy
import statistics
import time
from pathlib import Path

import torch
from torch import nn

from collision_learner.experiment import write_json
from collision_learner.model import scale_events
from collision_learner.self_learning import SelfLearner
from uav_grid_sim.grid import generate_map
from uav_grid_sim.world import World


def gathered(collisions: int) -> SelfLearner:
    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    for _ in range(collisions):
        learner.learn_next_collision()
    return learner


def project_step(trainer, loss_function, inputs, targets):
    def step(batch):
        trainer._optimizer.zero_grad()
        loss_function(trainer.network(inputs[batch]), targets[batch]).backward()
        trainer._optimizer.step()
    return step


def plain_torch_step(network, config, loss_function, inputs, targets):
    """The same network as PyTorch's own modules and optimiser build it, from the same weights."""
    lstm = nn.LSTM(input_size=1, hidden_size=network.config.hidden_size, batch_first=True)
    head = nn.Linear(network.config.hidden_size, 1)
    lstm.load_state_dict(network.lstm.state_dict())
    head.load_state_dict(network.head.state_dict())
    optimizer = torch.optim.AdamW([*lstm.parameters(), *head.parameters()], lr=config.learning_rate,
                                  weight_decay=config.weight_decay)

    def step(batch):
        optimizer.zero_grad()
        outputs, _ = lstm(inputs[batch].unsqueeze(-1))
        loss_function(head(outputs[:, -1]).squeeze(-1), targets[batch]).backward()
        optimizer.step()
    return step


def seconds_per_step(step, batches) -> float:
    started = time.perf_counter()
    for batch in batches:
        step(batch)
    return (time.perf_counter() - started) / len(batches)


def steps_side_by_side(learner, blocks: int, block: int) -> dict:
    trainer = learner.trainer
    events, labels = learner.memory.arrays()
    inputs = scale_events(events, trainer.network.config)
    targets = torch.as_tensor(labels, dtype=torch.float32)
    loss_function = trainer._loss_for(targets)
    config = trainer.config
    ours = copy.deepcopy(trainer)
    steps = {"project": project_step(ours, loss_function, inputs, targets),
             "plain_pytorch": plain_torch_step(ours.network, config, loss_function, inputs, targets)}
    generator = torch.Generator().manual_seed(0)
    times = {name: [] for name in steps}
    for _ in range(blocks):
        batches = [torch.randint(len(inputs), (config.batch_size,), generator=generator) for _ in range(block)]
        for name, step in steps.items():
            times[name].append(seconds_per_step(step, batches))
    medians = {name: statistics.median(values) for name, values in times.items()}
    return {"memory_events": len(inputs), "batch_size": config.batch_size,
            "step_us": {name: round(1e6 * value, 1) for name, value in medians.items()},
            "project_over_plain_pytorch": round(medians["project"] / medians["plain_pytorch"], 3)}


def phase_seconds(learner, phases: int) -> dict:
    events, labels = learner.memory.arrays()
    reports = []
    for _ in range(phases):
        trainer = copy.deepcopy(learner.trainer)
        reports.append(trainer.train(events, labels))
    return {"phase_s": round(statistics.median(r.seconds for r in reports), 4),
            "epochs": reports[0].epochs}


def evaluation_ms(learner, evaluations: int) -> dict:
    classifier, events = learner.classifier, learner.test_events
    times = []
    for _ in range(evaluations):
        started = time.perf_counter()
        classifier.predict_proba(events)
        times.append(time.perf_counter() - started)
    return {"test_events": len(events), "evaluation_ms": round(1e3 * statistics.median(times), 2)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--collisions", type=int, default=30, help="collisions gathered before measuring")
    parser.add_argument("--blocks", type=int, default=15, help="alternated blocks of steps")
    parser.add_argument("--block", type=int, default=100, help="mini-batch steps per block")
    parser.add_argument("--phases", type=int, default=5, help="training phases timed")
    parser.add_argument("--evaluations", type=int, default=30, help="test-set evaluations timed")
    parser.add_argument("--out", default=str(Path(__file__).parent / "out" / "training.json"))
    arguments = parser.parse_args()
    torch.set_num_threads(1)        # as the learner runs
    learner = gathered(arguments.collisions)
    result = {"torch": torch.__version__, "collisions": arguments.collisions,
              **steps_side_by_side(learner, arguments.blocks, arguments.block),
              **phase_seconds(learner, arguments.phases), **evaluation_ms(learner, arguments.evaluations)}
    Path(arguments.out).parent.mkdir(parents=True, exist_ok=True)
    write_json(result, Path(arguments.out))
    print(result)


if __name__ == "__main__":
    main()
