"""Across hosts: network namespaces joined by veth links (test/hosts.py), DDS discovery over them."""

import subprocess
import sys
import time

from collision_learner.checkpoint import read_checkpoint
from hosts import hosts, in_host, kill_everything_in
from ros_processes import NodeProcess, assert_nothing_lost, ros_environment

# Counts the publishers of the stack's range topic its host can discover, for a bounded time.
PROBE = """
import sys, time
import rclpy
rclpy.init()
node = rclpy.create_node("probe")
deadline, count = time.monotonic() + float(sys.argv[1]), 0
while time.monotonic() < deadline and count == 0:
    rclpy.spin_once(node, timeout_sec=0.1)
    count = node.count_publishers("/range")
print(count)
"""


def publishers_seen_from(host: str, environment: dict, seconds: float) -> int:
    probe = subprocess.run([*in_host(host), sys.executable, "-c", PROBE, str(seconds)], env=environment,
                           capture_output=True, text=True, timeout=seconds + 30)
    assert probe.returncode == 0, probe.stderr
    return int(probe.stdout.split()[-1])


def test_the_stack_keeps_its_traffic_on_its_machine_unless_opened_up(tmp_path):
    """A host beside the stack's, on the same link and domain, discovers none of its nodes by default; with
    ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET given to the stack, it does."""
    environment = ros_environment(tmp_path / "log")
    open_environment = dict(environment, ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    default_environment = {k: v for k, v in environment.items() if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"}
    with hosts(2) as (stack_host, other_host):
        for run, (stack_environment, expected) in enumerate(((default_environment, False),
                                                             (open_environment, True))):
            stack = NodeProcess("stack", stack_environment, prefix=in_host(stack_host),
                                options=["--no-rerun", "--fresh", "--iterations", "1000",
                                         "--checkpoint-dir", str(tmp_path / f"checkpoints{run}")])
            try:
                stack.wait_for_output("iteration   1", timeout=60)     # learning: every node is up
                seen = publishers_seen_from(other_host, open_environment, 10 if not expected else 20)
            finally:
                stack.stop()
            assert (seen > 0) == expected, (f"{seen} publishers of /range seen from the other host with the stack's "
                                            f"discovery range {stack_environment.get('ROS_AUTOMATIC_DISCOVERY_RANGE')}")


def checkpoint_when(folder, condition, timeout: float = 90.0) -> dict:
    """The learner's checkpoint once ``condition(checkpoint)`` holds (it is replaced whole, never half-written)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        saved = read_checkpoint(folder)      # None before the first phase
        if saved is not None and condition(saved):
            return saved
        time.sleep(0.2)
    raise AssertionError(f"the checkpoint in {folder} did not come to the state waited for in {timeout} s")


def test_a_learner_on_one_host_learns_from_a_uav_on_another_and_a_host_killed_loses_nothing(tmp_path):
    """The learner on a ground station, the simulator and the controller on the vehicle's computer, on SUBNET
    discovery across the link. Each host in turn loses every process at once (kill -9) and is started again."""
    environment = dict(ros_environment(tmp_path / "log"), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    folder = tmp_path / "checkpoint"

    def collisions(at_least):
        return lambda saved: saved["run"]["collisions"] >= at_least

    with hosts(2) as (ground, vehicle):
        def start_learner():
            return NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder}", "-p", "iterations:=4",
                               prefix=in_host(ground))

        def start_vehicle():
            return [NodeProcess(name, environment, prefix=in_host(vehicle)) for name in ("grid_sim", "random_walk")]

        processes = [start_learner(), *start_vehicle()]
        try:
            before = checkpoint_when(folder, collisions(3))
            kill_everything_in(vehicle)
            for process in processes[1:]:
                process.wait()
            processes[1:] = start_vehicle()
            after = checkpoint_when(folder, collisions(before["run"]["collisions"] + 3))
            assert_nothing_lost(before, after)

            kill_everything_in(ground)
            processes[0].wait()
            processes[0] = start_learner()
            processes[0].wait_for_output("resumed from", timeout=30)
            final = checkpoint_when(folder, collisions(12))
            assert_nothing_lost(after, final)
        finally:
            for process in processes:
                process.stop()
