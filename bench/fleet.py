"""Benchmark of a fleet (issue: a fleet that learns together, across hosts, over DDS).

- learning: for fleets of --sizes UAVs over --seeds seeds (seed s: map s, the learner's seed s, UAV i's walk
  s + i), the collisions until the model makes no error on the all-events test set (misclassified 0 after a
  phase), in all and per UAV, with the moves and the wall time in process. In process because the stack's fleet
  learns exactly what ``SelfLearner``'s rounds learn (test/test_fleet.py checks it event for event), and is
  far faster to repeat;
- the stack: for each size, ``stack --uavs N`` on seed 0 until the same point: its wall time from launch, and
  the fleet's aggregate lockstep steps per second (the in-process run's moves to that point, over the stack's
  time from its first to its last collision less its training phases);
- latency: reading-to-veto p50 and p99 of UAV 0 for fleets of --latency-sizes, over loopback and across two
  network namespaces joined by a veth link (the learner on one, every UAV's grid_sim and random_walk and the
  probe on the other; needs root and ip). Each for --latency-seconds of walking.

Run: scripts/ros-env .venv/bin/python bench/fleet.py [--sizes 1 2 4 8] [--seeds 5] [--jobs 2] [--report-only]
Writes results/fleet/<variant>/.
"""

import argparse
import json
import multiprocessing
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from harness import (Report, add_jobs_option, add_seed_option, at_least, bench_parser, parse_into_variant,
                     save_and_report)
from tqdm import tqdm

from collision_learner.core.self_learning import SelfLearner
from uav_grid_sim.grid import generate_map
from uav_grid_sim.world import World

ROOT = Path(__file__).resolve().parent.parent
MAX_COLLISIONS = 600
DOMAIN = "160"


def learning_run(task: tuple) -> dict:
    """One fleet learning in process until no test event is misclassified, or MAX_COLLISIONS."""
    import torch
    torch.set_num_threads(1)
    uavs, seed = task
    started = time.perf_counter()
    learner = SelfLearner([World(generate_map(seed=seed)) for _ in range(uavs)], seed=seed)
    phases, misclassified = 0, None
    while learner.collisions < MAX_COLLISIONS and misclassified != 0:
        records = learner.learn_next_round()
        if not records:
            break
        phases += 1
        misclassified = records[-1].metrics["misclassified"]
    return {"uavs": uavs, "seed": seed, "reached": misclassified == 0, "collisions": learner.collisions,
            "per_uav": list(learner.runs), "phases": phases, "moves": learner.moves,
            "seconds": time.perf_counter() - started}


def stack_run(uavs: int, collisions: int) -> dict:
    """``stack --uavs N`` on seed 0 until ``collisions`` are learnt (where the in-process fleet of seed 0 made no
    error any more); its statuses give the time walking."""
    import rclpy
    from uav_collision_msgs.msg import CollisionEvent, LearnerStatus

    from uav_collision_common.endpoints import latched_qos
    from uav_collision_common.interface import uav_prefix
    node = rclpy.create_node("bench_fleet_probe")
    heard, training, learnt = [], {}, {}

    def on_status(status) -> None:
        if status.phase == LearnerStatus.PHASE_GATHERING and status.collisions and status.collisions not in learnt:
            learnt[status.collisions] = (time.perf_counter(), status.misclassified)
            training[status.collisions] = status.last_training_seconds

    node.create_subscription(LearnerStatus, "learner/status", on_status, latched_qos(10))
    for index in range(uavs):
        node.create_subscription(CollisionEvent, f"{uav_prefix(index, uavs)}collision",
                                 lambda event: heard.append(time.perf_counter()), 50)
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        stack = subprocess.Popen(["stack", "--uavs", str(uavs), "--iterations", str(-(-collisions // 3)),
                                  "--no-rerun", "--checkpoint-dir", folder], stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
        while stack.poll() is None and max(learnt, default=0) < collisions:
            rclpy.spin_once(node, timeout_sec=0.01)
        ended = time.perf_counter()
        stack.send_signal(signal.SIGINT)
        stack.wait(timeout=60)
    node.destroy_node()
    done_at, misclassified = learnt[max(learnt)]
    walking = heard[-1] - heard[0] - sum(seconds for count, seconds in training.items() if count > 1)
    return {"uavs": uavs, "collisions": max(learnt), "misclassified": misclassified, "seconds": done_at - started,
            "wall_seconds": ended - started, "walking_seconds": walking,
            "training_seconds": sum(training.values())}


def probe_main(seconds: float, prefix: str) -> None:
    """Run in the UAVs' host: UAV 0's reading-to-veto latencies for ``seconds`` after its first veto, as JSON."""
    import rclpy
    from sensor_msgs.msg import Range
    from uav_collision_msgs.msg import SafetyVeto

    from uav_grid_sim.wire import message_step
    rclpy.init()
    node = rclpy.create_node("bench_latency_probe")
    readings, vetoes = {}, {}
    node.create_subscription(Range, f"{prefix}range", lambda m: readings.setdefault(message_step(m),
                                                                                     time.perf_counter()), 100)
    node.create_subscription(SafetyVeto, f"{prefix}veto", lambda m: vetoes.setdefault(m.step, time.perf_counter()),
                             100)
    deadline = time.monotonic() + 120
    while not vetoes and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    latencies = [1e3 * (vetoes[step] - readings[step]) for step in vetoes if step in readings]
    print(json.dumps(latencies))


def latency_run(uavs: int, seconds: float, learner_host: list, uav_host: list, environment: dict) -> dict:
    """The learner started with prefix ``learner_host``, every UAV's nodes and the probe with ``uav_host``."""
    from ament_index_python.packages import get_package_prefix

    from collision_learner.ros.fleet_layout import namespace_arguments, ros_arguments, uav_node
    from collision_learner.ros.supervision import PACKAGE, package_params_file, stop_nodes
    from uav_collision_common.interface import uav_prefix
    executables, params_file = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE, package_params_file()
    with tempfile.TemporaryDirectory() as folder:
        def start(host, name, *arguments):
            return subprocess.Popen([*host, str(executables / name), "--ros-args", "--params-file", params_file,
                                     *arguments], env=environment, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
        clock = f"{uav_prefix(0, uavs)}clock"
        processes = [start(learner_host, "learner", "-p", f"checkpoint_dir:={folder}", "-p", f"uavs:={uavs}",
                           *namespace_arguments("", clock))]
        for index in range(uavs):
            for name in ("grid_sim", "random_walk"):
                namespace, parameters, remappings = uav_node(name, "", index, uavs, params_file)
                processes.append(start(uav_host, name, *namespace_arguments(namespace),
                                       *ros_arguments(parameters, remappings)))
        try:
            probe = subprocess.run([*uav_host, sys.executable, __file__, "--probe", str(seconds),
                                    "--probe-prefix", uav_prefix(0, uavs)], env=environment,
                                   capture_output=True, text=True, timeout=seconds + 180)
        finally:
            stop_nodes([processes])
    if probe.returncode:
        raise SystemExit(f"the latency probe failed: {probe.stderr.strip().splitlines()[-1:]}")
    latencies = np.array(json.loads(probe.stdout.strip().splitlines()[-1]))
    return {"uavs": uavs, "readings": len(latencies), "p50_ms": float(np.percentile(latencies, 50)),
            "p99_ms": float(np.percentile(latencies, 99))}


def latency_runs(sizes: list, seconds: float) -> list:
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    results = []
    for uavs in sizes:
        results.append({"link": "loopback", **latency_run(uavs, seconds, [], [], environment)})
    if os.geteuid() != 0 or shutil.which("ip") is None:
        print("latency across network namespaces left out: it needs root and the ip command", file=sys.stderr)
        return results
    sys.path.insert(0, str(ROOT / "test"))
    from hosts import hosts, in_host
    with hosts(2) as (ground, vehicle):
        for uavs in sizes:
            results.append({"link": "veth, across namespaces",
                            **latency_run(uavs, seconds, in_host(ground), in_host(vehicle), environment)})
    return results


def median_of(runs: list, key) -> float:
    return statistics.median(key(run) for run in runs)


def table(figures: dict) -> str:
    sizes = figures["sizes"]
    learning = {uavs: [run for run in figures["learning"] if run["uavs"] == uavs] for uavs in sizes}
    stacks = {run["uavs"]: run for run in figures["stack"]}
    lines = [
        f"Collisions until no event of the all-events test set is misclassified, {figures['seeds']} seeds (seed s: "
        f"map s, the learner's seed s, UAV i's walk s + i), all UAVs on the same map; medians, with the range:", "",
        "| UAVs | reached | collisions, all UAVs | collisions per UAV | training phases | moves, all UAVs | "
        "s in process | stack on seed 0: s to that point | stack: steps/s, all UAVs |",
        "|---|---|---|---|---|---|---|---|---|"]
    for uavs in sizes:
        runs = learning[uavs]
        reached = [run for run in runs if run["reached"]]
        stack = stacks.get(uavs)
        totals = [run["collisions"] for run in reached]
        per_uav = [run["collisions"] / uavs for run in reached]
        stack_cells = (f"{stack['seconds']:.0f} | {stack['steps_per_second']:.0f}" if stack else "- | -")
        lines.append(
            f"| {uavs} | {len(reached)} of {len(runs)} | {statistics.median(totals):.0f} ({min(totals)}-"
            f"{max(totals)}) | {statistics.median(per_uav):.1f} ({min(per_uav):.1f}-{max(per_uav):.1f}) | "
            f"{median_of(reached, lambda run: run['phases']):.0f} | "
            f"{median_of(reached, lambda run: run['moves']):,.0f} | "
            f"{median_of(reached, lambda run: run['seconds']):.1f} | {stack_cells} |")
    if figures.get("latency"):
        lines += ["", "Reading-to-veto latency of UAV 0 (at a probe beside it):", "",
                  "| link | UAVs | readings | p50, ms | p99, ms |", "|---|---|---|---|---|"]
        lines += [f"| {run['link']} | {run['uavs']} | {run['readings']:,} | {run['p50_ms']:.2f} | {run['p99_ms']:.2f} |"
                  for run in figures["latency"]]
    return "\n".join(lines) + "\n"


def plot(figures: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sizes = figures["sizes"]
    figure, (per_uav, total) = plt.subplots(1, 2, figsize=(10, 4))
    for axes, value, title in ((per_uav, lambda run: run["collisions"] / run["uavs"], "collisions per UAV"),
                               (total, lambda run: run["collisions"], "collisions, all UAVs")):
        medians = []
        for position, uavs in enumerate(sizes):
            values = [value(run) for run in figures["learning"] if run["uavs"] == uavs and run["reached"]]
            jitter = np.linspace(-0.12, 0.12, len(values)) if len(values) > 1 else [0.0]
            axes.scatter(position + np.asarray(jitter), values, s=14, alpha=0.6, color="tab:blue")
            medians.append(statistics.median(values))
        axes.plot(range(len(sizes)), medians, color="tab:red", marker="o", label="median")
        if axes is per_uav:        # the moonshot: each UAV pays 1/N of what one UAV alone pays
            axes.plot(range(len(sizes)), [medians[0] * sizes[0] / uavs for uavs in sizes], color="grey",
                      linestyle="--", label="1/N of one UAV's median")
        axes.set_xticks(range(len(sizes)), [str(uavs) for uavs in sizes])
        axes.set_xlabel("UAVs in the fleet")
        axes.set_title(f"{title} until 0 errors on the test set")
        axes.grid(alpha=0.3)
        axes.legend()
    per_uav.set_yscale("log")
    figure.tight_layout()
    figure.savefig(path, dpi=120)


def headline(figures: dict) -> str:
    per_uav = []
    for uavs in figures["sizes"]:
        reached = [run["collisions"] / uavs for run in figures["learning"] if run["uavs"] == uavs and run["reached"]]
        per_uav.append(f"{statistics.median(reached):.1f}" if reached else "-")
    sizes = ", ".join(map(str, figures["sizes"]))
    return f"collisions per UAV until 0 errors, fleets of {sizes}: {', '.join(per_uav)} (medians)"


REPORT = Report(table=table, headline=headline, figure=plot)
MARKED = ("sizes", "seeds", "latency_sizes", "latency_seconds")


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--sizes", type=at_least(1), nargs="+", default=[1, 2, 4, 8], help="UAVs in each fleet")
    add_seed_option(parser, 5)
    add_jobs_option(parser)
    parser.add_argument("--latency-sizes", type=at_least(1), nargs="+", default=[1, 4])
    parser.add_argument("--latency-seconds", type=float, default=20.0)
    parser.add_argument("--probe", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--probe-prefix", default="", help=argparse.SUPPRESS)
    options, variant = parse_into_variant(parser, "fleet", MARKED, REPORT)
    if options.probe is not None:
        probe_main(options.probe, options.probe_prefix)
        return
    for size in options.sizes + options.latency_sizes:
        if not 1 <= size <= 64:
            parser.error(f"argument --sizes/--latency-sizes: a fleet has 1 to 64 UAVs, got {size}")
    os.environ.setdefault("ROS_DOMAIN_ID", DOMAIN)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    tasks = [(uavs, seed) for uavs in options.sizes for seed in range(options.seeds)]
    with multiprocessing.get_context("spawn").Pool(options.jobs) as pool:
        learning = list(tqdm(pool.imap(learning_run, tasks), total=len(tasks), desc="fleets learning in process"))

    import rclpy
    rclpy.init()
    stacks = []
    for uavs in tqdm(options.sizes, desc="stack runs"):
        expected = next(run for run in learning if run["uavs"] == uavs and run["seed"] == 0)
        stack = stack_run(uavs, expected["collisions"])
        stack["steps_per_second"] = expected["moves"] / stack["walking_seconds"]
        stack["same_as_in_process"] = stack["collisions"] == expected["collisions"] and stack["misclassified"] == 0
        stacks.append(stack)
    rclpy.shutdown()
    latency = latency_runs(options.latency_sizes, options.latency_seconds)
    figures = {"sizes": options.sizes, "seeds": options.seeds, "learning": learning, "stack": stacks,
               "latency": latency}
    save_and_report(variant, figures, REPORT)
    print(variant.table.read_text())
    for stack in figures["stack"]:
        if not stack["same_as_in_process"]:
            print(f"note: the stack's fleet of {stack['uavs']} ended at {stack['collisions']} collisions with "
                  f"{stack['misclassified']} misclassified, not where the in-process fleet did", file=sys.stderr)


if __name__ == "__main__":
    main()
