"""Benchmark of the new worlds' cost (issue: the paper's future work, built): steps per second with 0, 4 and 16
movers (random, patrol and bounce in turn) and 1 and 3 sensors (-45, 0, 45), noise off and on.

- the world alone, in process: ``World.step`` with uniformly random actions from the start of a 25 x 25 map
  (seed 0), a reset after each collision, --steps steps, the best of --repeats runs (this machine's clock
  wanders between two speeds, so the best is the figure that repeats);
- the learning loop, in process: ``SelfLearner`` for --iterations iterations, its moves per second of walking
  (the time of its training phases taken out), the median of --repeats runs;
- the stack in lockstep (grid_sim, learner and random_walk as processes, no Rerun view): steps per second while
  walking, as bench/ros_stack.py measures them, with a parameters file made for each world; the median of
  --repeats runs;
- with --baseline DIR (another commit's checkout, ``git worktree add DIR COMMIT``): the world alone in the paper's
  world from DIR's sources, alternated with this tree's (each the best of 5 runs, the median of --repeats such),
  and the ratio: the new worlds must not slow the paper's world down.

Run: scripts/ros-env .venv/bin/python bench/world_speed.py [--repeats 3] [--baseline DIR]; writes
results/world_speed/<variant>/ and prints its table.
"""

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import torch
import yaml
from harness import Report, at_least, bench_parser, parse_into_variant, save_and_report
from ros_stack import timed_stack_run

from collision_learner.core.model import ModelConfig
from collision_learner.core.self_learning import SelfLearner
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import Action
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.sensor import parse_sensors
from uav_grid_sim.world import World

ROOT = Path(__file__).resolve().parents[1]
KINDS = "random,patrol,bounce"
THREE = "-45,0,45"
NOISE = NoiseModel(noise_sigma=0.5, dropout=0.02, spurious=0.01)
WORLDS = [(movers, sensors, noise) for movers in (0, 4, 16) for sensors in ("0", THREE) for noise in (False,)] + \
         [(4, THREE, True)]
# The world alone, from any checkout's sources: only what the paper's World has always offered.
WORLD_ALONE = """
import sys, time
import numpy as np
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import Action
from uav_grid_sim.world import World
steps, repeats = int(sys.argv[1]), int(sys.argv[2])
world = World(generate_map(seed=0))
actions = [Action(int(action)) for action in np.random.default_rng(0).integers(3, size=steps)]
best = 0.0
for _ in range(repeats):
    world.reset()
    started = time.perf_counter()
    for action in actions:
        world.step(action)
        if world.crashed:
            world.reset()
    best = max(best, steps / (time.perf_counter() - started))
print(best)
"""


def world_of(movers: int, sensors: str, noisy: bool) -> World:
    return World(generate_map(seed=0, mover_count=movers, mover_kinds=KINDS), sensors=parse_sensors(sensors, 20),
                 noise=NOISE if noisy else NoiseModel(), seed=0)


def world_steps_per_second(movers: int, sensors: str, noisy: bool, steps: int) -> float:
    world = world_of(movers, sensors, noisy)
    actions = [Action(int(action)) for action in np.random.default_rng(0).integers(3, size=steps)]
    started = time.perf_counter()
    for action in actions:
        world.step(action)
        if world.crashed:
            world.reset()
    return steps / (time.perf_counter() - started)


def loop_moves_per_second(movers: int, sensors: str, noisy: bool, iterations: int) -> float:
    torch.set_num_threads(1)
    learner = SelfLearner(world_of(movers, sensors, noisy), ModelConfig(sensors=sensors), seed=0)
    started, training = time.perf_counter(), 0.0
    for _ in range(3 * iterations):
        record = learner.learn_next_collision()
        training += record.training["seconds"]
    return learner.moves / (time.perf_counter() - started - training)


def params_file(folder: Path, movers: int, sensors: str, noisy: bool) -> Path:
    sections = yaml.safe_load((ROOT / "config" / "stack.yaml").read_text())
    world = sections["/**/grid_sim"]["ros__parameters"]
    world.update(mover_count=movers, mover_kinds=KINDS, sensors=sensors)
    if noisy:
        world.update(noise_sigma=NOISE.noise_sigma, dropout=NOISE.dropout, spurious=NOISE.spurious)
    sections["/**/learner"]["ros__parameters"]["sensors"] = sensors
    path = folder / f"world_{movers}_{len(sensors.split(','))}_{int(noisy)}.yaml"
    path.write_text(yaml.safe_dump(sections))
    return path


def baseline_ratio(baseline: str, steps: int, repeats: int) -> dict:
    """The paper's world alone, this tree against ``baseline``, alternated run by run."""
    rates = {"this tree": [], "baseline": []}
    for _ in range(repeats):
        for name, source in (("this tree", str(ROOT)), ("baseline", baseline)):
            environment = dict(os.environ, PYTHONPATH=os.pathsep.join([source, os.environ.get("PYTHONPATH", "")]))
            run = subprocess.run([sys.executable, "-c", WORLD_ALONE, str(steps), "5"], capture_output=True,
                                 text=True, check=True, env=environment, cwd=tempfile.gettempdir())
            rates[name].append(float(run.stdout))
    medians = {name: statistics.median(values) for name, values in rates.items()}
    return {"steps_per_second": medians, "ratio": medians["this tree"] / medians["baseline"]}


def table(data: dict) -> str:
    lines = ["| movers | sensors | noise | the world alone, steps/s | the learning loop, walking, moves/s | "
             "the stack in lockstep, walking, steps/s |", "|---|---|---|---|---|---|"]
    lines += [f"| {row['movers']} | {row['sensors']} | {'on' if row['noise'] else 'off'} | "
              f"{row['world_steps_per_second']:,.0f} | {row['loop_moves_per_second']:,.0f} | "
              f"{row['stack_steps_per_second']:,.0f} |" for row in data["rows"]]
    if "paper_world_against_baseline" in data:
        lines += ["", f"The paper's world alone, this tree / baseline: "
                      f"{data['paper_world_against_baseline']['ratio']:.3f}"]
    return "\n".join(lines) + "\n"


def headline(data: dict) -> str:
    paper = data["rows"][0]
    return (f"the paper's world: {paper['world_steps_per_second']:,.0f} steps/s alone, "
            f"{paper['stack_steps_per_second']:,.0f} in the stack")


REPORT = Report(table=table, headline=headline)


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--steps", type=at_least(1), default=100_000)
    parser.add_argument("--iterations", type=at_least(1), default=5)
    parser.add_argument("--repeats", type=at_least(1), default=3)
    parser.add_argument("--baseline", help="a checkout of another commit, for the paper's world side by side")
    options, variant = parse_into_variant(parser, "world_speed", ("steps", "iterations", "repeats", "baseline"),
                                          REPORT)
    rclpy.init()
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for movers, sensors, noisy in WORLDS:
            world = max(world_steps_per_second(movers, sensors, noisy, options.steps) for _ in range(options.repeats))
            loop = statistics.median(loop_moves_per_second(movers, sensors, noisy, options.iterations)
                                     for _ in range(options.repeats))
            stack = statistics.median(
                timed_stack_run(options.iterations, rerun=False,
                                extra=("--params-file", str(params_file(Path(folder), movers, sensors, noisy))))
                ["steps_per_second_walking"] for _ in range(options.repeats))
            rows.append({"movers": movers, "sensors": len(sensors.split(",")), "noise": noisy,
                         "world_steps_per_second": world, "loop_moves_per_second": loop,
                         "stack_steps_per_second": stack})
            print(f"{movers:2d} movers, {rows[-1]['sensors']} sensors{', noise' if noisy else ''}: world {world:,.0f}"
                  f" steps/s, loop {loop:,.0f} moves/s, stack {stack:,.0f} steps/s", flush=True)
    figures = {"rows": rows}
    if options.baseline:
        figures["paper_world_against_baseline"] = baseline_ratio(options.baseline, options.steps, options.repeats)
    rclpy.shutdown()
    save_and_report(variant, figures, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
