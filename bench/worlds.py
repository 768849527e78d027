"""The self-learning loop in the worlds where an event does not decide its outcome (issue 25), judged by the truth.

Per world (movers of each kind, 4 and 16 of them; one and three sensors; noise off and on) and map: learning until
safe (``evaluation.truth``: evaluation collisions at most the ideal veto's plus 1 per 10,000 steps, at least
90% of its forward moves), checked after every iteration, with at most ``--max-collisions`` training collisions;
then the evaluation against the ideal, the calibration of the network's probability on the states of a
``--calibration-steps`` walk, and the seconds the trial took.

``--study target``: 4 random movers on ``--maps`` maps; ``--study balance``: 4 random movers with
``balance_classes`` on (the worlds study runs them with it off); ``--study readings``: 4 patrols, 4
bounces and 4 random movers with noise, judged against the readings' ideal (``truth.readings_ideal_decider``)
instead of the ideal veto, which sees movers beside the path that one forward sensor cannot, and through noise.

``--study window``: on mover maps, the LSTM with windows 1, 3 and 5, and a network without memory (one hidden
layer over the window, with as many parameters as the LSTM), each learnt for ``--study-collisions`` collisions and
then evaluated at several risk levels, so that collision rates can be compared at equal forward share.

``--calibrate-at N``: the calibration of the model learning goes on to, N training collisions, beside the first
one found safe (which may have learnt from as few as a dozen).

``--veto-scope all``: the walk judges every event once its model has learnt a collision, those never met too,
rather than only those it was trained on (``policy.VETO_SCOPE``).

Run: .venv/bin/python bench/worlds.py [--maps 3] [--jobs 2] [--study worlds|window|balance|target|readings]
     [--worlds WORLD ...] [--risk 0.5] [--veto-scope trained|known|all] [--calibrate-at COLLISIONS]
Writes results/worlds/<variant>/runs.json after every trial, then its table.md and figure.png; the variant is named
by the study and the settings not at their defaults (default: the worlds study; study-window, veto-all, ...).
"""

import json
import statistics
import time
from dataclasses import dataclass, replace
from pathlib import Path

import matplotlib
import numpy as np
import torch
from harness import (Report, add_jobs_option, add_map_options, at_least, bench_parser, parse_into_variant,
                     save_and_report, save_progress)
from tqdm import tqdm

from collision_learner.core import lstm_kernel
from collision_learner.core.events import COLLISION, SAFE, all_events
from collision_learner.core.memory import EventMemory
from collision_learner.core.model import RISK, ModelConfig, scale_events, sigmoid
from collision_learner.core.policy import TEST_BUDGET, VETO_SCOPE
from collision_learner.core.self_learning import SelfLearner
from collision_learner.core.training import BALANCE_CLASSES, TrainingConfig, TrainingReport
from collision_learner.evaluation.truth import TruthCheck, calibration, learn_until_safe, readings_ideal_decider
from collision_learner.experiment.sweep import sweep
from uav_grid_sim.grid import MapSpec
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.settings import add_options
from uav_grid_sim.world import World

matplotlib.use("Agg")
from matplotlib import pyplot  # noqa: E402

THREE_SENSORS = "-45,0,45"
NOISE = NoiseModel(noise_sigma=0.5, dropout=0.02, spurious=0.02)
STUDY_RISKS = (0.1, 0.25, 0.5, 0.75)


@dataclass(frozen=True)
class WorldSpec:
    name: str
    mover_kinds: str = "random"
    mover_count: int = 0
    sensors: str = "0"
    noise: NoiseModel = NoiseModel()

    def world(self, map_seed: int, seed: int) -> World:
        grid = MapSpec(mover_count=self.mover_count, mover_kinds=self.mover_kinds).build(map_seed)
        return World(grid, sensors=ModelConfig(sensors=self.sensors).sensor_list, noise=self.noise, seed=seed)


WORLDS = (
    WorldSpec("paper's world"),
    *(WorldSpec(f"{count} {kind}", kind, count) for kind in ("random", "patrol", "bounce") for count in (4, 16)),
    WorldSpec("4 random, 3 sensors", "random", 4, THREE_SENSORS),
    WorldSpec("4 bounce, 3 sensors", "bounce", 4, THREE_SENSORS),
    WorldSpec("4 random, noise", "random", 4, noise=NOISE),
    WorldSpec("4 random, 3 sensors, noise", "random", 4, THREE_SENSORS, NOISE),
)
STUDY_WORLDS = (WorldSpec("4 random", "random", 4), WorldSpec("4 bounce", "bounce", 4))


class FeedForward:
    """A network without memory: one tanh layer over the whole scaled event, trained as the LSTM is (Adam, the
    class-weighted cross-entropy on the collision frequency, at least ``min_epochs``, until memory is fitted)."""

    def __init__(self, config: ModelConfig, training: TrainingConfig, seed: int):
        torch.manual_seed(seed)
        inputs = config.event_width
        lstm_size = lstm_kernel.parameter_count(config.hidden_size)
        hidden = max(1, round((lstm_size - 1) / (inputs + 2)))       # as many parameters as the LSTM
        self.config, self.training = config, training
        self.network = torch.nn.Sequential(torch.nn.Linear(inputs, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, 1))
        self.optimizer = torch.optim.AdamW(self.network.parameters(), lr=training.learning_rate,
                                           weight_decay=training.weight_decay)
        self.generator = torch.Generator().manual_seed(seed)
        self._all_events = None

    def _logits(self, events) -> torch.Tensor:
        return self.network(torch.from_numpy(scale_events(events, self.config))).squeeze(1)

    def predict_proba(self, events) -> np.ndarray:
        with torch.no_grad():
            return sigmoid(self._logits(events).numpy())

    def predict(self, events) -> np.ndarray:
        return self.predict_proba(events) >= self.config.risk

    def predict_all_events(self) -> np.ndarray:
        if self._all_events is None:         # the core asks after every phase: the events are made once
            self._all_events = all_events(self.config.window_length, self.config.max_range)
        return self.predict(self._all_events)

    def train(self, events: np.ndarray, targets: np.ndarray) -> TrainingReport:
        started, targets = time.perf_counter(), torch.from_numpy(np.asarray(targets, dtype=np.float32))
        collisions = float(targets.sum())
        weight = torch.tensor((len(targets) - collisions) / max(collisions, 1.0) if self.training.balance_classes
                              else 1.0)
        for epoch in range(1, self.training.max_epochs + 1):
            for batch in torch.randperm(len(events), generator=self.generator).split(self.training.batch_size):
                loss = torch.nn.functional.binary_cross_entropy_with_logits(
                    self._logits(events[batch.numpy()]), targets[batch], pos_weight=weight)
                self.optimizer.zero_grad()
                loss.backward()
                self.optimizer.step()
            if epoch >= self.training.min_epochs:
                probabilities = self.predict_proba(events)
                margin = 0.5 - self.training.fit_margin
                if np.all(np.abs(probabilities - targets.numpy()) <= margin):
                    break
        return TrainingReport(epoch, loss.item(), time.perf_counter() - started, epoch < self.training.max_epochs,
                              float(weight))


def learner_for(world: World, model: ModelConfig, training: TrainingConfig, seed: int,
                memoryless: bool = False) -> SelfLearner:
    learner = SelfLearner(world, model, training, seed)
    if memoryless:        # the core's classifier and trainer, swapped for the feed-forward network
        network = FeedForward(model, training, seed)
        learner.classifier = learner.trainer = learner.veto.classifier = network
    return learner


class TalliedMemory(EventMemory):
    """Memory that counts what each stored outcome was news to: which phases contradictions started."""

    def __init__(self):
        super().__init__()
        self.tally = dict.fromkeys(("collision on a new event", "collision on an event held safe",
                                    "collision on an event that collided before", "safe move on an event held only "
                                    "as a collision"), 0)

    def store(self, event, label: int, count: int = 1) -> bool:
        held = self.outcomes(event) if event in self else (0, 0)
        if label == COLLISION:
            kind = ("collision on a new event" if held == (0, 0) else "collision on an event held safe"
                    if not held[COLLISION] else "collision on an event that collided before")
            self.tally[kind] += count
        elif held[COLLISION] and not held[SAFE]:
            self.tally["safe move on an event held only as a collision"] += count
        return super().store(event, label, count)


def tallied(learner: SelfLearner) -> TalliedMemory:
    """The learner's memory, empty still, swapped for a tallied one wherever the core holds it."""
    memory = TalliedMemory()
    learner.memory = learner.veto.memory = memory
    for labeller in learner.labellers:
        labeller.memory = memory
    return memory


def world_trial(job: dict, progress=None) -> dict:
    torch.set_num_threads(1)
    spec, map_seed, seed = job["world"], job["map_seed"], job["seed"]
    model = ModelConfig(sensors=spec.sensors, risk=job["risk"])
    training = TrainingConfig(balance_classes=job["balance_classes"])
    started = time.perf_counter()
    learner = SelfLearner(spec.world(map_seed, seed), model, training, seed, veto_scope=job["veto_scope"],
                          test_budget=job["veto_test_budget"])
    memory = tallied(learner)
    world = spec.world(map_seed, seed + 1)
    ideal = readings_ideal_decider(world, model.window_length, model.risk, seed, job["estimate_steps"]) \
        if job.get("bar") == "readings" else None
    check = TruthCheck(world, model.window_length, model.risk, seed, ideal=ideal)
    run = learn_until_safe(learner, check, job["max_collisions"])
    evaluation = run.evaluation if run.evaluation.finished else check.evaluate(learner.classifier)

    def calibrated():                # on the same walk's states each time, so that two models compare
        return calibration(spec.world(map_seed, seed + 2), learner.classifier, job["calibration_steps"], seed)
    reliability = calibrated()
    trial = {"world": spec.name, "map_seed": map_seed, "seed": seed, "balance_classes": training.balance_classes,
             "bar": job.get("bar", "truth"), "veto_scope": job["veto_scope"],
             "collisions_until_safe": run.collisions, "moves_until_safe": run.moves,
             "collisions_learnt": learner.collisions, "moves": learner.moves,
             "training_collisions_per_1000": 1000 * learner.collisions / learner.moves, **evaluation.summary(),
             "ece": reliability.expected_error, "calibration": {"predicted": reliability.predicted.tolist(),
                                                                "true": reliability.true.tolist(),
                                                                "counts": reliability.counts.tolist()},
             "memory_events": len(memory), "contradicted_events": memory.contradicted_count, "news": dict(memory.tally),
             "seconds": time.perf_counter() - started}
    if job.get("calibrate_at") is not None:        # the model learning goes on to, not only the first one found safe
        while learner.collisions < job["calibrate_at"] and learner.learn_next_collision() is not None:
            pass
        trial["ece_later"] = calibrated().expected_error
        trial["ece_later_collisions"] = learner.collisions
    return trial


def study_trial(job: dict, progress=None) -> dict:
    torch.set_num_threads(1)
    spec, map_seed, seed = job["world"], job["map_seed"], job["seed"]
    model = ModelConfig(window_length=job["window"], risk=STUDY_RISKS[0])
    training = TrainingConfig(balance_classes=job["balance_classes"])
    learner = learner_for(spec.world(map_seed, seed), model, training, seed, job["memoryless"])
    while learner.collisions < job["collisions"] and learner.learn_next_collision() is not None:
        pass
    rows = []
    for risk in STUDY_RISKS:
        learner.classifier.config = replace(learner.classifier.config, risk=risk)
        check = TruthCheck(spec.world(map_seed, seed + 1), model.window_length, risk, seed)
        rows.append({"risk": risk, **check.evaluate(learner.classifier).summary()})
    return {"world": spec.name, "map_seed": map_seed, "seed": seed, "window": job["window"],
            "network": "feed-forward" if job["memoryless"] else "LSTM", "by_risk": rows}


def median(values) -> float:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else float("nan")


def until_safe(rows: list) -> str:
    reached = [r["collisions_until_safe"] for r in rows if r["collisions_until_safe"] is not None]
    if not reached:
        return f"not reached, 0 of {len(rows)}"
    shown = median(r["collisions_until_safe"] if r["collisions_until_safe"] is not None else float("inf")
                   for r in rows)
    shown = "not reached" if shown == float("inf") else f"{shown:g}"
    return f"{shown} ({min(reached)}-{max(reached)}), {len(reached)} of {len(rows)}"


def calibration_cell(group: list) -> str:
    """The first safe model's expected calibration error, median (range), and the later model's where measured."""
    def spread(key):
        values = [r[key] for r in group if r.get(key) is not None]
        if len(values) < 2:
            return f"{median(values):.3f}"
        return f"{median(values):.3f} ({min(values):.3f}-{max(values):.3f})"
    return spread("ece") + (f" / {spread('ece_later')}" if any("ece_later" in r for r in group) else "")


def worlds_table(rows: list) -> str:
    later = sorted({r["ece_later_collisions"] for r in rows if "ece_later_collisions" in r})
    lines = ["| world | training collisions until safe, median (range), safe runs | training collisions per 1,000 "
             "steps | evaluation collisions per 1,000 steps: learner / ideal | forward moves / ideal's | "
             "expected calibration error" + (f", first safe model / at {later[-1]} collisions" if later else "") +
             " | events seen with both outcomes | s per trial |",
             "|---|---|---|---|---|---|---|---|"]
    for name in dict.fromkeys(r["world"] for r in rows):
        group = [r for r in rows if r["world"] == name]
        lines.append(
            f"| {name} | {until_safe(group)} | {median(r['training_collisions_per_1000'] for r in group):.2f} | "
            f"{median(r['collisions_per_1000'] for r in group):.2f} / "
            f"{median(r['ideal_collisions_per_1000'] for r in group):.2f} | "
            f"{median(r['forward_kept'] for r in group):.3f} | {calibration_cell(group)} | "
            f"{median(r['contradicted_events'] for r in group):g} of {median(r['memory_events'] for r in group):g} | "
            f"{median(r['seconds'] for r in group):.0f} |")
    return "\n".join(lines) + "\n"


def plot_worlds(rows: list, path: Path) -> None:
    names = list(dict.fromkeys(r["world"] for r in rows))
    figure, (left, right) = pyplot.subplots(1, 2, figsize=(13, 5))
    for index, name in enumerate(names):
        group = [r for r in rows if r["world"] == name]
        reached = [r["collisions_until_safe"] for r in group if r["collisions_until_safe"] is not None]
        missed = [r["collisions_learnt"] for r in group if r["collisions_until_safe"] is None]
        left.scatter([index] * len(reached), reached, color="tab:blue", alpha=0.6,
                     label="safe" if index == 0 else None)
        left.scatter([index] * len(missed), missed, color="tab:red", marker="x",
                     label="not safe by the last collision" if not left.get_legend_handles_labels()[1][1:] else None)
    left.legend(loc="lower right")
    left.set_xticks(range(len(names)), names, rotation=60, ha="right")
    left.set_ylabel("training collisions until safe")
    left.set_yscale("symlog", linthresh=10)
    left.set_title("Until safe: each dot a map")
    calibrated = [r for r in rows if r["world"] == "4 random"] or rows
    counts = np.array([r["calibration"]["counts"] for r in calibrated], dtype=float)
    sums = {key: np.sum(np.nan_to_num(np.array([r["calibration"][key] for r in calibrated])) * counts, axis=0)
            for key in ("predicted", "true")}
    total = counts.sum(axis=0)
    filled = total > 0
    right.plot(sums["predicted"][filled] / total[filled], sums["true"][filled] / total[filled], "o-",
               label=f"{calibrated[0]['world']}, {len(calibrated)} maps")
    right.plot([0, 1], [0, 1], "k--", linewidth=0.8, label="calibrated")
    right.set_xlabel("predicted collision probability (bin mean)")
    right.set_ylabel("true collision probability (bin mean)")
    right.set_title("Reliability on the states of the calibration walks")
    right.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    pyplot.close(figure)


def study_table(rows: list) -> str:
    lines = ["| world | network | window | " + " | ".join(f"risk {risk}: collisions per 1,000 / forward share"
                                                      for risk in STUDY_RISKS) + " |",
             "|---|---|---|" + "---|" * len(STUDY_RISKS)]
    keys = dict.fromkeys((r["world"], r["network"], r["window"]) for r in rows)
    for world, network, window in keys:
        group = [r for r in rows if (r["world"], r["network"], r["window"]) == (world, network, window)]
        cells = []
        for index in range(len(STUDY_RISKS)):
            cells.append(f"{median(r['by_risk'][index]['collisions_per_1000'] for r in group):.2f} / "
                         f"{median(r['by_risk'][index]['forward_share'] for r in group):.3f}")
        lines.append(f"| {world} | {network} | {window} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_study(rows: list, path: Path) -> None:
    worlds = list(dict.fromkeys(r["world"] for r in rows))
    figure, axes = pyplot.subplots(1, len(worlds), figsize=(6 * len(worlds), 4.5), squeeze=False)
    for axis, world in zip(axes[0], worlds):
        for network, window in dict.fromkeys((r["network"], r["window"]) for r in rows if r["world"] == world):
            group = [r for r in rows if (r["world"], r["network"], r["window"]) == (world, network, window)]
            shares = [median(r["by_risk"][i]["forward_share"] for r in group) for i in range(len(STUDY_RISKS))]
            rates = [median(r["by_risk"][i]["collisions_per_1000"] for r in group) for i in range(len(STUDY_RISKS))]
            axis.plot(shares, rates, "o-", label=f"{network}, window {window}")
        axis.set_xlabel("forward share of the evaluation walks")
        axis.set_ylabel("evaluation collisions per 1,000 steps")
        axis.set_title(f"{world}: risk {STUDY_RISKS[0]} .. {STUDY_RISKS[-1]}")
        axis.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    pyplot.close(figure)


def jobs_for(options) -> tuple:
    base = {"risk": options.risk, "max_collisions": options.max_collisions,
            "calibration_steps": options.calibration_steps, "balance_classes": options.balance_classes,
            "veto_scope": options.veto_scope, "veto_test_budget": options.veto_test_budget,
            "calibrate_at": options.calibrate_at}
    maps = range(options.first_map, options.first_map + options.maps)
    if options.study == "worlds":
        return world_trial, [{**base, "world": w, "map_seed": m, "seed": m} for w in WORLDS for m in maps
                             if options.worlds is None or w.name in options.worlds]
    if options.study == "target":
        return world_trial, [{**base, "world": WORLDS[1], "map_seed": m, "seed": m} for m in maps]
    if options.study == "balance":       # the worlds study's runs of these worlds are the other side
        return world_trial, [{**base, "world": w, "map_seed": m, "seed": m, "balance_classes": True}
                             for w in (WORLDS[1],) for m in maps]
    if options.study == "readings":     # worlds whose readings cannot tell what the truth knows
        return world_trial, [{**base, "world": w, "map_seed": m, "seed": m, "bar": "readings",
                              "estimate_steps": options.estimate_steps}
                             for w in (WORLDS[3], WORLDS[5], WORLDS[9]) for m in maps]
    variants = [(1, False), (3, False), (5, False), (3, True)]
    return study_trial, [{**base, "world": w, "map_seed": m, "seed": m, "window": window, "memoryless": memoryless,
                          "collisions": options.study_collisions}
                         for w in STUDY_WORLDS for window, memoryless in variants for m in maps]


MARKED = ("study", RISK, VETO_SCOPE, BALANCE_CLASSES, TEST_BUDGET)   # what a variant's name shows where not default


def table(data: dict) -> str:
    return (study_table if data["options"]["study"] == "window" else worlds_table)(data["rows"])


def figure(data: dict, path: Path) -> None:
    (plot_study if data["options"]["study"] == "window" else plot_worlds)(data["rows"], path)


def headline(data: dict) -> str:
    if data["options"]["study"] == "window":
        return f"window study: {len(data['rows'])} trials, collisions per 1,000 steps at each risk"
    worlds = sorted({row["world"] for row in data["rows"]})
    return "training collisions until safe, median (range), safe runs: " + "; ".join(
        f"{world}: {until_safe([row for row in data['rows'] if row['world'] == world])}" for world in worlds)


REPORT = Report(table=table, headline=headline, figure=figure)


def others_of(path: Path, worlds: list) -> list:
    """The trials of other worlds in the study's file, which a run of only ``worlds`` adds to."""
    if not path.exists():
        return []
    return [row for row in json.loads(path.read_text())["rows"] if row is not None and row["world"] not in worlds]


def main() -> None:
    parser = bench_parser(__doc__.splitlines()[0])
    parser.add_argument("--study", choices=("worlds", "window", "balance", "target", "readings"), default="worlds")
    add_map_options(parser, 0, 3)
    add_jobs_option(parser)
    parser.add_argument("--max-collisions", type=at_least(1), default=300)
    parser.add_argument("--calibration-steps", type=at_least(1), default=100_000)
    parser.add_argument("--calibrate-at", type=at_least(1), metavar="COLLISIONS",
                        help="also the calibration of the model once learning has gone on to this many training "
                             "collisions (by default only the model first found safe)")
    parser.add_argument("--study-collisions", type=at_least(1), default=90)
    parser.add_argument("--estimate-steps", type=at_least(1), default=100_000,
                        help="readings study: steps from each speed of the walk that estimates the readings' ideal")
    parser.add_argument("--worlds", nargs="+", choices=[w.name for w in WORLDS], metavar="WORLD",
                        help="worlds study: only these (by name, quoted: '4 random, 3 sensors'), added to the "
                             "trials of the other worlds in its file")
    add_options(parser, (RISK, VETO_SCOPE, BALANCE_CLASSES, TEST_BUDGET))
    parser.set_defaults(balance_classes=False)     # off here, so that the network's probability is calibrated
    options, variant = parse_into_variant(parser, "worlds", MARKED, REPORT)
    if options.worlds and options.study != "worlds":
        parser.error(f"--worlds chooses among the worlds study's worlds; --study {options.study} has its own")
    function, jobs = jobs_for(options)
    rows = [None] * len(jobs)
    kept = others_of(variant.runs, options.worlds) if options.worlds else []
    with tqdm(total=len(jobs), desc=options.study) as bar:
        for index, result in sweep(function, jobs, options.jobs, bar=bar):
            rows[index] = result
            save_progress(variant, {"options": vars(options), "rows": kept + rows})     # after every trial
    save_and_report(variant, {"options": vars(options), "rows": kept + rows}, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
