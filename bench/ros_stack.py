"""Benchmark of the ROS stack (issue: ROS 2 stack), side by side with the in-process loop.

- wall time of a 50-iteration learning run (seed 0): in-process ``SelfLearner`` vs the ``stack`` command in
  lockstep (without the Rerun view, ``--no-rerun``, and with it recording to an .rrd file), alternated --repeats
  times because this 2-core machine is noisy; medians and their ratio. The stack is timed from its launch to its
  exit (node start-up and shut-down included); its probe hears only
  ``collision`` and ``learner/status``, a few hundred messages, so it does not slow the walk;
- lockstep steps per second while walking, from that run: the steps between the first and the last
  collision heard, over the time between them less the training phases (training -> gathering status);
- reading-to-veto latency, p50 and p99, in a separate run of --latency-iterations: its probe hears every
  ``range`` and ``veto``, which adds a subscriber to both.

Run: scripts/ros-env .venv/bin/python bench/ros_stack.py [--iterations 50]; writes bench/out/ros_stack.json.
"""

import argparse
import os
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import torch
from sensor_msgs.msg import Range
from uav_collision_msgs.msg import CollisionEvent, LearnerStatus, SafetyVeto

from collision_learner.experiment import write_json
from collision_learner.self_learning import SelfLearner
from uav_grid_sim.ros.wire import message_step
from uav_grid_sim.grid import generate_map
from uav_grid_sim.motion import SPEEDS
from uav_grid_sim.world import World


def in_process_seconds(iterations: int) -> float:
    torch.set_num_threads(1)
    started = time.perf_counter()
    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    for _ in range(iterations * len(SPEEDS)):
        learner.learn_next_collision()
    return time.perf_counter() - started


def run_stack(node, iterations: int, rerun: bool) -> float:
    """Runs the stack command to its exit while ``node`` spins; returns the wall time."""
    with tempfile.TemporaryDirectory() as folder:
        view = ["--rerun-save", str(Path(folder) / "run.rrd")] if rerun else ["--no-rerun"]
        started = time.perf_counter()
        stack = subprocess.Popen(["stack", "--iterations", str(iterations), "--checkpoint-dir", folder, *view],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while stack.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.01)
        if stack.returncode:
            raise SystemExit(f"stack exited with code {stack.returncode}")
        return time.perf_counter() - started


def timed_stack_run(iterations: int, rerun: bool) -> dict:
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
    wall = run_stack(node, iterations, rerun)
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--latency-iterations", type=int, default=20)
    options = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "87")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    in_process, stacks, viewed = [], [], []
    for _ in range(options.repeats):
        in_process.append(in_process_seconds(options.iterations))
        stacks.append(timed_stack_run(options.iterations, rerun=False))
        viewed.append(timed_stack_run(options.iterations, rerun=True))
    latency = latency_run(options.latency_iterations)
    rclpy.shutdown()
    figures = {"iterations": options.iterations, "in_process_seconds": in_process,
               "stack_runs": stacks, "stack_with_rerun_runs": viewed, "latency": latency,
               "stack_with_rerun_median": statistics.median(s["seconds"] for s in viewed),
               "steps_per_second_with_rerun_median": statistics.median(s["steps_per_second_walking"] for s in viewed),
               "in_process_median": statistics.median(in_process),
               "stack_median": statistics.median(s["seconds"] for s in stacks),
               "steps_per_second_median": statistics.median(s["steps_per_second_walking"] for s in stacks)}
    folder = Path(__file__).parent / "out"
    folder.mkdir(exist_ok=True)
    write_json(figures, folder / "ros_stack.json")
    ratio = figures["stack_median"] / figures["in_process_median"]
    print(f"{options.iterations} iterations, seed 0, median of {options.repeats}: in-process "
          f"{figures['in_process_median']:.1f} s, ROS stack {figures['stack_median']:.1f} s (x{ratio:.2f})")
    for index, (alone, stack) in enumerate(zip(in_process, stacks), start=1):
        print(f"  run {index}: in-process {alone:.1f} s | stack {stack['seconds']:.1f} s, {stack['steps']} steps, "
              f"{stack['training_seconds']:.1f} s training, {stack['steps_per_second_walking']:.0f} steps/s walking")
    print(f"lockstep steps per second while walking: {figures['steps_per_second_median']:.0f} (median)")
    print(f"with rerun_viz recording to .rrd: {figures['stack_with_rerun_median']:.1f} s "
          f"(x{figures['stack_with_rerun_median'] / figures['stack_median']:.2f} of the stack without it), "
          f"{figures['steps_per_second_with_rerun_median']:.0f} steps/s walking "
          f"(x{figures['steps_per_second_with_rerun_median'] / figures['steps_per_second_median']:.2f}); per run "
          + ", ".join(f"{s['seconds']:.1f} s" for s in viewed))
    print(f"reading-to-veto latency over {latency['readings']} readings ({options.latency_iterations} iterations): "
          f"p50 {latency['latency_ms_p50']:.2f} ms, p99 {latency['latency_ms_p99']:.2f} ms, "
          f"max {latency['latency_ms_max']:.2f} ms")


if __name__ == "__main__":
    main()
