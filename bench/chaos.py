"""Chaos benchmark (issue 13): the stack's three nodes (grid_sim, learner, random_walk) run for --minutes while
a random one of them is killed with SIGKILL every 20-40 s and restarted, and, halfway, the learner's
checkpoint disk (a small tmpfs; needs root) is filled so its next checkpoint cannot be written.

Checked on every checkpoint the learner writes: no stored event is lost or weakened against the one before
(restarts included), the collisions learnt never go back, and every stored label is the ground truth. A
watchdog fails the run if no step and no training happens for 60 s. At the end, the learner's accuracy on
the all-events test set is compared with a run without faults (in-process, same seeds) after as many
collisions.

Run: scripts/ros-env .venv/bin/python bench/chaos.py [--minutes 10]; writes results/chaos/<variant>/.
"""

import os
import random
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from harness import Report, bench_parser, parse_into_variant, save_and_report
from nav_msgs.msg import Odometry
from tqdm import tqdm
from uav_collision_msgs.msg import LearnerStatus

from collision_learner.core.checkpoint import FILE_NAME, events_lost, read_checkpoint
from collision_learner.core.events import true_labels
from collision_learner.core.self_learning import SelfLearner
from collision_learner.ros.supervision import package_params_file, start_node, stop_nodes
from uav_collision_common.endpoints import sensor_qos
from uav_grid_sim.grid import generate_map
from uav_grid_sim.world import World

NODES = ("grid_sim", "learner", "random_walk")
WATCHDOG_SECONDS = 60
DISK_BYTES = 8 * 2**20


class Nodes:
    """The three nodes as processes, each logging (across its restarts) into one file of ``folder``."""

    def __init__(self, folder: Path, checkpoint_dir: Path):
        self.folder, self.checkpoint_dir = folder, checkpoint_dir
        self.params = package_params_file()
        self.processes = {}
        self.kills = {name: 0 for name in NODES}
        self.restarts = {name: 0 for name in NODES}
        for name in NODES:
            self.start(name)

    def start(self, name: str) -> None:
        extra = ["-p", f"checkpoint_dir:={self.checkpoint_dir}"] if name == "learner" else []
        with (self.folder / f"{name}.log").open("a") as log:
            self.processes[name] = start_node(name, self.params, "", *extra, log=log)

    def kill(self, name: str) -> None:
        self.processes[name].kill()
        self.processes[name].wait()
        self.kills[name] += 1

    def restart(self, name: str) -> None:
        self.start(name)
        self.restarts[name] += 1

    def exited(self) -> dict:
        return {name: process.returncode for name, process in self.processes.items() if process.poll() is not None}

    def log(self, name: str) -> str:
        return (self.folder / f"{name}.log").read_text(errors="replace")

    def stop(self) -> None:
        stop_nodes([list(self.processes.values())])


class CheckpointAudit:
    """Reads every checkpoint the learner writes and compares it with the one before."""

    def __init__(self, folder: Path):
        self.folder, self.seen_mtime, self.previous = folder, None, None
        self.checkpoints = self.events_lost = self.collisions_back = 0
        self.wrong = {}           # event -> (stored label, true label), over every checkpoint

    def poll(self) -> None:
        path = self.folder / FILE_NAME
        try:
            mtime = path.stat().st_mtime_ns
        except FileNotFoundError:
            return
        if mtime == self.seen_mtime:
            return
        self.seen_mtime = mtime
        state = read_checkpoint(self.folder)
        state["events"], state["labels"] = state["events"].numpy(), state["labels"].numpy()
        self.checkpoints += 1
        truth = true_labels(state["events"])
        for index in np.flatnonzero(state["labels"] != truth):
            self.wrong[tuple(state["events"][index].tolist())] = (int(state["labels"][index]), int(truth[index]))
        if self.previous is not None:
            self.events_lost += len(events_lost(self.previous, state))
            self.collisions_back += state["run"]["collisions"] < self.previous["run"]["collisions"]
        self.previous = state


def fill(folder: Path) -> Path:
    """Fills the file system of ``folder`` with one file, which is returned."""
    filler = folder.parent / "filler"
    with filler.open("wb") as file:
        try:
            while True:
                file.write(b"\0" * 2**16)
                file.flush()
        except OSError:
            pass
    return filler


def mount_small_disk(folder: Path) -> bool:
    folder.mkdir(parents=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={DISK_BYTES}", "tmpfs", str(folder)],
                          capture_output=True).returncode == 0


def chaos(minutes: float, seed: int, folder: Path) -> dict:
    picker = random.Random(seed)
    disk = folder / "disk"
    small_disk = mount_small_disk(disk)
    if not small_disk:
        print("chaos: cannot mount a tmpfs here (not root?): the disk-full fault is left out")
    checkpoint_dir = disk / "checkpoint"
    rclpy.init()
    node = rclpy.create_node("chaos_probe")
    seen = {"steps": 0, "status": None}
    node.create_subscription(Odometry, "odom", lambda odom: seen.__setitem__("steps", seen["steps"] + 1),
                             sensor_qos(10))
    node.create_subscription(LearnerStatus, "learner/status", lambda status: seen.__setitem__("status", status), 10)
    nodes, audit = Nodes(folder, checkpoint_dir), CheckpointAudit(checkpoint_dir)
    started = time.monotonic()
    end, next_kill = started + 60 * minutes, started + picker.uniform(20, 40)
    fill_at = started + 30 * minutes if small_disk else None
    filler, disk_full_exits, unexpected_exits, hang = None, 0, [], False
    last_progress, last_steps, longest_stall = started, 0, 0.0
    try:
        with tqdm(total=round(60 * minutes), unit="s", desc="chaos") as progress:
            while (now := time.monotonic()) < end:
                rclpy.spin_once(node, timeout_sec=0.1)
                progress.update(min(round(now - started), progress.total) - progress.n)
                audit.poll()
                status = seen["status"]
                if seen["steps"] != last_steps or (status is not None and status.phase == status.PHASE_TRAINING):
                    last_progress, last_steps = now, seen["steps"]
                longest_stall = max(longest_stall, now - last_progress)
                if now - last_progress > WATCHDOG_SECONDS:
                    hang = True
                    break
                for name, code in nodes.exited().items():
                    if name == "learner" and code == 1 and filler is not None and "cannot write the checkpoint" in \
                            nodes.log("learner"):
                        disk_full_exits += 1
                        filler.unlink()
                        filler = None
                    else:
                        unexpected_exits.append((name, code))
                    nodes.restart(name)
                if fill_at is not None and now >= fill_at:
                    filler, fill_at = fill(checkpoint_dir), None
                if now >= next_kill:
                    name = picker.choice(NODES)
                    nodes.kill(name)
                    time.sleep(picker.uniform(0.2, 2.0))
                    nodes.restart(name)
                    next_kill = time.monotonic() + picker.uniform(20, 40)
    finally:
        nodes.stop()
        node.destroy_node()
        rclpy.shutdown()
        audit.poll()
        if small_disk:
            subprocess.run(["umount", str(disk)], check=False)
    logs = "\n".join(nodes.log(name) for name in NODES)
    final = audit.previous
    result = {
        "minutes": minutes, "seed": seed, "kills": nodes.kills, "restarts": nodes.restarts,
        "disk_filled": small_disk, "disk_full_exits": disk_full_exits, "unexpected_exits": unexpected_exits,
        "hang": hang, "longest_stall_seconds": round(longest_stall, 1), "steps_seen": seen["steps"],
        "checkpoints_audited": audit.checkpoints, "events_lost": audit.events_lost,
        "wrong_labels": len(audit.wrong),
        "wrong_events": [[*event, *labels] for event, labels in audit.wrong.items()],
        "collisions_went_back": audit.collisions_back,
        "tracebacks": logs.count("Traceback"),
        "collisions": final["run"]["collisions"] if final else 0,
        "events": len(final["events"]) if final else 0,
        "misclassified": seen["status"].misclassified if seen["status"] else None}
    return result


def fault_free_misclassified(collisions: int, seed: int) -> int:
    """The same learner on the same map, in one process with no fault, after ``collisions`` collisions."""
    learner = SelfLearner(World(generate_map(seed=seed)), seed=seed)
    with tqdm(total=collisions, unit="collision", desc="fault-free run") as progress:
        while learner.collisions < collisions:
            learner.learn_next_collision()
            progress.update(learner.collisions - progress.n)
    return learner.metrics.misclassified


def table(result: dict) -> str:
    lines = [f"{result['minutes']} min: kills {result['kills']}, restarts {result['restarts']}, "
             f"disk-full exits {result['disk_full_exits']}, unexpected exits {result['unexpected_exits']}",
             f"hang: {result['hang']} (longest stall {result['longest_stall_seconds']} s), "
             f"{result['checkpoints_audited']} checkpoints audited: events lost {result['events_lost']}, "
             f"wrong labels {result['wrong_labels']} {result['wrong_events']}, "
             f"collisions went back {result['collisions_went_back']}, tracebacks {result['tracebacks']}",
             f"{result['collisions']} collisions, {result['events']} events stored; misclassified on the test set: "
             f"{result['misclassified']} (fault-free run after as many collisions: "
             f"{result['fault_free_misclassified']})"]
    return "\n\n".join(lines) + "\n"


def headline(result: dict) -> str:
    return (f"{result['kills']} kills in {result['minutes']} min: {result['events_lost']} events lost, "
            f"{result['wrong_labels']} wrong labels, hang {result['hang']}")


REPORT = Report(table=table, headline=headline)


def main() -> None:
    parser = bench_parser(__doc__)
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=0, help="of the kill schedule")
    parser.add_argument("--domain-id", type=int, default=150,
                        help="ROS_DOMAIN_ID of the run: the tests pick theirs in 1-100")
    arguments, variant = parse_into_variant(parser, "chaos", ("minutes", "seed"), REPORT)
    os.environ["ROS_DOMAIN_ID"] = str(arguments.domain_id)
    with tempfile.TemporaryDirectory() as folder:
        result = chaos(arguments.minutes, arguments.seed, Path(folder))
    result["minutes"] = arguments.minutes
    result["fault_free_misclassified"] = fault_free_misclassified(result["collisions"], 0) if result["collisions"] \
        else None
    save_and_report(variant, result, REPORT)
    print(variant.table.read_text())


if __name__ == "__main__":
    main()
