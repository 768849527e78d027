"""Benchmark of the ROS stack (issue: ROS 2 stack), side by side with the in-process loop.

- wall time of a 50-iteration learning run (seed 0): in-process ``SelfLearner`` vs ``stack`` in lockstep;
- reading-to-veto latency over loopback DDS, p50 and p99, timed by this process (it hears both topics);
- lockstep steps per second while walking (steps / (wall time - training time)).

Run: scripts/ros-env .venv/bin/python bench/ros_stack.py [--iterations 50]; writes bench/out/ros_stack.json.
"""

import argparse
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import torch
from sensor_msgs.msg import Range
from uav_collision_msgs.msg import LearnerStatus, SafetyVeto

from collision_learner.experiment import write_json
from collision_learner.self_learning import SelfLearner
from uav_grid_sim.commands import stamp_step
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


def stack_figures(iterations: int) -> dict:
    os.environ.setdefault("ROS_DOMAIN_ID", "87")
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init()
    node = rclpy.create_node("bench_probe")
    reading_times, veto_times, training = {}, {}, {}
    node.create_subscription(Range, "range", lambda m: reading_times.setdefault(
        stamp_step(m.header.stamp.sec, m.header.stamp.nanosec), time.perf_counter()), 10)
    node.create_subscription(SafetyVeto, "veto", lambda m: veto_times.setdefault(m.step, time.perf_counter()), 10)
    node.create_subscription(LearnerStatus, "learner/status", lambda s: training.__setitem__(
        s.collisions, s.last_training_seconds), 10)
    with tempfile.TemporaryDirectory() as checkpoint:
        started = time.perf_counter()
        stack = subprocess.Popen(["stack", "--iterations", str(iterations), "--checkpoint-dir", checkpoint],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while stack.poll() is None:
            rclpy.spin_once(node, timeout_sec=0.01)
        wall = time.perf_counter() - started
    node.destroy_node()
    rclpy.shutdown()
    latencies = np.array([veto_times[s] - reading_times[s] for s in veto_times if s in reading_times]) * 1e3
    training_seconds = sum(v for v in training.values() if np.isfinite(v))
    return {"stack_seconds": wall, "steps": len(reading_times), "training_seconds": training_seconds,
            "latency_ms_p50": float(np.percentile(latencies, 50)), "latency_ms_p99": float(np.percentile(latencies, 99)),
            "steps_per_second_walking": len(reading_times) / max(wall - training_seconds, 1e-9)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--iterations", type=int, default=50)
    options = parser.parse_args()
    figures = {"iterations": options.iterations, "in_process_seconds": in_process_seconds(options.iterations)}
    figures.update(stack_figures(options.iterations))
    folder = Path(__file__).parent / "out"
    folder.mkdir(exist_ok=True)
    write_json(figures, folder / "ros_stack.json")
    print(f"{options.iterations} iterations, seed 0: in-process {figures['in_process_seconds']:.1f} s, "
          f"ROS stack {figures['stack_seconds']:.1f} s (x{figures['stack_seconds'] / figures['in_process_seconds']:.2f}, "
          f"of which {figures['training_seconds']:.1f} s training)")
    print(f"reading-to-veto latency: p50 {figures['latency_ms_p50']:.2f} ms, p99 {figures['latency_ms_p99']:.2f} ms "
          f"over {figures['steps']} readings")
    print(f"lockstep steps per second while walking: {figures['steps_per_second_walking']:.0f}")


if __name__ == "__main__":
    main()
