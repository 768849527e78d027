"""Head-to-head with RL: training collisions until collision-free, each agent judged against its own ideal.

Methods, each over --seeds seeds on each of --maps maps (the same maps and seeds for every method):
  - self-learning: this project's loop (``SelfLearner``, its defaults), checked after every collision (its
    model changes only then, and a check of an unchanged agent gives the same verdict);
  - Q-table: tabular Q-learning over the event as a discrete state (alpha 0.5, gamma 0.99, epsilon 0.1);
  - DQN: stable-baselines3, MlpPolicy, defaults except learning_starts=1000, exploration_fraction=0.2;
  - PPO: stable-baselines3, MlpPolicy, defaults.
The RL methods train on ``UavGrid-v0`` and are checked after every collision and every 1,000 steps.

The bar is ``collision_learner.evaluation.collision_free``: from each speed 1, 2 and 3 a 10,000-step check walk with no
collision and at least 90 % of the forward moves its ideal makes in the same random stream (the
self-learning walk with the true veto; the RL walk, greedy with a random rotation on 25 % of the steps,
going forward exactly where it is safe). Beside it, the first check at which the agent's forward decisions
are right on every event of the map (every event some walk there meets) and on all 24,000 test events. A run
ends when all three are reached, or at its budget.

Needs the peers extra: .venv/bin/pip install -e '.[peers]'.
Run: .venv/bin/python bench/peers.py [--seeds 10] [--first-map 11] [--maps 2] [--jobs 2 | --cluster ADDRESS]
     [--max-rl-steps 100000]
Writes results/peers/<variant>/runs.json after every finished run, then its table.md and figure.png.
"""

import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from harness import (Report, add_jobs_option, add_map_options, add_seed_option, at_least, bench_parser,
                     collisions_callback, map_seeds, parse_into_variant, require_stable_baselines3, save_and_report,
                     save_progress)
from tqdm import tqdm

from collision_learner.core.self_learning import SelfLearner, walk
from collision_learner.evaluation.collision_free import GREEDY, VETOING, CollisionFreeCheck, Walker
from collision_learner.experiment.sweep import add_cluster_option, sweep
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import SPEEDS, Action
from uav_grid_sim.world import World

WINDOW_LENGTH = 3
RL_CHECK_EVERY = 1_000
MAX_SELF_LEARNING_COLLISIONS = 300   # 100 iterations
METHODS = ("self-learning", "Q-table", "DQN", "PPO")
PEERS = METHODS[1:]
MILESTONES = ("collision_free", "right_on_map", "right_on_all")


class Run:
    """One method's run on one map and seed: checks its decisions and records when each milestone is first met."""

    def __init__(self, map_seed: int, seed: int):
        self.bar = CollisionFreeCheck(World(generate_map(seed=map_seed)), WINDOW_LENGTH, seed)
        self.collisions = self.checks = 0
        self.reached = dict.fromkeys(MILESTONES)    # milestone -> {"collisions", "steps"} when first met
        self.wrong = None                            # (on all events, on the map's events) at the last check

    def checked(self, agent: Walker, steps: int) -> bool:
        """True once every milestone is met."""
        self.checks += 1
        self.wrong = self.bar.wrong(agent)
        at = {"collisions": self.collisions, "steps": steps}
        if self.reached["right_on_all"] is None and self.wrong[0] == 0:
            self.reached["right_on_all"] = at
        if self.reached["right_on_map"] is None and self.wrong[1] == 0:
            self.reached["right_on_map"] = at
        if self.reached["collision_free"] is None:
            verdict = self.bar.check(agent)
            if verdict.collision_free:
                self.reached["collision_free"] = {**at, "forward_kept": verdict.forward_kept}
        return all(self.reached.values())

    def result(self, steps: int) -> dict:
        return {"reached": self.reached, "collisions": self.collisions, "steps": steps, "checks": self.checks,
                "wrong_on_all": self.wrong[0], "wrong_on_map": self.wrong[1],
                "events_on_map": int(self.bar.on_map.sum())}


def self_learning_run(map_seed: int, seed: int) -> dict:
    import torch
    torch.set_num_threads(1)
    run = Run(map_seed, seed)
    learner = SelfLearner(World(generate_map(seed=map_seed)), seed=seed)
    while learner.collisions < MAX_SELF_LEARNING_COLLISIONS and learner.learn_next_collision() is not None:
        run.collisions = learner.collisions
        if run.checked(Walker(VETOING, learner.classifier.predict(run.bar.events)), learner.moves):
            break
    return run.result(learner.moves)


def q_table_run(map_seed: int, seed: int, max_steps: int, alpha=0.5, gamma=0.99, epsilon=0.1) -> dict:
    """Tabular Q-learning, one row of action values per test event; a row never updated is all zeros, whose
    greedy action is the first, a left turn."""
    from uav_grid_sim.gym import UavGridEnv
    run = Run(map_seed, seed)
    values = np.zeros((len(run.bar.keys), len(Action)))
    last_check = 0

    def stop(steps: int, collided: bool) -> bool:
        nonlocal last_check
        run.collisions += collided
        if not (collided or steps - last_check >= RL_CHECK_EVERY):
            return False
        last_check = steps
        return run.checked(Walker(GREEDY, values.argmax(axis=1)), steps)
    steps = q_learning(UavGridEnv(map_seed=map_seed), seed, lambda event: values[run.bar.row_of[event]], max_steps,
                       stop, alpha, gamma, epsilon)
    return run.result(steps)


def q_learning(env, seed: int, row, max_steps: int, stop, alpha: float, gamma: float, epsilon: float) -> int:
    """Epsilon-greedy tabular Q-learning on ``env`` for at most ``max_steps`` steps: ``row(event)`` is an event's
    action values, updated in place; ``stop(steps, collided)``, after every step, ends it early. The steps taken."""
    rng = np.random.default_rng(seed)
    observation, _ = env.reset(seed=seed)
    steps = 0
    while steps < max_steps:
        q = row(tuple(int(v) for v in observation))
        action = int(rng.integers(len(Action))) if rng.random() < epsilon else \
            int(rng.choice(np.flatnonzero(q == q.max())))
        observation, reward, terminated, truncated, info = env.step(action)
        steps += 1
        best = row(tuple(int(v) for v in observation)).max()
        q[action] += alpha * ((reward if terminated else reward + gamma * best) - q[action])
        if terminated or truncated:
            observation, _ = env.reset()
        if stop(steps, info["collided"]):
            break
    return steps


def deep_rl_run(method: str, map_seed: int, seed: int, max_steps: int) -> dict:
    import torch

    from uav_grid_sim.gym import UavGridEnv
    torch.set_num_threads(1)
    run, env = Run(map_seed, seed), UavGridEnv(map_seed=map_seed)
    observations = run.bar.events.astype(np.float32)
    model = rl_model(method, env, seed)

    def check(steps: int, collisions: int) -> bool:
        run.collisions = collisions
        return run.checked(Walker(GREEDY, model.predict(observations, deterministic=True)[0]), steps)
    callback = collisions_callback(check, RL_CHECK_EVERY, after_collisions=True)
    model.learn(total_timesteps=max_steps, callback=callback)
    run.collisions = len(callback.collided_at)
    return run.result(int(model.num_timesteps))


def rl_model(method: str, env, seed: int):
    """The stable-baselines3 agent of ``method`` ("DQN" or "PPO") with this bench's settings."""
    from stable_baselines3 import DQN, PPO
    if method == "PPO":
        return PPO("MlpPolicy", env, seed=seed, device="cpu")
    return DQN("MlpPolicy", env, learning_starts=1000, exploration_fraction=0.2, seed=seed, device="cpu")


@dataclass(frozen=True)
class Job:
    """One run: a method on a map with a seed, and the RL methods' budget."""
    method: str
    map_seed: int
    seed: int
    max_rl_steps: int


def run_job(job: Job, progress=None) -> tuple:
    started = time.perf_counter()
    if job.method == "self-learning":
        result = self_learning_run(job.map_seed, job.seed)
    elif job.method == "Q-table":
        result = q_table_run(job.map_seed, job.seed, job.max_rl_steps)
    else:
        result = deep_rl_run(job.method, job.map_seed, job.seed, job.max_rl_steps)
    result["seconds"] = time.perf_counter() - started
    return job.method, job.map_seed, job.seed, result


def ideal_forward_shares(map_seeds, seeds: int) -> dict:
    """The ideal walkers' forward share at each speed, median over maps and seeds: what the bar is relative to
    (the greedy ideal turns left wherever forward is not safe)."""
    shares = {kind: {speed: [] for speed in SPEEDS} for kind in (VETOING, GREEDY)}
    for map_seed in map_seeds:
        bar = Run(map_seed, 0).bar
        ideals = {VETOING: Walker(VETOING, ~bar.safe),
                  GREEDY: Walker(GREEDY, np.full(len(bar.keys), Action.ROTATE_LEFT)).ideal(bar.safe)}
        for kind, ideal in ideals.items():
            for seed in range(seeds):
                for speed in SPEEDS:
                    report = walk(bar.world, WINDOW_LENGTH, speed, bar.steps, ideal.decider(bar.row_of, set()),
                                  np.random.default_rng([seed, speed]))
                    shares[kind][speed].append(report.forward_share)
    return {kind: {str(speed): statistics.median(values) for speed, values in by_speed.items()}
            for kind, by_speed in shares.items()}


def first(run: dict, milestone: str) -> float:
    """Collisions until the milestone, infinite if the run did not reach it."""
    reached = run["reached"][milestone]
    return reached["collisions"] if reached else math.inf


def median_text(values) -> str:
    median = statistics.median(values)
    return "not reached" if math.isinf(median) else f"{median:g}"


def summarise(results: dict) -> dict:
    summary = {}
    for method in METHODS:
        runs = [run for by_map in results.get(method, {}).values() for run in by_map.values()]
        if not runs:
            continue
        entry = {"runs": len(runs)}
        for milestone in MILESTONES:
            reached = [r["reached"][milestone] for r in runs if r["reached"][milestone]]
            entry[milestone] = {"reached": len(reached), "collisions_median": statistics.median(
                first(r, milestone) for r in runs), "steps_median": statistics.median(
                r["reached"][milestone]["steps"] if r["reached"][milestone] else math.inf for r in runs)}
            if reached:
                entry[milestone]["collisions_min"] = min(at["collisions"] for at in reached)
                entry[milestone]["collisions_max"] = max(at["collisions"] for at in reached)
        kept = [r["reached"]["collision_free"]["forward_kept"] for r in runs if r["reached"]["collision_free"]]
        entry["forward_kept_median"] = statistics.median(kept) if kept else None
        entry["wrong_on_all_median"] = statistics.median(r["wrong_on_all"] for r in runs)
        entry["wrong_on_map_median"] = statistics.median(r["wrong_on_map"] for r in runs)
        entry["steps_run_median"] = statistics.median(r["steps"] for r in runs)
        entry["seconds_median"] = statistics.median(r["seconds"] for r in runs)
        summary[method] = entry
    return summary


def table(results: dict, summary: dict, ideal_shares: dict) -> str:
    def cell(entry, milestone):
        m = entry[milestone]
        spread = f" ({m['collisions_min']}-{m['collisions_max']})" if m["reached"] else ""
        median = "not reached" if math.isinf(m["collisions_median"]) else f"{m['collisions_median']:g}"
        return f"{median}{spread}, {m['reached']} of {entry['runs']}"

    lines = ["Training collisions until each milestone, median over all runs (a run that did not reach it counts as "
             "infinite), with the range over the runs that did and how many did:", "",
             "| method | collision-free | steps until collision-free, median | its forward moves / its ideal's, "
             "median | right on the map's events | right on all 24,000 events | wrong decisions left at the end, "
             "all / on the map, median | s per run, median |",
             "|---|---|---|---|---|---|---|---|"]
    for method, entry in summary.items():
        steps = entry["collision_free"]["steps_median"]
        kept = entry["forward_kept_median"]
        lines.append(f"| {method} | {cell(entry, 'collision_free')} | "
                     f"{'not reached' if math.isinf(steps) else f'{steps:,.0f}'} | "
                     f"{'-' if kept is None else f'{kept:.3f}'} | {cell(entry, 'right_on_map')} | "
                     f"{cell(entry, 'right_on_all')} | {entry['wrong_on_all_median']:,.0f} / "
                     f"{entry['wrong_on_map_median']:,.0f} | {entry['seconds_median']:.0f} |")
    peers = [m for m in PEERS if m in summary]
    if "self-learning" in summary and peers:
        spent = {m: statistics.median(r["collisions"] for by_map in results[m].values() for r in by_map.values())
                 for m in peers}
        lines += ["", ratio_line(summary["self-learning"]["collision_free"]["collisions_median"],
                                 {m: summary[m]["collision_free"]["collisions_median"] for m in peers}, spent,
                                 "collision-free")]
    maps = sorted({int(m) for by_map in results.values() for m in by_map})
    lines += ["", "Per map, median collisions until collision-free (how many runs reached it):", "",
              "| method | " + " | ".join(f"map {m}" for m in maps) + " |", "|---|" + "---|" * len(maps)]
    for method in summary:
        row = []
        for m in maps:
            runs = list(results[method].get(str(m), {}).values())
            row.append(f"{median_text([first(r, 'collision_free') for r in runs])} "
                       f"({sum(bool(r['reached']['collision_free']) for r in runs)} of {len(runs)})" if runs else "-")
        lines.append(f"| {method} | " + " | ".join(row) + " |")
    on_map = {int(m): next(iter(runs.values()))["events_on_map"] for by_map in results.values()
              for m, runs in by_map.items() if runs}
    lines += ["", "Events of the map (every event some walk from the start meets, of 24,000): " +
              ", ".join(f"map {m}: {on_map[m]:,}" for m in sorted(on_map)) + ".", "",
              "The ideals' forward share of the check walks at speeds 1 / 2 / 3, median over maps and seeds: "
              "the self-learning walker with the true veto " +
              " / ".join(f"{100 * ideal_shares[VETOING][str(s)]:.1f} %" for s in SPEEDS) +
              "; the greedy walker going forward exactly where it is safe (left turns elsewhere) " +
              " / ".join(f"{100 * ideal_shares[GREEDY][str(s)]:.1f} %" for s in SPEEDS) + "."]
    return "\n".join(lines) + "\n"


def ratio_line(own: float, peers_median: dict, peers_spent: dict, bar: str) -> str:
    """The best peer's median training collisions until ``bar`` over self-learning's; where no peer's median got
    there, what the peers had spent in their budget makes it a lower bound."""
    best = min(peers_median.values())
    if math.isinf(best):
        spent = min(peers_spent.values())
        return (f"Best peer / self-learning, median collisions until {bar}: more than {spent / own:.1f} x (no peer's "
                f"median reached it within its budget; it had spent {spent:g} collisions by then) (target: at least "
                f"10 x).")
    return f"Best peer / self-learning, median collisions until {bar}: {best / own:.1f} x (target: at least 10 x)."


def plot(results: dict, path: Path) -> None:
    """Per run, the collisions until collision-free and until right on the map's events, on a log axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = [m for m in METHODS if m in results]
    maps = sorted({int(m) for by_map in results.values() for m in by_map})
    figure, panels = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    titles = {"collision_free": "until collision-free", "right_on_map": "until right on every event of the map"}
    for axes, (milestone, title) in zip(panels, titles.items()):
        for index, method in enumerate(names):
            runs = sorted(((int(m), run) for m, by_seed in results[method].items() for run in by_seed.values()),
                          key=lambda item: item[0])
            for offset, (map_seed, run) in zip(np.linspace(-0.3, 0.3, len(runs)), runs):
                colour = f"C{maps.index(map_seed)}"
                reached = run["reached"][milestone]
                axes.scatter(index + offset, reached["collisions"] if reached else run["collisions"], s=16,
                             color=colour, facecolors=colour if reached else "none")
            median = statistics.median(first(run, milestone) for _, run in runs)
            if not math.isinf(median):
                axes.hlines(median, index - 0.35, index + 0.35, color="black")
        axes.set_xticks(range(len(names)), names)
        axes.set_yscale("log")
        axes.set_title(title, fontsize=10)
    for colour, map_seed in enumerate(maps):
        panels[0].scatter([], [], s=16, color=f"C{colour}", label=f"map {map_seed}")
    panels[0].legend(fontsize=8, loc="upper left")
    panels[0].set_ylabel("training collisions")
    figure.suptitle("Collisions to learn to avoid them (a point per run; hollow: not reached within its budget, "
                    "at what it spent; bar: median)", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def headline(data: dict) -> str:
    summary = summarise(data["runs"])
    medians = {method: entry["collision_free"]["collisions_median"] for method, entry in summary.items()}
    return "training collisions until collision-free, median: " + ", ".join(
        f"{method} {'not reached' if math.isinf(median) else f'{median:g}'}" for method, median in medians.items())


REPORT = Report(table=lambda data: table(data["runs"], summarise(data["runs"]), data["ideal_shares"]),
                headline=headline, figure=lambda data, path: plot(data["runs"], path))
MARKED = ("seeds", "first_map", "maps", "max_rl_steps", "methods")


def main() -> None:
    parser = bench_parser(__doc__)
    add_seed_option(parser, 10)
    add_map_options(parser, 11, 2, "random maps besides the default one (seed 0)", lowest_first=1)
    add_jobs_option(parser)
    add_cluster_option(parser)
    parser.add_argument("--max-rl-steps", type=at_least(1), default=100_000,
                        help="a Q-table or RL run stops here if it has not reached every milestone")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    options, variant = parse_into_variant(parser, "peers", MARKED, REPORT)
    require_stable_baselines3(parser, options.methods, instead="--methods self-learning Q-table")
    results = {}
    jobs = [Job(method, map_seed, seed, options.max_rl_steps) for seed in range(options.seeds)
            for map_seed in map_seeds(options, with_default_map=True) for method in options.methods]
    with tqdm(total=len(jobs), desc="runs") as bar:
        for _, (method, map_seed, seed, result) in sweep(run_job, jobs, options.jobs, options.cluster, bar):
            results.setdefault(method, {}).setdefault(str(map_seed), {})[str(seed)] = result
            save_progress(variant, {"runs": results})
    shares = ideal_forward_shares(map_seeds(options, with_default_map=True), min(options.seeds, 3))
    save_and_report(variant, {"runs": results, "ideal_shares": shares}, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
