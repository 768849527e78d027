"""A fleet: several UAVs, one learner, in lockstep rounds that make it learn the same thing run after run."""

import os
import signal
import subprocess
import time
from collections import Counter

import numpy as np
import pytest

from collision_learner.core.rounds import Rounds
from collision_learner.core.self_learning import SelfLearner
from uav_grid_sim.grid import generate_map
from uav_grid_sim.world import World


def test_a_round_is_taken_in_uav_order_once_every_uav_has_sent_whatever_order_they_came_in():
    rounds = Rounds(3, timeout=5.0)
    rounds.deliver(2, "c", now=0.0)
    rounds.deliver(0, "a", now=0.1)
    assert rounds.take(now=0.2) == [] and rounds.waiting_for(now=0.2) == [1]
    rounds.deliver(1, "b", now=0.3)
    assert rounds.take(now=0.4) == [(0, "a"), (1, "b"), (2, "c")]
    assert rounds.waiting_for(now=0.5) == [0, 1, 2]          # all three were answered at 0.4


def test_a_silent_uav_is_left_out_after_the_timeout_and_joins_again_when_it_sends():
    rounds = Rounds(2, timeout=5.0)
    rounds.deliver(0, "a", now=0.0)
    assert rounds.take(now=4.9) == []                        # UAV 1 has not started yet: waited for
    assert rounds.take(now=5.1) == [(0, "a")]                # ... for 5 s after the fleet's first delivery
    assert rounds.left_out == {1}
    rounds.deliver(0, "b", now=5.2)
    assert rounds.take(now=5.3) == [(0, "b")]                # still silent: not waited for
    rounds.deliver(1, "x", now=5.4)
    assert rounds.take(now=5.5) == []                        # it sent again: it joins UAV 0's next round
    rounds.deliver(0, "c", now=5.6)
    assert rounds.take(now=5.7) == [(0, "c"), (1, "x")] and rounds.left_out == set()
    assert rounds.waiting_for(now=5.8) == [0, 1]


def fleet(uavs: int, collisions: int, maps: str) -> SelfLearner:
    import torch
    torch.set_num_threads(1)
    learner = SelfLearner([World(generate_map(seed=index if maps == "each" else 0)) for index in range(uavs)],
                          seed=0)
    while learner.collisions < collisions:
        learner.learn_next_round()
    return learner


def test_each_uav_of_an_in_process_fleet_starts_its_speed_cycle_one_place_on_and_all_learn_into_one_memory():
    learner = SelfLearner([World(generate_map(seed=0)) for _ in range(3)], seed=0)
    assert [learner.speed(uav) for uav in range(3)] == [1, 2, 3]
    records = learner.learn_next_round()
    assert records and learner.collisions == len(records) and learner.memory.collision_count == len(records)
    assert learner.iteration == 1


def test_a_fleet_s_checkpoint_is_refused_by_a_learner_of_another_fleet_size(tmp_path):
    from collision_learner.core.checkpoint import CheckpointError
    from collision_learner.core.learner import LearnerCore
    two = fleet(2, 1, "same")
    two.save_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="the checkpoint is of a fleet of 2 UAVs, not 1"):
        LearnerCore().resume(tmp_path)
    assert LearnerCore(uavs=2).resume(tmp_path)


ros = pytest.importorskip("rclpy", reason="the stack needs ROS: run the tests through scripts/ros-env")
from test_hosts import checkpoint_when  # noqa: E402
from test_rerun_view import rows_per_entity  # noqa: E402

from collision_learner.core.checkpoint import read_checkpoint  # noqa: E402
from collision_learner.core.memory import load_memory  # noqa: E402
from collision_learner.ros.recording import read_bag, replay_memory  # noqa: E402
from ros_processes import EXECUTABLES, ros2_cli, ros_environment  # noqa: E402


def run_stack(tmp_path, *options: str) -> subprocess.CompletedProcess:
    run = subprocess.run([str(EXECUTABLES / "stack"), "--checkpoint-dir", str(tmp_path / "checkpoint"), *options],
                         env=ros_environment(tmp_path / "log"), capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    return run


def as_dict(memory) -> dict:
    events, labels = memory.arrays()
    return dict(zip(map(tuple, events.tolist()), labels.tolist()))


@pytest.mark.ros
@pytest.mark.parametrize("uavs, maps", [(2, "each"), (3, "same")])
def test_a_fleet_over_ros_learns_exactly_what_the_in_process_fleet_learns(tmp_path, uavs, maps):
    """Each run of the same seeds learns the same memory, in the same order, and the same model: the one the
    deterministic in-process fleet learns. The viewer shows, and the bag holds, every UAV."""
    recording, bag = tmp_path / "run.rrd", tmp_path / "bag"
    run = run_stack(tmp_path, "--uavs", str(uavs), "--maps", maps, "--iterations", "2", "--rerun-save",
                    str(recording), "--record", str(bag))
    said = run.stdout + run.stderr
    expected = fleet(uavs, 6, maps)
    events, labels = load_memory(tmp_path / "checkpoint" / "memory.npz").arrays()
    expected_events, expected_labels = expected.memory.arrays()
    assert np.array_equal(events, expected_events) and np.array_equal(labels, expected_labels), said

    rows = rows_per_entity(recording)
    for index in range(uavs):
        assert rows[f"world/uav{index}/uav"] > 50 and rows[f"world/uav{index}/obstacles"] == 1, said
    assert sum(rows[f"world/uav{index}/collisions"] for index in range(uavs)) >= 6, said
    assert rows["metrics/accuracy"] >= 1, said
    recorded = Counter(topic for topic, _, _ in read_bag(bag))
    assert all(recorded[f"uav{index}/{topic}"] > 0 for index in range(uavs) for topic in ("range", "odom", "veto"))
    assert as_dict(replay_memory(bag, window_length=3, uavs=uavs)) == as_dict(load_memory(
        tmp_path / "checkpoint" / "memory.npz"))


@pytest.mark.ros
def test_the_launch_file_starts_a_fleet_that_stops_where_its_last_round_left_it(tmp_path):
    """``uavs:=2``: two simulators and two controllers in uav0 and uav1, one learner; at its iterations the fleet
    stops. (The stack's fleets are checked event for event above.)"""
    launch = subprocess.Popen([ros2_cli(), "launch", "uav_collision_learning", "learning.launch.py", "uavs:=2",
                               "iterations:=1"], cwd=tmp_path, env=ros_environment(tmp_path / "log"),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        saved = checkpoint_when(tmp_path / "learner_checkpoint", lambda saved: saved["run"]["collisions"] >= 3,
                                timeout=120)
        time.sleep(3)                    # stopped: nothing more is learnt
        assert read_checkpoint(tmp_path / "learner_checkpoint")["run"] == saved["run"]
    finally:
        os.killpg(launch.pid, signal.SIGINT)
        try:
            output = launch.communicate(timeout=60)[0]
        except subprocess.TimeoutExpired:
            launch.send_signal(signal.SIGABRT)
            output = launch.communicate(timeout=10)[0]
            os.killpg(launch.pid, signal.SIGKILL)
            raise AssertionError(f"ros2 launch did not end within 60 s of Ctrl-C; it printed, and where its threads "
                                 f"were when aborted:\n{output}") from None
    assert launch.returncode == 0 and "Traceback" not in output, output
    assert len(saved["run"]["runs"]) == 2 and saved["run"]["collisions"] == sum(saved["run"]["runs"])
    assert output.count("process has finished cleanly") == 7, output    # learner, its manager, viewer, 2 x (sim, walk)
