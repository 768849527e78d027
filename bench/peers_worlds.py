"""The head-to-head with RL where an event does not decide its outcome (issue 25): movers, three sensors, noise.

Per world, --seeds seeds on each of --maps maps (the same for every method):
  - self-learning: this project's loop with its defaults (or its --risk, --veto-scope and training settings, such as
    --weight-decay), checked every 3 collisions (``truth.learn_until_safe``);
  - Q-table: tabular Q-learning as in bench/peers.py, over the observation as a discrete state (a dict: with three
    sensors an event is one of 20^9);
  - DQN and PPO: stable-baselines3, as in bench/peers.py.
The RL methods train on ``UavGrid-v0`` with the world's movers, sensors and noise, and are checked every
--check-every steps (so their collisions until safe are known to within the collisions of that many steps).

The bar is ``evaluation.truth``'s: from each speed a 10,000-step evaluation walk beside the agent's ideal's,
in the same random streams, with at most the ideal's collisions plus 1 per 10,000 steps and at least 90% of its
forward moves, against the ideal at one of the ``--risks`` levels (``truth.AtAnyRisk``: an RL agent picks its own
caution from its rewards). The self-learner's ideal is the ideal veto. An RL agent's is the greedy walker
(``collision_free``: a random rotation on a quarter of the steps) that goes forward exactly where a collision is at
most that risk likely and turns left elsewhere. In the worlds where the readings cannot tell what the truth knows
(a patrol beside the path, noisy readings) "likely" is what the readings can tell (``truth.ReadingsTruth``), for
every method alike; elsewhere it is the truth.
``--window`` is every method's: the readings per event the self-learner learns on and the RL agents observe, and
the window of the events whose means are the readings' ideal.

Needs the peers extra: .venv/bin/pip install -e '.[peers]'.
Run: .venv/bin/python bench/peers_worlds.py [--seeds 3] [--maps 1] [--jobs 2] [--max-rl-steps 100000] [--window 3]
     [--risk 0.5] [--veto-scope trained|known|all] [--weight-decay 0.3] ...   (the self-learner's; where --window or
     these are not the default, the variant is named by them: window1, risk0.25, veto-all, weight-decay1)
Writes results/peers_worlds/<variant>/runs.json after every finished run (``--resume`` goes on from it), then its
table.md and figure.png.
"""

import json
import math
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from peers import q_learning, ratio_line, rl_model
from harness import (Report, add_jobs_option, add_map_options, add_seed_option, at_least, bench_parser,
                     collisions_callback, map_seeds, parse_into_variant, require_stable_baselines3, save_and_report,
                     save_progress)
from tqdm import tqdm
from worlds import NOISE, THREE_SENSORS, WorldSpec

from collision_learner.core.model import RISK, WINDOW_LENGTH, ModelConfig
from collision_learner.core.policy import TEST_BUDGET, VETO_SCOPE
from collision_learner.core.self_learning import SelfLearner
from collision_learner.core.training import TrainingConfig
from collision_learner.evaluation.collision_free import greedy_decider
from collision_learner.evaluation.truth import (
    AtAnyRisk,
    ReadingsTruth,
    TruthCheck,
    greedy_ideal_decider,
    learn_until_safe,
    readings_means,
    true_probability,
    vetoing_decider,
)
from collision_learner.experiment.sweep import add_cluster_option, sweep
from uav_grid_sim.motion import Action
from uav_grid_sim.settings import add_options, config_from_options, settings_of

METHODS = ("self-learning", "Q-table", "DQN", "PPO")
PEERS = METHODS[1:]
MAX_SELF_LEARNING_COLLISIONS = 300
WORLDS = {"4 random": (WorldSpec("4 random", "random", 4), "truth"),
          "4 patrol": (WorldSpec("4 patrol", "patrol", 4), "readings"),
          "4 random, 3 sensors": (WorldSpec("4 random, 3 sensors", "random", 4, THREE_SENSORS), "truth"),
          "4 random, 3 sensors, noise": (WorldSpec("4 random, 3 sensors, noise", "random", 4, THREE_SENSORS, NOISE),
                                         "readings")}


class Judge:
    """One run's bar: the agent's evaluation against its ideal, on a world of its own (streams apart from training)."""

    def __init__(self, job: dict, greedy: bool):
        spec, bar = WORLDS[job["world"]]
        self.model = ModelConfig(sensors=spec.sensors, risk=job["risk"], window_length=job["window_length"])
        world = spec.world(job["map_seed"], job["seed"] + 1)
        probability = ReadingsTruth(world, readings_means(world, self.model.window_length, self.model.risk,
                                                          job["seed"], job["estimate_steps"])) \
            if bar == "readings" else true_probability(world)
        ideal = greedy_ideal_decider if greedy else vetoing_decider
        self.check = AtAnyRisk([TruthCheck(world, self.model.window_length, risk, job["seed"],
                                           ideal=ideal(probability, risk)) for risk in job["risks"]])
        # the ideals' walks are walked: the share of their events the readings' estimate met
        self.readings_covered = probability.covered if bar == "readings" else None
        self.safe_at = None          # {"collisions", "steps"} when first found safe
        self.evaluation = None

    def judge(self, choose, collisions: int, steps: int) -> bool:
        """``choose(event)``: the agent's greedy action now. True once it is safe."""
        self.evaluation = self.check.evaluate_walker(lambda: greedy_decider(choose), cut_short=True)
        if self.evaluation.safe:
            self.safe_at = {"collisions": collisions, "steps": steps}
        return self.evaluation.safe


def policy_choice(predict):
    """``choose(event)``: the greedy action of a policy that does not change during a check, asked once per event."""
    known = {}

    def choose(event):
        action = known.get(event)
        if action is None:
            action = known[event] = Action(int(predict(np.array(event, dtype=np.float32))))
        return action
    return choose


def environment(job: dict):
    from uav_grid_sim.gym import UavGridEnv
    spec, _ = WORLDS[job["world"]]
    return UavGridEnv(grid=spec.world(job["map_seed"], job["seed"]).grid, sensors=spec.sensors, noise=spec.noise,
                      window_length=job["window_length"])


def self_learning_run(job: dict) -> dict:
    spec, bar = WORLDS[job["world"]]
    judge = Judge(job, greedy=False)
    learner = SelfLearner(spec.world(job["map_seed"], job["seed"]), judge.model, job["training"],
                          job["seed"], veto_scope=job["veto_scope"], test_budget=job["veto_test_budget"])
    run = learn_until_safe(learner, judge.check, MAX_SELF_LEARNING_COLLISIONS)
    return {"collisions_until_safe": run.collisions, "steps_until_safe": run.moves, "collisions": learner.collisions,
            "steps": learner.moves, "evaluation": run.evaluation.summary(), "readings_covered": judge.readings_covered}


def q_table_run(job: dict, alpha=0.5, gamma=0.99, epsilon=0.1) -> dict:
    """bench/peers.py's tabular Q-learning, a row per event met; an event never updated is all zeros, whose greedy
    action is the first, a left turn."""
    judge, values = Judge(job, greedy=True), {}
    collisions = 0

    def stop(steps: int, collided: bool) -> bool:
        nonlocal collisions
        collisions += collided
        return steps % job["check_every"] == 0 and judge.judge(
            lambda event: Action(int(np.argmax(values.get(event, np.zeros(len(Action)))))), collisions, steps)
    steps = q_learning(environment(job), job["seed"], lambda event: values.setdefault(event, np.zeros(len(Action))),
                       job["max_rl_steps"], stop, alpha, gamma, epsilon)
    return rl_result(judge, collisions, steps)


def deep_rl_run(job: dict) -> dict:
    judge, env = Judge(job, greedy=True), environment(job)
    model = rl_model(job["method"], env, job["seed"])

    def check(steps: int, collisions: int) -> bool:
        choose = policy_choice(lambda observation: model.predict(observation, deterministic=True)[0])
        return judge.judge(choose, collisions, steps)
    callback = collisions_callback(check, job["check_every"])
    model.learn(total_timesteps=job["max_rl_steps"], callback=callback)
    return rl_result(judge, len(callback.collided_at), int(model.num_timesteps))


def rl_result(judge: Judge, collisions: int, steps: int) -> dict:
    safe = judge.safe_at or {}
    return {"collisions_until_safe": safe.get("collisions"), "steps_until_safe": safe.get("steps"),
            "collisions": collisions, "steps": steps,
            "evaluation": judge.evaluation.summary() if judge.evaluation else None,
            "readings_covered": judge.readings_covered}


def run_job(job: dict, progress=None) -> dict:
    torch.set_num_threads(1)
    started = time.perf_counter()
    method = job["method"]
    result = self_learning_run(job) if method == "self-learning" else q_table_run(job) if method == "Q-table" \
        else deep_rl_run(job)
    return {**{key: job[key] for key in ("method", "world", "map_seed", "seed")}, **result,
            "seconds": time.perf_counter() - started}


def until_safe(run: dict) -> float:
    return math.inf if run["collisions_until_safe"] is None else run["collisions_until_safe"]


def median_text(value: float, digits: str = "g") -> str:
    return "not reached" if math.isinf(value) else format(value, digits)


def judged_by(world: str, runs: list) -> str:
    """What a world's bar is, with how much of it the readings' estimate holds (runs older than that record lack it):
    where the estimate met few of the events its ideal's walks decided on, the rest were judged by the truth."""
    if WORLDS[world][1] != "readings":
        return "the truth"
    covered = [run["readings_covered"] for run in runs if run.get("readings_covered") is not None]
    if not covered:
        return "the readings"
    share = f"{min(covered):.1%}" + ("" if min(covered) == max(covered) else f" to {max(covered):.1%}")
    return f"the readings; their estimate held the events of {share} of its ideal's decisions, the truth the rest"


def world_table(world: str, runs: list) -> list:
    lines = [f"**{world}** (judged by {judged_by(world, runs)}):", "",
             "| method | training collisions until safe, median (range), safe runs | steps until safe, median | "
             "training collisions per 1,000 steps | last evaluation, collisions per 1,000 steps: agent / ideal | "
             "forward moves / ideal's | the ideal's risk where safe | s per run, median |",
             "|---|---|---|---|---|---|---|---|"]
    medians = {}
    for method in METHODS:
        mine = [run for run in runs if run["method"] == method]
        if not mine:
            continue
        reached = [run["collisions_until_safe"] for run in mine if run["collisions_until_safe"] is not None]
        medians[method] = statistics.median(map(until_safe, mine))
        spread = f" ({min(reached)}-{max(reached)})" if reached else ""
        steps = statistics.median(math.inf if run["steps_until_safe"] is None else run["steps_until_safe"]
                                  for run in mine)
        rate = statistics.median(1000 * run["collisions"] / run["steps"] for run in mine)
        evaluations = [run["evaluation"] for run in mine if run["evaluation"]]
        agent = statistics.median(e["collisions_per_1000"] for e in evaluations)
        ideal = statistics.median(e["ideal_collisions_per_1000"] for e in evaluations)
        kept = statistics.median(e["forward_kept"] for e in evaluations)
        cut = " (walks cut short)" if not all(e["finished"] for e in evaluations) else ""
        risks = ", ".join(f"{e['risk']:g}" for e in evaluations if e["safe"]) or "-"
        lines.append(f"| {method} | {median_text(medians[method])}{spread}, {len(reached)} of {len(mine)} | "
                     f"{median_text(steps, ',.0f')} | {rate:.2f} | {agent:.2f} / {ideal:.2f}{cut} | {kept:.3f} | "
                     f"{risks} | {statistics.median(run['seconds'] for run in mine):.0f} |")
    peers = [method for method in PEERS if method in medians]
    own = medians.get("self-learning", math.inf)
    if peers and not math.isinf(own):
        spent = {method: statistics.median(run["collisions"] for run in runs if run["method"] == method)
                 for method in peers}
        lines += ["", ratio_line(own, {method: medians[method] for method in peers}, spent, "safe")]
    return lines + [""]


def plot(runs: list, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    worlds = [world for world in WORLDS if any(run["world"] == world for run in runs)]
    figure, panels = plt.subplots(1, len(worlds), figsize=(4.2 * len(worlds), 4), sharey=True, squeeze=False)
    for axes, world in zip(panels[0], worlds):
        for index, method in enumerate(METHODS):
            mine = [run for run in runs if run["world"] == world and run["method"] == method]
            for offset, run in zip(np.linspace(-0.25, 0.25, len(mine)), mine):
                reached = run["collisions_until_safe"] is not None
                value = run["collisions_until_safe"] if reached else run["collisions"]
                axes.scatter(index + offset, max(value, 1), s=16, color=f"C{index}",
                             facecolors=f"C{index}" if reached else "none")
        axes.set_xticks(range(len(METHODS)), METHODS, fontsize=8)
        axes.set_yscale("log")
        axes.set_title(world, fontsize=9)
    panels[0][0].set_ylabel("training collisions")
    figure.suptitle("Training collisions until safe (a point per run; hollow: not safe within its budget, at what it "
                    "spent)", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def table(runs: list) -> str:
    lines = ["Training collisions until safe by the truth's bar (`bench/peers_worlds.py`), per world:", ""]
    for world in WORLDS:
        mine = [run for run in runs if run["world"] == world]
        if mine:
            lines += world_table(world, mine)
    return "\n".join(lines)


def headline(data: dict) -> str:
    cells = []
    for world in WORLDS:
        mine = [run for run in data["runs"] if run["world"] == world and run["method"] == "self-learning"]
        if mine:
            safe = [run for run in mine if run["collisions_until_safe"] is not None]
            cells.append(f"{world}: {median_text(statistics.median(until_safe(run) for run in mine))} "
                         f"({len(safe)} of {len(mine)} safe)")
    return "self-learner's training collisions until safe, median: " + "; ".join(cells)


REPORT = Report(table=lambda data: table(data["runs"]), headline=headline,
                figure=lambda data, path: plot(data["runs"], path))


LEARNER_SETTINGS = (RISK, VETO_SCOPE, TEST_BUDGET, *settings_of(TrainingConfig))      # the self-learner's
NAMED_SETTINGS = (WINDOW_LENGTH, *LEARNER_SETTINGS)                      # those that name the outputs
RESUME_SETTINGS = ("risks", "max_rl_steps", "check_every", "estimate_steps", *(s.name for s in NAMED_SETTINGS))


def run_key(run: dict) -> tuple:
    return run["method"], run["world"], run["map_seed"], run["seed"]


def finished_runs(path: Path, options, parser) -> list:
    """The runs a stopped bench left in ``path``, if they were run with the same settings."""
    if not path.exists():
        return []
    stored = json.loads(path.read_text())
    def setting(values, name):        # a setting newer than the file: it ran at its default
        value = values.get(name, parser.get_default(name))
        return sorted(value) if name == "risks" else value
    differ = [f"--{name.replace('_', '-')} {setting(stored['options'], name)} (now {getattr(options, name)})"
              for name in RESUME_SETTINGS if setting(stored["options"], name) != setting(vars(options), name)]
    if differ:
        parser.error(f"--resume: {path} holds runs of other settings: {', '.join(differ)}")
    return stored["runs"]


def main() -> None:
    parser = bench_parser(__doc__)
    add_seed_option(parser, 3)
    add_map_options(parser, 0, 1)
    parser.add_argument("--worlds", nargs="+", default=list(WORLDS), choices=WORLDS)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=METHODS)
    add_jobs_option(parser)
    add_cluster_option(parser)
    parser.add_argument("--risks", type=RISK.parse, nargs="+", default=[0.05, 0.1, 0.25, 0.5], metavar="RISK",
                        help="the ideals' risk levels: an agent is safe when it is safe against one of them")
    parser.add_argument("--max-rl-steps", type=at_least(1), default=100_000)
    parser.add_argument("--check-every", type=at_least(1), default=1_000,
                        help="training steps between an RL agent's checks")
    parser.add_argument("--estimate-steps", type=at_least(1), default=100_000,
                        help="steps from each speed of the walk that estimates the readings' ideal")
    parser.add_argument("--resume", action="store_true",
                        help="keep the finished runs of the JSON (of the same --risks, --max-rl-steps, --check-every, "
                             "--estimate-steps, --window and the self-learner's settings) and run only the missing "
                             "ones")
    add_options(parser.add_argument_group("every method's observation"), (WINDOW_LENGTH,))
    add_options(parser.add_argument_group("the self-learner's settings"), LEARNER_SETTINGS)
    options, variant = parse_into_variant(parser, "peers_worlds", NAMED_SETTINGS, REPORT)
    require_stable_baselines3(parser, options.methods, instead="--methods self-learning Q-table")
    runs = finished_runs(variant.runs, options, parser) if options.resume else []
    done = {run_key(run) for run in runs}
    jobs = [job for job in ({"method": method, "world": world, "map_seed": map_seed, "seed": seed,
                             "risk": options.risk, "window_length": ModelConfig(
                                 sensors=WORLDS[world][0].sensors, window_length=options.window_length).window_length,
                             "risks": sorted(options.risks),
                             "max_rl_steps": options.max_rl_steps, "check_every": options.check_every,
                             "estimate_steps": options.estimate_steps, "veto_scope": options.veto_scope,
                             "veto_test_budget": options.veto_test_budget,
                             "training": config_from_options(TrainingConfig, options)}
                            for seed in range(options.seeds) for map_seed in map_seeds(options)
                            for world in options.worlds for method in options.methods)
            if run_key(job) not in done]        # seeds outermost: a bench stopped early has every map and world
    with tqdm(total=len(jobs), desc="runs", unit="run") as bar:
        for _, result in sweep(run_job, jobs, options.jobs, options.cluster, bar):
            runs.append(result)
            save_progress(variant, {"options": vars(options), "runs": runs})
    save_and_report(variant, {"options": vars(options), "runs": runs}, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
