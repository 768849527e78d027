"""Head-to-head with deep RL (issue: Gymnasium environment): training collisions until collision-free.

Methods, each over --seeds seeds on the default map (map seed 0, as the paper's single map):
  - self-learning: this project's loop (``SelfLearner``), checked after every collision (its model only
    changes then);
  - DQN: stable-baselines3, MlpPolicy, defaults except learning_starts=1000, exploration_fraction=0.2;
  - PPO: stable-baselines3, MlpPolicy, defaults.
RL trains on ``UavGrid-v0`` and is checked after every collision and every 1,000 steps.

Collision-free: a 10,000-step walk started at each of the speeds 1, 2 and 3 has no collision and at least
20 % forward moves. Self-learning walks at random with the veto on every window; RL follows its greedy
policy, with a random rotation instead on 25 % of the steps so it does not replay one path. Both
policies are tabulated once per check over every possible observation (the 24,000 test events), which
also gives "drives into": the collision events on which the policy would move forward.

Needs the peers extra: .venv/bin/pip install -e '.[peers]'.
Run: .venv/bin/python bench/peers.py [--seeds 10] [--jobs 2] [--max-rl-steps 200000]
Writes bench/out/peers.json after every finished run, then docs/peers_table.md and docs/peers.png.
"""

import argparse
import json
import multiprocessing
import statistics
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from collision_learner.events import all_events, true_labels
from collision_learner.experiment import write_json
from collision_learner.policy import choose_action
from collision_learner.self_learning import SelfLearner, walk
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import ROTATIONS, SPEEDS, Action
from uav_grid_sim.world import World

CHECK_STEPS = 10_000
MIN_FORWARD_SHARE = 0.2
RANDOM_ROTATION_SHARE = 0.25
RL_CHECK_EVERY = 1_000
MAX_SELF_LEARNING_COLLISIONS = 300   # 100 iterations
METHODS = ("self-learning", "DQN", "PPO")
ROOT = Path(__file__).resolve().parent.parent


class Checker:
    """The collision-free test for a tabulated policy: event tuple -> action, or -> veto for self-learning."""

    def __init__(self, seed: int, window_length: int = 3, max_range: int = 20):
        self.world = World(generate_map(seed=0), max_range)
        self.window_length = window_length
        self.events = all_events(window_length, max_range)
        self.collision_events = true_labels(self.events).astype(bool)
        self.keys = list(map(tuple, self.events.tolist()))
        self.seed = seed
        self.checks = 0

    def walk(self, decide):
        """The smallest forward share of the three walks, or None as soon as one of them collides."""
        self.checks += 1
        shares = []
        for speed in SPEEDS:
            report = walk(self.world, self.window_length, speed, CHECK_STEPS, decide,
                          np.random.default_rng([self.seed, self.checks, speed]), stop_at_collision=True)
            if report.collisions:
                return None
            shares.append(report.forward_share)
        return min(shares)


class Progress:
    """Records the first check without a collision (any forward share) and stops at the first collision-free one."""

    def __init__(self):
        self.collisions = 0
        self.no_collision_at = None      # (collisions, steps, forward share) of the first check without one
        self.collision_free_at = None    # the same, once the forward share is at least MIN_FORWARD_SHARE too

    def checked(self, share, steps: int) -> bool:
        """True once collision-free."""
        if share is not None and self.no_collision_at is None:
            self.no_collision_at = (self.collisions, steps, share)
        if share is not None and share >= MIN_FORWARD_SHARE:
            self.collision_free_at = (self.collisions, steps, share)
        return self.collision_free_at is not None

    def summary(self, steps: int) -> dict:
        reached = self.collision_free_at
        return {"collisions": reached[0] if reached else self.collisions, "steps": reached[1] if reached else steps,
                "collision_free": reached is not None, "forward_share": reached[2] if reached else None,
                "no_collision_at": self.no_collision_at}


def self_learning_run(seed: int) -> dict:
    import torch
    torch.set_num_threads(1)
    checker, progress = Checker(seed), Progress()
    learner = SelfLearner(World(generate_map(seed=0)), seed=seed)

    def vetoes() -> dict:
        probabilities = learner.classifier.predict_proba(checker.events)
        return dict(zip(checker.keys, (probabilities >= learner.classifier.config.threshold).tolist()))

    while learner.collisions < MAX_SELF_LEARNING_COLLISIONS and learner.learn_next_collision() is not None:
        progress.collisions = learner.collisions
        table = vetoes()
        if progress.checked(checker.walk(lambda event, rng: choose_action(table[event], rng)), learner.moves):
            break
    table = vetoes()
    return {**progress.summary(learner.moves), "checks": checker.checks, "drives_into": int(np.sum(
        checker.collision_events & ~np.array([table[k] for k in checker.keys])))}


def rl_run(method: str, seed: int, max_steps: int) -> dict:
    import torch
    from stable_baselines3 import DQN, PPO
    from stable_baselines3.common.callbacks import BaseCallback

    from uav_grid_sim.gym import UavGridEnv
    torch.set_num_threads(1)
    checker, progress = Checker(seed), Progress()
    observations = checker.events.astype(np.float32)
    env = UavGridEnv(map_seed=0)
    if method == "DQN":
        model = DQN("MlpPolicy", env, learning_starts=1000, exploration_fraction=0.2, seed=seed, device="cpu")
    else:
        model = PPO("MlpPolicy", env, seed=seed, device="cpu")

    def greedy_table() -> dict:
        return dict(zip(checker.keys, model.predict(observations, deterministic=True)[0].tolist()))

    def greedy_with_random_rotations(table):
        def pick(event, rng):
            if rng.random() < RANDOM_ROTATION_SHARE:
                return ROTATIONS[int(rng.integers(len(ROTATIONS)))]
            return Action(table[event])
        return pick

    class CollisionFreeCheck(BaseCallback):
        last_check = 0

        def _on_step(self) -> bool:
            collided = self.locals["infos"][0]["collided"]
            progress.collisions += collided
            if not (collided or self.num_timesteps - self.last_check >= RL_CHECK_EVERY):
                return True
            self.last_check = self.num_timesteps
            share = checker.walk(greedy_with_random_rotations(greedy_table()))
            return not progress.checked(share, self.num_timesteps)

    model.learn(total_timesteps=max_steps, callback=CollisionFreeCheck())
    table = greedy_table()
    return {**progress.summary(int(model.num_timesteps)), "checks": checker.checks, "drives_into": int(np.sum(
        checker.collision_events & (np.array([table[k] for k in checker.keys]) == Action.FORWARD)))}


def perfect_veto_shares(seeds: int) -> list:
    """The check's smallest forward share under a veto that is never wrong (the ground-truth labels): what
    the self-learning method's walk gets at best, since it differs from this only where its model errs."""
    shares = []
    for seed in range(seeds):
        checker = Checker(seed)
        table = dict(zip(checker.keys, checker.collision_events.tolist()))
        shares.append(checker.walk(lambda event, rng: choose_action(table[event], rng)))
    return shares


def run_job(job: tuple) -> tuple:
    method, seed, max_rl_steps = job
    started = time.perf_counter()
    result = self_learning_run(seed) if method == "self-learning" else rl_run(method, seed, max_rl_steps)
    result["seconds"] = time.perf_counter() - started
    return method, seed, result


def summarise(results: dict, seeds: int) -> dict:
    summary = {}
    for method in METHODS:
        runs = [results[method][str(seed)] for seed in range(seeds) if str(seed) in results.get(method, {})]
        if not runs:
            continue
        reached = [r for r in runs if r["collision_free"]]
        summary[method] = {
            "runs": len(runs), "collision_free": len(reached),
            "collisions_median": statistics.median(r["collisions"] for r in runs),
            "collisions_min": min(r["collisions"] for r in runs), "collisions_max": max(r["collisions"] for r in runs),
            "steps_median": statistics.median(r["steps"] for r in runs),
            "drives_into_median": statistics.median(r["drives_into"] for r in runs),
            "forward_share_median": statistics.median(r["forward_share"] for r in reached) if reached else None,
            "no_collision_collisions_median": statistics.median(
                r["no_collision_at"][0] if r["no_collision_at"] else r["collisions"] for r in runs),
            "no_collision_share_median": statistics.median(r["no_collision_at"][2] for r in runs
                                                           if r["no_collision_at"])
            if any(r["no_collision_at"] for r in runs) else None}
    return summary


def percent(share) -> str:
    return f"{100 * share:.1f} %" if share is not None else "-"


def write_table(summary: dict, perfect_shares: list, path: Path) -> None:
    lines = ["| method | collision-free | training collisions, median (min-max) | training steps, median | "
             "test events it drives into, median | forward share of the check walks, median | "
             "first check with no collision at any forward share: collisions, median (its share) |",
             "|---|---|---|---|---|---|---|"]
    for method, s in summary.items():
        share = percent(s["forward_share_median"])
        lines.append(f"| {method} | {s['collision_free']} of {s['runs']} | {s['collisions_median']:g} "
                     f"({s['collisions_min']}-{s['collisions_max']}) | {s['steps_median']:,.0f} | "
                     f"{s['drives_into_median']:g} | {share} | {s['no_collision_collisions_median']:g} "
                     f"({percent(s['no_collision_share_median'])}) |")
    rl = [summary[m]["collisions_median"] for m in ("DQN", "PPO") if m in summary]
    if "self-learning" in summary and rl:
        lines.append("")
        lines.append(f"Best RL peer / self-learning, median training collisions: "
                     f"{min(rl) / summary['self-learning']['collisions_median']:.1f} x (target: at least 10 x).")
    lines.append("")
    lines.append(f"A veto that is never wrong (the ground-truth labels) gets a forward share of "
                 f"{percent(statistics.median(perfect_shares))} ({percent(min(perfect_shares))}-"
                 f"{percent(max(perfect_shares))}) in one check per seed (its smallest share, that of the walk at "
                 f"speed 3). That is under the bar of {percent(MIN_FORWARD_SHARE)}: a random walk with a perfect "
                 f"veto does not reach it on this map, so the self-learning method passes it only when one of "
                 f"its many checks happens to come out above it.")
    path.write_text("\n".join(lines) + "\n")


def plot(results: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(6, 4))
    for index, method in enumerate(m for m in METHODS if m in results):
        runs = list(results[method].values())
        jitter = np.linspace(-0.15, 0.15, len(runs))
        for offset, run in zip(jitter, runs):
            axes.scatter(index + offset, run["collisions"], color=f"C{index}",
                         facecolors=f"C{index}" if run["collision_free"] else "none")
        axes.hlines(statistics.median(r["collisions"] for r in runs), index - 0.3, index + 0.3, color="black")
    names = [m for m in METHODS if m in results]
    axes.set_xticks(range(len(names)), names)
    axes.set_yscale("log")
    axes.set_ylabel("training collisions until collision-free")
    axes.set_title("Collisions to learn to avoid them (per seed; hollow: not reached; bar: median)", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--max-rl-steps", type=int, default=200_000, help="an RL run stops here if not collision-free")
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    parser.add_argument("--report-only", action="store_true", help="only redo the table and plot from peers.json")
    options = parser.parse_args()
    out = Path(__file__).parent / "out"
    out.mkdir(exist_ok=True)
    results_path = out / "peers.json"
    if options.report_only:
        saved = json.loads(results_path.read_text())
        results = saved.get("runs", saved)
    else:
        results = {}
        jobs = [(method, seed, options.max_rl_steps) for method in options.methods for seed in range(options.seeds)]
        with multiprocessing.get_context("spawn").Pool(options.jobs) as pool:
            for method, seed, result in tqdm(pool.imap_unordered(run_job, jobs), total=len(jobs), desc="runs"):
                results.setdefault(method, {})[str(seed)] = result
                write_json(results, results_path)
    summary = summarise(results, options.seeds)
    write_json({"runs": results, "summary": summary}, results_path)
    write_table(summary, perfect_veto_shares(options.seeds), ROOT / "docs" / "peers_table.md")
    plot(results, ROOT / "docs" / "peers.png")
    print((ROOT / "docs" / "peers_table.md").read_text())


if __name__ == "__main__":
    main()
