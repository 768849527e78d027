"""``experiment``: independent self-learning trials, reproducing the paper's Table I and Fig. 3.

Writes into ``--out``: results.json, table1.md (in a world whose events do not decide their outcome, with
movers or noise, yardstick.md instead: the world's truth against the ideal veto), fig3_movements.png,
metrics.png (the paper's world only), map.png, map.txt, and per trial trial_<k>/model.pt (load with
``classifier.load_classifier``) and trial_<k>/memory.npz (``memory.load_memory``).
results.json is rewritten after every finished trial, so a crash loses at most the trials still running.
"""

import argparse
import os
import shutil
import signal
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from collision_learner.core.checkpoint import aside_name
from collision_learner.core.model import ModelConfig
from collision_learner.core.policy import TEST_BUDGET, VETO_SCOPE
from collision_learner.core.run_settings import RUN_ITERATIONS
from collision_learner.core.self_learning import DEFAULT_MAX_MOVES_PER_COLLISION, SelfLearner, evaluation_walk
from collision_learner.core.training import TrainingConfig
from collision_learner.evaluation.plots import plot_map, plot_metrics, plot_movements
from collision_learner.evaluation.report import (
    first_perfect_iteration,
    table_one,
    table_one_markdown,
    yardstick_line,
    yardstick_markdown,
)
from collision_learner.evaluation.truth import ideal_walk, yardstick
from collision_learner.experiment.results import write_json
from collision_learner.experiment.sweep import SweepError, add_cluster_option, sweep
from collision_learner.view.rerun_sink import RerunSink, add_sink_options, sink_of
from uav_grid_sim.grid import GridMap, MapError, MapSpec
from uav_grid_sim.motion import SPEEDS
from uav_grid_sim.noise import NoiseModel
from uav_grid_sim.settings import add_options, config_from_options, settings_of
from uav_grid_sim.world import World

MAX_SEED = 2**32 - 1      # what every generator seeded from it (numpy, torch) takes


@dataclass(frozen=True)
class TrialSpec:
    trial: int               # 1-based
    seed: int                # walk, weight initialisation and batch order
    map_seed: int
    map: MapSpec
    model: ModelConfig
    training: TrainingConfig
    iterations: int
    eval_steps: int
    max_moves_per_collision: int
    out: str
    rerun: RerunSink = None   # where trial 1's live view goes; None: no view
    veto_scope: str = VETO_SCOPE.default
    noise: NoiseModel = NoiseModel()
    test_budget: float = TEST_BUDGET.default

    def world(self, grid: GridMap) -> World:
        """The trial's world on ``grid``: its sensors, its noise, and its seed for the movers and the noise."""
        return World(grid, self.model.max_range, sensors=self.model.sensor_list, noise=self.noise, seed=self.seed)


def run_trial(spec: TrialSpec, progress=None) -> tuple[dict, dict]:
    """Learn up to ``spec.iterations`` iterations, then run the evaluation walks; returns the trial's record and its
    files (``trial_<k>/model.pt`` and ``memory.npz``, as bytes), which the caller writes: the trial may run on
    another host. ``progress`` (``sweep.Progress``) hears how many collisions it has learnt."""
    torch.set_num_threads(1)  # one trial per core; a tiny LSTM gains nothing from more threads
    started = time.perf_counter()
    grid = spec.map.build(spec.map_seed)
    learner = SelfLearner(spec.world(grid), spec.model, spec.training, spec.seed,
                          spec.max_moves_per_collision, spec.veto_scope, spec.test_budget)
    decided = learner.fleet[0].world.events_decide_outcomes      # else the test set's labels mean nothing
    if spec.rerun is not None:
        from collision_learner.view.rerun_view import RunView  # rerun's viewer start-up only when a view is asked for
        learner.view = RunView(spec.rerun.open(), sensors=spec.model.sensor_list)
        learner.view.map(grid.blocked, grid.start)
        if not decided:
            learner.view.outcome_undecided()
    records = []
    try:
        while learner.collisions < spec.iterations * len(SPEEDS):
            record = learner.learn_next_collision()
            if record is None:
                break
            records.append(record.to_dict())
            if progress is not None:
                progress.done(len(records))
    finally:
        if learner.view is not None:
            learner.view.close()
    with tempfile.TemporaryDirectory() as folder:
        learner.export(folder)
        files = {f"trial_{spec.trial}/{path.name}": path.read_bytes() for path in sorted(Path(folder).iterdir())}
    learning_seconds = time.perf_counter() - started
    trial = {"trial": spec.trial, "seed": spec.seed, "map_seed": spec.map_seed,
             "stopped_early": len(records) < spec.iterations * len(SPEEDS), "moves": learner.moves,
             "learning_seconds": learning_seconds, "collisions": records, "tests": learner.tests_made,
             "tests_collided": learner.tests_collided}
    if not decided:
        measured = yardstick(spec.world(grid), learner.classifier, spec.eval_steps, spec.seed) \
            if spec.eval_steps else None
        return {**trial, "yardstick": measured}, files
    walks = [evaluation_walks(spec, grid, learner, speed) for speed in SPEEDS] if spec.eval_steps else []
    return {**trial, "first_perfect_iteration": first_perfect_iteration(records), "evaluation": walks}, files


def evaluation_walks(spec: TrialSpec, grid: GridMap, learner: SelfLearner, speed: int) -> dict:
    """The learner's evaluation walk at ``speed`` and, in the same random streams, the ideal veto's (``truth``)."""
    walked = asdict(evaluation_walk(spec.world(grid), learner.classifier, spec.eval_steps, speed, spec.seed,
                                    learner.test_events))
    ideal = ideal_walk(spec.world(grid), spec.model.window_length, speed, spec.eval_steps, spec.model.risk, spec.seed)
    return {**walked, "forward_share": walked["forward_moves"] / walked["steps"], "ideal_collisions": ideal.collisions,
            "ideal_forward_share": ideal.forward_share}


def _positive(text: str) -> int:
    return _integer(text, 1, "a positive integer")


def _non_negative(text: str) -> int:
    return _integer(text, 0, "an integer of 0 or more")


def _integer(text: str, lowest: int, expected: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
    if value < lowest:
        raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}")
    return value


def _seed(text: str) -> int:
    value = _integer(text, 0, f"an integer from 0 to {MAX_SEED}")
    if value > MAX_SEED:
        raise argparse.ArgumentTypeError(f"expected an integer from 0 to {MAX_SEED}, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="experiment", formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Run independent trials of the self-learning collision avoider (no ROS needed) and "
                    "write results.json, Table I, the Fig. 3 and metric plots, the map, models and memories.")
    run = parser.add_argument_group("run")
    run.add_argument("--trials", type=_positive, default=3, help="independent trials (the paper ran 3)")
    add_options(run, (RUN_ITERATIONS,))
    run.add_argument("--seed", type=_seed, default=0, help="base seed; trial k (from 0) uses seed+k")
    run.add_argument("--out", default="experiment_out", help=(
        "output folder; the run is written beside it and moved into place once complete, so a failed run "
        "never mixes with an earlier one"))
    run.add_argument("--force", action="store_true",
                     help="replace an --out that holds an earlier run (it is kept as OUT.old-<time>)")
    run.add_argument("--jobs", type=_non_negative, default=0,
                     help="processes running trials in parallel; the default %(default)s means one per trial, at "
                          "most twice the cores; results do not depend on it")
    run.add_argument("--eval-steps", type=_non_negative, default=10_000,
                     help="steps of the evaluation walk at each speed after learning (veto on every window); "
                          "0 skips it")
    run.add_argument("--max-moves-per-collision", type=_positive, default=DEFAULT_MAX_MOVES_PER_COLLISION,
                     help="a trial stops early when no collision comes within this many moves")
    add_cluster_option(run)
    world = parser.add_argument_group("world")
    add_options(world, settings_of(MapSpec) + settings_of(NoiseModel))
    world.add_argument("--map-per-trial", action="store_true",
                       help="draw a new random map for each trial from its seed, instead of one map from --seed "
                            "for all")
    net = parser.add_argument_group("model and training")
    add_options(net, settings_of(ModelConfig) + settings_of(TrainingConfig) + (VETO_SCOPE, TEST_BUDGET))
    add_sink_options(parser, "live view in Rerun (trial 1)")
    return parser


def specs_from_arguments(arguments, out: str = None) -> list:
    """TrialSpecs for parsed arguments, writing into ``out`` (default ``--out``); raises ValueError (or MapError)
    naming any bad value."""
    map_spec = config_from_options(MapSpec, arguments)
    model = config_from_options(ModelConfig, arguments)
    training = config_from_options(TrainingConfig, arguments)
    noise = config_from_options(NoiseModel, arguments)
    map_spec.build(arguments.seed)  # fail before any work on a map that cannot be built
    if arguments.seed + arguments.trials - 1 > MAX_SEED:
        raise ValueError(f"--seed {arguments.seed} with {arguments.trials} trials needs seeds up to "
                         f"{arguments.seed + arguments.trials - 1}, past {MAX_SEED}")
    return [TrialSpec(trial=k + 1, seed=arguments.seed + k,
                      map_seed=arguments.seed + k if arguments.map_per_trial else arguments.seed,
                      map=map_spec, model=model, training=training, iterations=arguments.iterations,
                      eval_steps=arguments.eval_steps, max_moves_per_collision=arguments.max_moves_per_collision,
                      out=out or arguments.out, rerun=sink_of(arguments) if k == 0 else None,
                      veto_scope=arguments.veto_scope, noise=noise, test_budget=arguments.veto_test_budget)
            for k in range(arguments.trials)]


def run_trials(specs: list, jobs: int, on_trial_done=lambda trials: None, show_progress: bool = True,
               cluster: str = None) -> list:
    """Run the trials (in ``jobs`` processes, or on the Ray cluster at ``cluster``), writing each one's files into
    its ``out`` and calling ``on_trial_done`` with all finished trials after each."""
    total = sum(spec.iterations * len(SPEEDS) for spec in specs)
    finished = []
    with tqdm(total=total, unit="collision", desc="learning", disable=not show_progress, file=sys.stderr) as bar:
        for index, (trial, files) in sweep(run_trial, specs, jobs, cluster, bar, tracked=True):
            for name, data in files.items():
                path = Path(specs[index].out) / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            finished.append(trial)
            finished.sort(key=lambda done: done["trial"])
            on_trial_done(finished)
    return finished


def _what_was_kept(work: Path, out: Path) -> str:
    """Where the finished trials of a run that stopped midway are; with none finished, "" and its folder goes."""
    if not work.exists() and (out / "results.json").exists():
        return f"; the run is complete in {out}"           # stopped while it printed its summary
    if (work / "results.json").exists():
        return f"; finished trials are in {work / 'results.json'}"
    shutil.rmtree(work, ignore_errors=True)
    return ""


def _interrupt(*_) -> None:
    raise KeyboardInterrupt


def summary_lines(trials: list) -> list:
    lines = []
    for trial in trials:
        last = trial["collisions"][-1] if trial["collisions"] else None
        line = f"trial {trial['trial']} (seed {trial['seed']}): "
        if last is None:
            line += "no collision learnt"
        elif "yardstick" in trial:
            line += f"{last['iteration']} iterations, {last['moves']} moves, " + (
                yardstick_line(trial["yardstick"]) if trial["yardstick"] else "not evaluated (--eval-steps 0)")
        else:
            line += (f"{last['iteration']} iterations, {last['moves']} moves, 100% accuracy first at iteration "
                     f"{trial['first_perfect_iteration'] or 'never'}, final {last['metrics']['misclassified']} "
                     f"misclassified")
        if trial["stopped_early"]:
            line += " (stopped early: no new collision within --max-moves-per-collision)"
        for walk in trial.get("evaluation", ()):
            line += (f"\n  evaluation walk at speed {walk['speed']}: {walk['collisions']} collisions in "
                     f"{walk['steps']} steps, {100 * walk['forward_share']:.1f}% forward moves (the ideal veto: "
                     f"{walk['ideal_collisions']} collisions, {100 * walk['ideal_forward_share']:.1f}%)")
        lines.append(line)
    return lines


def _planned(parser, arguments) -> tuple[Path, Path, list]:
    """The output folder, the folder the run is written in until it is complete, and the trials; a bad argument
    ends the command with argparse's one-line error."""
    out = Path(arguments.out)
    if out.exists() and not out.is_dir():
        parser.error(f"argument --out: {out} is a file, not a folder")
    if out.is_dir() and any(out.iterdir()) and not arguments.force:
        parser.error(f"argument --out: {out} holds an earlier run; give a new folder, or --force to replace it "
                     f"(the earlier run is kept as {out}.old-<time>)")
    work = out.with_name(f".{out.name}.partial-{os.getpid()}")     # moved into place once the run is complete
    try:
        specs = specs_from_arguments(arguments, str(work))
    except (ValueError, MapError) as error:
        parser.error(str(error))
    if arguments.cluster is not None and specs[0].rerun is not None:
        parser.error("argument --cluster: trial 1 may run on another host, so its live Rerun view is not "
                     "available there; leave out the --rerun option")
    try:
        work.mkdir(parents=True)
    except OSError as error:
        parser.error(f"argument --out: cannot write beside {out}: {error.strerror}")
    return out, work, specs


def main(argv=None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    out, work, specs = _planned(parser, arguments)
    signal.signal(signal.SIGTERM, _interrupt)      # kill, docker stop: its pool ends with it
    try:
        return _run(arguments, out, work, specs)
    except KeyboardInterrupt:                      # from the partial folder's first file on: named, or gone
        print(f"\ninterrupted{_what_was_kept(work, out) or ' before any trial finished: nothing was written'}",
              file=sys.stderr)
        return 130


def _run(arguments, out: Path, work: Path, specs: list) -> int:
    grid = specs[0].map.build(specs[0].map_seed)
    (work / "map.txt").write_text(grid.to_text())
    config = {"arguments": vars(arguments), "model": specs[0].model.to_dict(), "training": specs[0].training.to_dict(),
              "map": asdict(specs[0].map), "noise": asdict(specs[0].noise)}

    def save(trials):
        write_json({"config": config, "trials": trials}, work / "results.json")

    started = time.perf_counter()
    try:
        trials = run_trials(specs, arguments.jobs or min(len(specs), 2 * (os.cpu_count() or 1)), save,
                            cluster=arguments.cluster)
    except SweepError as error:
        print(f"experiment: {error}{_what_was_kept(work, out)}", file=sys.stderr)
        return 1
    if all("yardstick" in trial for trial in trials):     # a world whose events do not decide their outcome
        markdown = yardstick_markdown(trials)
        write_json({"config": config, "trials": trials, "wall_seconds": time.perf_counter() - started},
                   work / "results.json")
        (work / "yardstick.md").write_text(markdown)
    else:
        table = table_one(trials, min(arguments.iterations, 50))
        markdown = table_one_markdown(table, min(arguments.iterations, 50))
        write_json({"config": config, "trials": trials,
                    "table1": {metric: [asdict(best) for best in bests] for metric, bests in table.items()},
                    "wall_seconds": time.perf_counter() - started}, work / "results.json")
        (work / "table1.md").write_text(markdown)
        plot_metrics(trials, work / "metrics.png")
    plot_movements(trials, work / "fig3_movements.png")
    plot_map(grid, work / "map.png", trials[0]["collisions"])
    if out.is_dir() and any(out.iterdir()):
        aside = aside_name(out)
        out.rename(aside)
        print(f"the earlier run in {out} is now {aside}", file=sys.stderr)
    elif out.is_dir():
        out.rmdir()
    work.rename(out)
    print(markdown)
    print("\n".join(summary_lines(trials)))
    print(f"\n{len(trials)} trials in {time.perf_counter() - started:.1f} s; outputs in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
