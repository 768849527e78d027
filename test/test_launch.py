"""``ros2 launch`` of the package's launch file: two complete stacks in two namespaces on one DDS domain learn
independently, under simulated time, and a Ctrl-C stops every node cleanly."""

import os
import signal
import subprocess
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from uav_collision_msgs.msg import LearnerStatus  # noqa: E402

from collision_learner.checkpoint import read_checkpoint  # noqa: E402
from ros_processes import ros2_cli, spin_until  # noqa: E402
from uav_collision_common.endpoints import latched_qos  # noqa: E402

NAMESPACES = ("/uav1", "/uav2")
NODES = ("grid_sim", "learner", "rerun_viz", "random_walk")


def start_launch(environment, folder, namespace):
    """``ros2 launch`` in its own session with SIGINT restored, as a terminal would run it (a background job
    of a non-interactive shell inherits SIGINT ignored)."""
    folder.mkdir()
    output = (folder / "launch.txt").open("w")
    process = subprocess.Popen(
        [ros2_cli(), "launch", "uav_collision_learning", "learning.launch.py", f"namespace:={namespace}",
         "iterations:=1", f"frame_prefix:={namespace.strip('/')}/"],
        cwd=folder, env=environment, stdout=output, stderr=subprocess.STDOUT, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    return process, folder / "launch.txt"


def test_two_launched_stacks_in_two_namespaces_learn_independently_and_stop_on_ctrl_c(tmp_path, domain_node):
    environment, node = domain_node
    statuses = {namespace: [] for namespace in NAMESPACES}
    for namespace in NAMESPACES:
        node.create_subscription(LearnerStatus, f"{namespace}/learner/status", statuses[namespace].append,
                                 latched_qos(10))
    launches = {namespace: start_launch(environment, tmp_path / namespace.strip("/"), namespace)
                for namespace in NAMESPACES}
    try:
        def learnt():
            return all(s and s[-1].collisions == 3 and s[-1].phase == LearnerStatus.PHASE_GATHERING
                       for s in statuses.values())
        assert spin_until(node, learnt, timeout=180), {ns: out.read_text() for ns, (_, out) in launches.items()}
        # each simulated clock stays in its namespace: nothing publishes the global /clock
        assert not node.get_publishers_info_by_topic("/clock")
        assert all(len(node.get_publishers_info_by_topic(f"{namespace}/clock")) == 1 for namespace in NAMESPACES)
        for process, _ in launches.values():
            os.killpg(process.pid, signal.SIGINT)            # a terminal's Ctrl-C
        for namespace, (process, output) in launches.items():
            assert process.wait(timeout=60) == 0, output.read_text()
            printed = output.read_text()
            assert "Traceback" not in printed, printed
            for name in NODES:
                assert any(f"[{name}-" in line and "process has finished cleanly" in line
                           for line in printed.splitlines()), f"{namespace}/{name} did not stop cleanly:\n{printed}"
    finally:
        for process, _ in launches.values():
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                time.sleep(0.5)

    import torch
    from collision_learner.self_learning import SelfLearner
    from uav_grid_sim.grid import generate_map
    from uav_grid_sim.world import World
    torch.set_num_threads(1)
    alone = SelfLearner(World(generate_map(seed=0)), seed=0)
    for _ in range(3):
        alone.learn_next_collision()
    expected = alone.memory.arrays()
    for namespace in NAMESPACES:     # in lockstep each learns what the in-process loop learns: no cross-talk
        saved = read_checkpoint(tmp_path / namespace.strip("/") / "learner_checkpoint")
        assert saved["run"]["collisions"] == 3
        assert np.array_equal(saved["events"].numpy(), expected[0])
        assert np.array_equal(saved["labels"].numpy(), expected[1])
