"""Benchmark of the ROS stack (issue: ROS 2 stack), side by side with the in-process loop (`experiment`).

- wall time of a 50-iteration learning run (seed 0), each command from its launch to its exit: ``experiment
  --trials 1 --eval-steps 0`` (the in-process loop, no evaluation walks) vs the ``stack`` command in
  lockstep, its nodes as processes and ``--composed`` (in the stack's process), each without the Rerun view
  (``--no-rerun``) and with it recording to an .rrd file, alternated --repeats times because this 2-core
  machine is noisy; medians and their ratios. The stack is timed from its launch to its
  exit (node start-up and shut-down included); its probe hears only
  ``collision`` and ``learner/status``, a few hundred messages, so it does not slow the walk;
- lockstep steps per second while walking, from that run: the steps between the first and the last
  collision heard, over the time between them less the training phases (training -> gathering status);
- reading-to-veto latency, p50 and p99, in a separate run of --latency-iterations: its probe hears every
  ``range`` and ``veto``, which adds a subscriber to both;
- with --baseline DIR (a checkout of another commit: ``git worktree add DIR COMMIT``), every run above also with
  DIR's sources first on PYTHONPATH, alternated with this tree's, and ``experiment`` of --trials trials too; the
  ratios of this tree's medians to the baseline's.

Run: scripts/ros-env .venv/bin/python bench/ros_stack.py [--iterations 50] [--baseline DIR]; writes
results/ros_stack/<variant>/.
"""

import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from harness import Report, at_least, bench_parser, parse_into_variant, save_and_report
from sensor_msgs.msg import Range
from uav_collision_msgs.msg import CollisionEvent, LearnerStatus, SafetyVeto

from uav_grid_sim.wire import message_step


def experiment_seconds(iterations: int, environment=None, trials: int = 1, walks: bool = False) -> float:
    """The ``experiment`` command's wall time, for ``trials`` trials, without the evaluation walks unless asked."""
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        subprocess.run(["experiment", "--trials", str(trials), "--iterations", str(iterations),
                        *([] if walks else ["--eval-steps", "0"]), "--out", str(Path(folder) / "out")],
                       check=True, capture_output=True, env=environment)
        return time.perf_counter() - started


def run_stack(node, iterations: int, rerun: bool, composed: bool = False, environment=None, extra=()) -> float:
    """Runs the stack command (with ``extra`` options) to its exit while ``node`` spins; returns the wall time."""
    with tempfile.TemporaryDirectory() as folder:
        view = ["--rerun-save", str(Path(folder) / "run.rrd")] if rerun else ["--no-rerun"]
        started = time.perf_counter()
        stack = subprocess.Popen(["stack", "--iterations", str(iterations), "--checkpoint-dir", folder, *view,
                                  *(["--composed"] if composed else []), *extra],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment)
        while stack.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.1)
        if stack.returncode:
            raise SystemExit(f"stack exited with code {stack.returncode}")
        return time.perf_counter() - started


def timed_stack_run(iterations: int, rerun: bool, composed: bool = False, environment=None, extra=()) -> dict:
    node = rclpy.create_node("bench_wall_probe")
    collisions, phases, training = [], [], {}    # (step, time); [start, end] of each training phase

    def on_status(status: LearnerStatus) -> None:
        now = time.perf_counter()
        if status.phase == LearnerStatus.PHASE_TRAINING and (not phases or len(phases[-1]) == 2):
            phases.append([now])
        elif status.phase == LearnerStatus.PHASE_GATHERING and phases and len(phases[-1]) == 1:
            phases[-1].append(now)
            training[status.collisions] = status.last_training_seconds

    node.create_subscription(CollisionEvent, "collision",
                             lambda c: collisions.append((c.step, time.perf_counter())), 50)
    node.create_subscription(LearnerStatus, "learner/status", on_status, 50)
    wall = run_stack(node, iterations, rerun, composed, environment, extra)
    node.destroy_node()
    (first_step, first), (last_step, last) = collisions[0], collisions[-1]
    training_time = sum(end - start for start, end in (p for p in phases if len(p) == 2) if first <= start < last)
    return {"seconds": wall, "steps": last_step, "training_seconds": sum(training.values()),
            "steps_per_second_walking": (last_step - first_step) / (last - first - training_time)}


def latency_run(iterations: int) -> dict:
    node = rclpy.create_node("bench_latency_probe")
    reading_times, veto_times = {}, {}
    node.create_subscription(Range, "range", lambda m: reading_times.setdefault(
        message_step(m), time.perf_counter()), 10)
    node.create_subscription(SafetyVeto, "veto", lambda m: veto_times.setdefault(m.step, time.perf_counter()), 10)
    run_stack(node, iterations, rerun=False)
    node.destroy_node()
    latencies = np.array([veto_times[s] - reading_times[s] for s in veto_times if s in reading_times]) * 1e3
    return {"readings": len(latencies), "latency_ms_p50": float(np.percentile(latencies, 50)),
            "latency_ms_p99": float(np.percentile(latencies, 99)), "latency_ms_max": float(latencies.max())}


def baseline_environment(folder: str) -> dict:
    """This environment with ``folder``'s sources (the package and uav_collision_common) first on PYTHONPATH."""
    root = Path(folder).resolve()
    if not (root / "collision_learner").is_dir():
        raise SystemExit(f"--baseline {folder}: no collision_learner/ there; give a checkout of this project")
    paths = [str(root), str(root / "colcon_ws" / "src" / "uav_collision_common"), os.environ.get("PYTHONPATH", "")]
    return dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in paths if p))


def side_figures(runs: dict, repeats: int) -> dict:
    experiment, stacks, viewed = runs["experiment"], runs["stack"], runs["stack_with_rerun"]
    composed, composed_viewed = runs["composed"], runs["composed_with_rerun"]
    figures = {"experiment_seconds": experiment, "stack_runs": stacks, "stack_with_rerun_runs": viewed,
               "composed_runs": composed, "composed_with_rerun_runs": composed_viewed,
               "composed_median": statistics.median(s["seconds"] for s in composed),
               "composed_with_rerun_median": statistics.median(s["seconds"] for s in composed_viewed),
               "stack_with_rerun_median": statistics.median(s["seconds"] for s in viewed),
               "steps_per_second_with_rerun_median": statistics.median(s["steps_per_second_walking"] for s in viewed),
               "experiment_median": statistics.median(experiment),
               "stack_median": statistics.median(s["seconds"] for s in stacks),
               "steps_per_second_median": statistics.median(s["steps_per_second_walking"] for s in stacks)}
    if runs.get("experiment_trials"):
        figures["experiment_trials_seconds"] = runs["experiment_trials"]
        figures["experiment_trials_median"] = statistics.median(runs["experiment_trials"])
    return figures


def measure(options, sides: dict) -> dict:
    """Every run of every side, alternated run by run."""
    runs = {side: {name: [] for name in ("experiment", "experiment_trials", "stack", "stack_with_rerun", "composed",
                                         "composed_with_rerun")} for side in sides}
    for _ in range(options.repeats):
        for side, environment in sides.items():
            mine = runs[side]
            mine["experiment"].append(experiment_seconds(options.iterations, environment))
            if len(sides) > 1:
                mine["experiment_trials"].append(experiment_seconds(options.iterations, environment,
                                                                    options.trials, walks=True))
            for name, rerun, composed in (("stack", False, False), ("stack_with_rerun", True, False),
                                          ("composed", False, True), ("composed_with_rerun", True, True)):
                mine[name].append(timed_stack_run(options.iterations, rerun, composed, environment))
    return runs


def side_lines(name: str, figures: dict, data: dict) -> list:
    ratio = figures["stack_median"] / figures["experiment_median"]
    lines = [f"[{name}] {data['iterations']} iterations, seed 0, median of {data['repeats']}: experiment "
             f"{figures['experiment_median']:.1f} s, ROS stack {figures['stack_median']:.1f} s (x{ratio:.2f})"]
    for index, (alone, stack) in enumerate(zip(figures["experiment_seconds"], figures["stack_runs"]), start=1):
        lines.append(f"  run {index}: experiment {alone:.1f} s | stack {stack['seconds']:.1f} s, {stack['steps']} "
                     f"steps, {stack['training_seconds']:.1f} s training, {stack['steps_per_second_walking']:.0f} "
                     f"steps/s walking")
    lines.append(f"  lockstep steps per second while walking: {figures['steps_per_second_median']:.0f} (median)")
    lines.append(f"  with rerun_viz recording to .rrd: {figures['stack_with_rerun_median']:.1f} s "
                 f"(x{figures['stack_with_rerun_median'] / figures['stack_median']:.2f} of the stack without it), "
                 f"{figures['steps_per_second_with_rerun_median']:.0f} steps/s walking "
                 f"(x{figures['steps_per_second_with_rerun_median'] / figures['steps_per_second_median']:.2f})")
    composed_ratio = figures["composed_median"] / figures["experiment_median"]
    viewed_ratio = figures["composed_with_rerun_median"] / figures["composed_median"]
    lines.append(f"  --composed: {figures['composed_median']:.1f} s (x{composed_ratio:.2f} of experiment); with "
                 f"rerun_viz recording: {figures['composed_with_rerun_median']:.1f} s (x{viewed_ratio:.2f} of "
                 f"--composed without it)")
    if "experiment_trials_median" in figures:
        lines.append(f"  experiment --trials {data['trials']} (evaluation walks included): "
                     f"{figures['experiment_trials_median']:.1f} s")
    return lines


def table(data: dict) -> str:
    lines = side_lines("this tree", data, data)
    if "baseline" in data:
        lines += side_lines(f"baseline {data['baseline']['folder']}", data["baseline"], data)
        lines.append("this tree over the baseline, medians: " + ", ".join(
            f"{key.removesuffix('_median')} x{value:.2f}" for key, value in data["over_baseline"].items()))
    latency = data["latency"]
    lines.append(f"reading-to-veto latency over {latency['readings']} readings ({data['latency_iterations']} "
                 f"iterations): p50 {latency['latency_ms_p50']:.2f} ms, p99 {latency['latency_ms_p99']:.2f} ms, "
                 f"max {latency['latency_ms_max']:.2f} ms")
    return "```text\n" + "\n".join(lines) + "\n```\n"


def headline(data: dict) -> str:
    viewed = data["stack_with_rerun_median"] / data["stack_median"]
    return (f"{data['iterations']} iterations: experiment {data['experiment_median']:.1f} s, stack "
            f"{data['stack_median']:.1f} s, with the Rerun view x{viewed:.2f}")


REPORT = Report(table=table, headline=headline)
MARKED = ("iterations", "repeats", "latency_iterations", "baseline", "trials")


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--iterations", type=at_least(1), default=50)
    parser.add_argument("--repeats", type=at_least(1), default=3)
    parser.add_argument("--latency-iterations", type=at_least(1), default=20)
    parser.add_argument("--baseline", metavar="DIR", help="a checkout of another commit, measured side by side")
    parser.add_argument("--trials", type=at_least(1), default=3,
                        help="trials of the experiment run timed with --baseline")
    options, variant = parse_into_variant(parser, "ros_stack", MARKED, REPORT)
    os.environ.setdefault("ROS_DOMAIN_ID", "87")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    sides = {"this tree": None, **({"baseline": baseline_environment(options.baseline)} if options.baseline else {})}
    rclpy.init()
    runs = measure(options, sides)
    latency = latency_run(options.latency_iterations)
    rclpy.shutdown()
    figures = {"iterations": options.iterations, "repeats": options.repeats, "trials": options.trials,
               "latency_iterations": options.latency_iterations, "latency": latency,
               **side_figures(runs["this tree"], options.repeats)}
    if options.baseline:
        baseline = side_figures(runs["baseline"], options.repeats)
        figures["baseline"] = {"folder": options.baseline, **baseline}
        figures["over_baseline"] = {key: round(figures[key] / baseline[key], 3) for key in baseline
                                    if key.endswith("_median")}
    save_and_report(variant, figures, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
