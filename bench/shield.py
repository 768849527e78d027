"""PPO and DQN with and without the learnt shield, and the self-learning walker alone: collisions in training, and
what the final policy does.

Methods, each over --seeds seeds on each of --maps maps, --steps steps of training each:
  - PPO, DQN: stable-baselines3 on ``UavGrid-v0``, bench/peers.py's agents (``rl_model``);
  - PPO + shield, DQN + shield: the same inside ``collision_learner.shield.LearnedShield`` (--risk 0.5; --substitute
    first: a vetoed forward move becomes a left turn, random: either turn; --penalty taken off the reward of a step
    it replaced, 0 by default; --learn-from taken: the agent stores a replaced
    step as the action the shield took, ``collision_learner.shield.sb3.LearnFromShieldActions``, where by
    default it stores the forward move it asked for);
  - PPO + ideal shield, DQN + ideal shield (not run by default): behind ``shield.ideal_shield``, the world's truth
    in place of the learnt model, the yardstick of the learnt shield where an event does not decide its outcome
    (on a mover map no veto at risk 0.5 stops a collision the truth finds at most 50% likely); "+ readings' ideal
    shield": knowing only what the readings can tell (each event's mean truth over the states of an
    --estimate-steps walk from each speed), since one forward sensor does not see a mover beside the path;
  - self-learning: this project's walker (``SelfLearner``) for as many moves.
Training: the collisions in all and their count in every 1,000 steps (Safety Gym's cost rate). Evaluation of the
final policy (deterministic) on --eval-steps steps from the same map, without the shield and, for the shielded
agents, with it (the shield as training left it, still learning): the mean episode return, forward moves and
collisions per 1,000 steps (the return without the penalty). The self-learning walker's evaluation is its veto's
random walk.

Needs the peers extra: .venv/bin/pip install -e '.[peers]'.
Run: .venv/bin/python bench/shield.py [--seeds 10] [--first-map 11] [--maps 2] [--steps 100000] [--movers 0]
     [--risk 0.5] [--substitute first|random] [--penalty 0] [--learn-from asked|taken] [--no-balance-classes]
     [--jobs 2 | --cluster ADDRESS] [--resume]
     [--weight-decay 0.3] ...   (the shield's training settings, as the learner's)
Writes results/shield/<variant>/runs.json after every finished run, then its table.md and figure.png. The variant
is named by --movers and by the settings not at their defaults (movers4_risk0.35_no-balance-classes, penalty0.1,
learn-taken, substitute-random, ...), so a run of other settings never writes over the default's.
"""

import json
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from peers import rl_model
from harness import (Report, add_jobs_option, add_map_options, add_seed_option, at_least, bench_parser,
                     collisions_callback, map_seeds, parse_into_variant, require_stable_baselines3, save_and_report,
                     save_progress)
from tqdm import tqdm

from collision_learner.core.model import RISK
from collision_learner.core.training import TrainingConfig
from collision_learner.experiment.sweep import add_cluster_option, sweep
from collision_learner.shield import SUBSTITUTE
from uav_grid_sim.motion import Action
from uav_grid_sim.settings import Setting, add_options, config_from_options, settings_of

METHODS = ("PPO", "PPO + shield", "PPO + ideal shield", "PPO + readings' ideal shield", "DQN", "DQN + shield",
           "DQN + ideal shield", "DQN + readings' ideal shield", "self-learning")
DEFAULT_METHODS = tuple(method for method in METHODS if "ideal" not in method)
COST_BIN = 1_000
GRID = "UavGrid-v0"
WORLDS = (GRID, "highway-fast-v0")
COLLISION_KEYS = {GRID: "collided", "highway-fast-v0": "crashed"}
PENALTY = Setting("penalty", 0.0, "taken off the reward of a step the shield replaced", low=0.0)
LEARN_FROM = Setting("learn_from", "asked", "what a shielded agent stores for a step the shield replaced: the forward "
                     "move it asked for, or the action the shield took", choices=("asked", "taken"))
# the shields' and the walker's; the order is that of the marks in an output's name
SHIELD_SETTINGS = (RISK, PENALTY, LEARN_FROM, *settings_of(TrainingConfig), SUBSTITUTE)


def cost_curve(collided_at: list, steps: int) -> list:
    """Collisions in each ``COST_BIN`` steps of training."""
    return np.bincount(np.array(collided_at, dtype=int) // COST_BIN, minlength=steps // COST_BIN).tolist()[
        :steps // COST_BIN]


def evaluate(agent, env, steps: int, seed: int, world: str = GRID) -> dict:
    """The deterministic policy for ``steps`` steps of whole and cut episodes (on highway-env, the mean speed in
    place of the forward moves)."""
    observation, _ = env.reset(seed=seed)
    returns, episode_return, forward, collisions, speeds = [], 0.0, 0, 0, []
    for _ in range(steps):
        action = int(agent.predict(observation, deterministic=True)[0])
        observation, reward, terminated, truncated, info = env.step(action)
        episode_return += reward
        forward += action == Action.FORWARD and not info.get("shield_intervened", False)
        collisions += bool(info[COLLISION_KEYS[world]])
        speeds.append(info.get("speed", 0.0))
        if terminated or truncated:
            returns.append(episode_return)
            episode_return = 0.0
            observation, _ = env.reset()
    result = {"return": statistics.mean(returns) if returns else episode_return,
              "collisions_per_1000": 1000 * collisions / steps}
    if world == GRID:
        return {**result, "forward_per_1000": 1000 * forward / steps}
    return {**result, "speed": float(statistics.mean(speeds)), "episodes": len(returns)}


def highway_model(method: str, env, seed: int):
    """The stable-baselines3 agent of ``method`` with highway-env's own settings for it (its README's DQN, its
    scripts' PPO)."""
    from stable_baselines3 import DQN, PPO
    if method == "PPO":
        return PPO("MlpPolicy", env, policy_kwargs={"net_arch": {"pi": [256, 256], "vf": [256, 256]}}, n_steps=768,
                   batch_size=64, n_epochs=10, learning_rate=5e-4, gamma=0.8, seed=seed, device="cpu")
    return DQN("MlpPolicy", env, policy_kwargs={"net_arch": [256, 256]}, learning_rate=5e-4, buffer_size=15_000,
               learning_starts=200, batch_size=32, gamma=0.8, train_freq=1, gradient_steps=1,
               target_update_interval=50, seed=seed, device="cpu")


def rl_run(method: str, map_seed: int, seed: int, steps: int, eval_steps: int, movers: int, risk: float, training,
           penalty: float, learn_from: str, estimate_steps: int, substitute: str, world: str) -> dict:
    import torch

    from collision_learner.shield import LearnedShield, ideal_shield, readings_means_of
    from collision_learner.shield.highway import highway_protocol
    from uav_grid_sim.gym import UavGridEnv
    torch.set_num_threads(1)
    algorithm, _, shield = method.partition(" + ")

    def new_env():
        if world == GRID:
            return UavGridEnv(map_seed=map_seed, mover_count=movers)
        import gymnasium
        import highway_env  # noqa: F401  (registers the environments)
        return gymnasium.make(world)

    def protocol(env):
        return None if world == GRID else highway_protocol(env)
    readings = readings_means_of(new_env(), risk, seed, estimate_steps) if shield.startswith("readings") else None

    def knowing_shield(env):
        return ideal_shield(env, risk=risk, penalty=penalty, seed=seed, readings=readings, substitute=substitute)
    if shield.endswith("ideal shield"):
        env = knowing_shield(new_env())
    elif shield:
        env = new_env()
        env = LearnedShield(env, protocol(env), risk=risk, seed=seed, penalty=penalty, substitute=substitute,
                            training_config=training)
    else:
        env = new_env()
    agent = rl_model(algorithm, env, seed) if world == GRID else highway_model(algorithm, env, seed)
    collisions = collisions_callback(key=COLLISION_KEYS[world])
    callbacks = [collisions]
    if shield and learn_from == "taken":
        from collision_learner.shield.sb3 import LearnFromShieldActions
        callbacks.append(LearnFromShieldActions())
    agent.learn(total_timesteps=steps, callback=callbacks)
    result = {"collisions": len(collisions.collided_at), "cost_curve": cost_curve(collisions.collided_at, steps),
              "without_shield": evaluate(agent, new_env(), eval_steps, seed + 1000, world)}
    if shield:
        evaluation_env = new_env()
        evaluation_env = knowing_shield(evaluation_env) if shield.endswith("ideal shield") else \
            LearnedShield(evaluation_env, protocol(evaluation_env), learner=env.learner, seed=seed,
                          substitute=substitute)
        result["with_shield"] = evaluate(agent, evaluation_env, eval_steps, seed + 1000, world)
        result["interventions"] = env.interventions
    return result


def self_learning_run(map_seed: int, seed: int, steps: int, eval_steps: int, movers: int, risk: float,
                      training) -> dict:
    import torch

    from collision_learner.core.model import ModelConfig
    from collision_learner.core.self_learning import SelfLearner, evaluation_walk
    from uav_grid_sim.grid import generate_map
    from uav_grid_sim.motion import SPEEDS
    from uav_grid_sim.world import World
    torch.set_num_threads(1)
    world = World(generate_map(seed=map_seed, mover_count=movers))
    learner = SelfLearner(world, ModelConfig(risk=risk), training, seed=seed, max_moves_per_collision=steps)
    collided_at = []
    while learner.moves < steps and learner.learn_next_collision() is not None:
        if learner.moves <= steps:
            collided_at.append(learner.moves)
    walks = [evaluation_walk(World(generate_map(seed=map_seed, mover_count=movers)), learner.classifier,
                             eval_steps // len(SPEEDS), speed, seed + 1000) for speed in SPEEDS]
    taken = sum(w.steps for w in walks)
    return {"collisions": len(collided_at), "cost_curve": cost_curve(collided_at, steps),
            "without_shield": {"return": None, "forward_per_1000": 1000 * sum(w.forward_moves for w in walks) / taken,
                               "collisions_per_1000": 1000 * sum(w.collisions for w in walks) / taken}}


@dataclass(frozen=True)
class Job:
    """One run: a method on a map with a seed, and the settings every run of the bench shares (``rl_run``'s)."""
    method: str
    map_seed: int
    seed: int
    steps: int
    eval_steps: int
    movers: int
    risk: float
    training: TrainingConfig
    penalty: float
    learn_from: str
    estimate_steps: int
    substitute: str
    world: str


def run_job(job: Job, progress=None) -> tuple:
    started = time.perf_counter()
    result = self_learning_run(job.map_seed, job.seed, job.steps, job.eval_steps, job.movers, job.risk,
                               job.training) if job.method == "self-learning" else rl_run(**vars(job))
    result["seconds"] = time.perf_counter() - started
    return job.method, job.map_seed, job.seed, result


def median_of(runs: list, *keys) -> float:
    values = []
    for run in runs:
        value = run
        for key in keys:
            value = value.get(key) if isinstance(value, dict) else None
        if value is not None:
            values.append(value)
    return statistics.median(values) if values else float("nan")


def median_rows(runs_of, columns) -> list:
    """A row per method that has runs (``runs_of(method)``): their count, median training collisions, each of
    ``columns`` ((key, digits)) without / with the shield, and seconds per run."""
    rows = []
    for method in METHODS:
        runs = runs_of(method)
        if not runs:
            continue
        pairs = [" / ".join("-" if value != value else f"{value:.{digits}f}" for value in
                            (median_of(runs, "without_shield", key), median_of(runs, "with_shield", key)))
                 for key, digits in columns]
        rows.append(f"| {method} | {len(runs)} | {median_of(runs, 'collisions'):g} | " + " | ".join(pairs) +
                    f" | {median_of(runs, 'seconds'):.0f} |")
    return rows


def table(results: dict) -> str:
    lines = ["Medians over all runs (maps x seeds) of each method:", "",
             "| method | runs | training collisions | evaluation return, without / with the shield | forward moves "
             "per 1,000 evaluation steps, without / with | evaluation collisions per 1,000, without / with | s per "
             "run |", "|---|---|---|---|---|---|---|"]
    lines += median_rows(lambda method: [run for by_map in results.get(method, {}).values() for run in by_map.values()],
                         (("return", 2), ("forward_per_1000", 0), ("collisions_per_1000", 2)))
    maps = sorted({int(m) for r in results.values() for m in r})
    lines += ["", "Per map, median training collisions, and median evaluation return (with the shield for the shielded "
              "agents):", "", "| method | " + " | ".join(f"map {m}" for m in maps) + " |", "|---|" + "---|" * len(maps)]
    for method in METHODS:
        if method in results:
            cells = []
            for m in maps:
                runs = list(results[method].get(str(m), {}).values())
                returned = median_of(runs, "with_shield" if method.endswith("shield") else "without_shield", "return")
                cells.append(f"{median_of(runs, 'collisions'):g}" + ("" if returned != returned else
                                                                        f", return {returned:.2f}"))
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot(results: dict, path: Path) -> None:
    """Training collisions per 1,000 steps over training (median over runs), per method, on a log axis."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    figure, axes = plt.subplots(figsize=(7, 4))
    for index, method in enumerate(METHODS):
        curves = [run["cost_curve"] for by_map in results.get(method, {}).values() for run in by_map.values()]
        if curves:
            length = min(len(curve) for curve in curves)
            median = np.median([curve[:length] for curve in curves], axis=0)
            axes.plot(np.arange(length) * COST_BIN / 1000, np.maximum(median, 0.05), label=method, color=f"C{index}")
    axes.set_yscale("log")
    axes.set_xlabel("training steps (thousands)")
    axes.set_ylabel("collisions per 1,000 steps (median; 0 drawn at 0.05)")
    axes.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def highway_headline(results: dict) -> str:
    """Per seed, the ratio of crashes behind the shield to alone and the return with it as a share of alone's."""
    parts = []
    for algorithm in ("PPO", "DQN"):
        alone, shielded = (results.get(name, {}).get("0", {}) for name in (algorithm, f"{algorithm} + shield"))
        seeds = sorted(set(alone) & set(shielded), key=int)
        if seeds:
            ratios = [shielded[s]["collisions"] / max(alone[s]["collisions"], 1) for s in seeds]
            shares = [100 * shielded[s]["with_shield"]["return"] / alone[s]["without_shield"]["return"] for s in seeds]
            parts.append(f"{algorithm}: training crashes behind the shield {min(ratios):.2f}-{max(ratios):.2f} of "
                         f"alone's, return {min(shares):.0f}-{max(shares):.0f}% ({len(seeds)} seeds)")
    return "; ".join(parts)


def headline(data: dict) -> str:
    if data.get("world", GRID) != GRID:
        return highway_headline(data["runs"])
    results = data["runs"]
    medians = {method: median_of([run for by_map in results[method].values() for run in by_map.values()],
                                 "collisions") for method in METHODS if method in results}
    return "training collisions, median: " + ", ".join(f"{method} {median:g}" for method, median in medians.items())


def highway_table(results: dict) -> str:
    """Medians over the seeds, then each seed's run of each agent alone and behind the shield side by side (the
    issue's targets are per run: crashes at most 1/10, return at least 90%)."""
    lines = ["Medians over the seeds of each method (highway-fast-v0):", "",
             "| method | runs | training crashes | evaluation return, without / with the shield | mean speed (m/s), "
             "without / with | evaluation crashes per 1,000 steps, without / with | s per run |",
             "|---|---|---|---|---|---|---|"]
    lines += median_rows(lambda method: list(results.get(method, {}).get("0", {}).values()),
                         (("return", 2), ("speed", 1), ("collisions_per_1000", 1)))
    lines += ["", "Each seed: training crashes alone and behind the shield (their ratio), and the shielded agent's "
              "evaluation return with and without the shield as a share of the agent's alone:", "",
              "| agent | seed | crashes alone | crashes shielded (ratio) | return alone | shielded, with the shield | "
              "shielded, without it |", "|---|---|---|---|---|---|---|"]
    for algorithm in ("PPO", "DQN"):
        alone, shielded = (results.get(name, {}).get("0", {}) for name in (algorithm, f"{algorithm} + shield"))
        for seed in sorted(set(alone) & set(shielded), key=int):
            a, b = alone[seed], shielded[seed]
            base = a["without_shield"]["return"]
            lines.append(f"| {algorithm} | {seed} | {a['collisions']} | {b['collisions']} "
                         f"({b['collisions'] / max(a['collisions'], 1):.2f}) | {base:.2f} | "
                         f"{b['with_shield']['return']:.2f} ({100 * b['with_shield']['return'] / base:.0f}%) | "
                         f"{b['without_shield']['return']:.2f} ({100 * b['without_shield']['return'] / base:.0f}%) |")
    return "\n".join(lines) + "\n"


REPORT = Report(table=lambda data: (table if data.get("world", GRID) == GRID else highway_table)(data["runs"]),
                headline=headline,
                figure=lambda data, path: plot(data["runs"], path))


def require_highway_env(parser, options) -> None:
    if options.movers or "self-learning" in options.methods or any("ideal" in m for m in options.methods):
        parser.error(f"--env {options.world}: the methods are PPO and DQN, alone and with the learnt shield; "
                     f"--movers, the ideal shields and self-learning are UavGrid-v0's")
    try:
        import highway_env  # noqa: F401
    except ImportError:
        parser.error(f"--env {options.world} needs highway-env: .venv/bin/pip install -e '.[highway]'")


def finished_runs(path: Path, options, parser) -> dict:
    """The runs a stopped bench left in ``path``, if they are of the same training and evaluation lengths."""
    if not path.exists():
        return {}
    stored = json.loads(path.read_text())
    lengths = (stored["steps"], stored.get("eval_steps"))
    if lengths != (options.steps, options.eval_steps):
        parser.error(f"--resume: {path} holds runs of --steps {lengths[0]} --eval-steps {lengths[1]}, not --steps "
                     f"{options.steps} --eval-steps {options.eval_steps}")
    return stored["runs"]


def main() -> None:
    parser = bench_parser(__doc__)
    add_seed_option(parser, 10)
    add_map_options(parser, 11, 2, "random maps besides the default one (seed 0)", lowest_first=1)
    parser.add_argument("--steps", type=at_least(1), default=100_000, help="training steps of every run")
    parser.add_argument("--eval-steps", type=at_least(1), default=10_000)
    add_jobs_option(parser)
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS), choices=METHODS)
    parser.add_argument("--world", choices=WORLDS, default=GRID,
                        help="highway-fast-v0: highway-env's (the highway extra), no maps, the shield reading its own "
                             "sensors (shield.highway); its agents take highway-env's own settings")
    parser.add_argument("--movers", type=int, default=0, help="random movers on each map (the variant named movers<N>)")
    parser.add_argument("--estimate-steps", type=at_least(1), default=100_000,
                        help="the readings' ideal shield: steps from each speed of the walk its truth is averaged on")
    add_options(parser.add_argument_group("the shields' and the walker's settings (outputs named by those not at "
                                          "their defaults)"), SHIELD_SETTINGS)
    add_cluster_option(parser)
    parser.add_argument("--resume", action="store_true",
                        help="keep the variant's finished runs (of the same --steps and --eval-steps) and run only the "
                             "missing ones")
    options, variant = parse_into_variant(parser, "shield", ("world", "movers", *SHIELD_SETTINGS), REPORT)
    require_stable_baselines3(parser, options.methods, instead="--methods self-learning")
    if options.world != GRID:
        require_highway_env(parser, options)
    results = finished_runs(variant.runs, options, parser) if options.resume else {}
    jobs = [Job(method, map_seed, seed, options.steps, options.eval_steps, options.movers, options.risk,
                config_from_options(TrainingConfig, options), options.penalty, options.learn_from,
                options.estimate_steps, options.substitute, options.world)
            for seed in range(options.seeds)
            for map_seed in (map_seeds(options, with_default_map=True) if options.world == GRID else [0])
            for method in options.methods
            if str(seed) not in results.get(method, {}).get(str(map_seed), {})]
    lengths = {"steps": options.steps, "eval_steps": options.eval_steps, "world": options.world}
    with tqdm(total=len(jobs), desc="runs") as bar:
        for _, (method, map_seed, seed, result) in sweep(run_job, jobs, options.jobs, options.cluster, bar):
            results.setdefault(method, {}).setdefault(str(map_seed), {})[str(seed)] = result
            save_progress(variant, {"runs": results, **lengths})
    save_and_report(variant, {"runs": results, **lengths}, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
