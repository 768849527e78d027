"""Across hosts: network namespaces joined by veth links (test/hosts.py), DDS discovery over them."""

import subprocess
import sys
import time

import pytest

from collision_learner.core.checkpoint import read_checkpoint
from collision_learner.ros.fleet_layout import namespace_arguments, ros_arguments, uav_node
from collision_learner.ros.supervision import package_params_file
from hosts import hosts, in_host, kill_everything_in
from ros_processes import NodeProcess, assert_nothing_lost, ros_environment

pytestmark = pytest.mark.ros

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


def test_a_learner_on_one_host_serves_a_fleet_on_two_others_and_a_host_killed_loses_nothing(tmp_path):
    """The learner on a ground station, each UAV's simulator and controller on its own vehicle's computer, on
    SUBNET discovery across the links. A vehicle loses every process at once (kill -9): the other UAV learns on
    alone, and the vehicle, started again, joins the fleet again; then the ground station does the same."""
    environment = dict(ros_environment(tmp_path / "log"), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET")
    folder, uavs = tmp_path / "checkpoint", 2

    def runs_beyond(saved: dict, more: tuple):
        return lambda now: all(now["run"]["runs"][uav] >= saved["run"]["runs"][uav] + more[uav] for uav in range(uavs))

    with hosts(1 + uavs) as (ground, *vehicles):
        def start_learner():
            return NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder}", "-p", f"uavs:={uavs}",
                               "-p", "uav_timeout:=2.0", prefix=in_host(ground))

        def start_vehicle(index: int) -> list:
            started, params_file = [], package_params_file()
            for name in ("grid_sim", "random_walk"):
                namespace, parameters, remappings = uav_node(name, "", index, uavs, params_file)
                started.append(NodeProcess(name, environment, "--params-file", params_file,
                                           *namespace_arguments(namespace),
                                           *ros_arguments(parameters, remappings), prefix=in_host(vehicles[index])))
            return started

        learner, fleet = start_learner(), [start_vehicle(index) for index in range(uavs)]
        try:
            start = checkpoint_when(folder, lambda saved: min(saved["run"]["runs"]) >= 1)
            kill_everything_in(vehicles[1])
            for process in fleet[1]:
                process.wait()
            alone = checkpoint_when(folder, runs_beyond(start, (2, 0)))        # uav0 goes on without uav1
            assert_nothing_lost(start, alone)
            fleet[1] = start_vehicle(1)
            rejoined = checkpoint_when(folder, runs_beyond(alone, (0, 1)))     # uav1 learns again
            assert_nothing_lost(alone, rejoined)

            kill_everything_in(ground)
            learner.wait()
            learner = start_learner()
            learner.wait_for_output("resumed from", timeout=30)
            final = checkpoint_when(folder, runs_beyond(rejoined, (1, 1)))
            assert_nothing_lost(rejoined, final)
        finally:
            for process in [learner, *(process for started in fleet for process in started)]:
                process.stop()
