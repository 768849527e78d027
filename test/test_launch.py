"""``ros2 launch`` of the package's launch file: two complete stacks in two namespaces on one DDS domain learn
independently, under simulated time, and a Ctrl-C stops every node cleanly."""

import os
import signal
import subprocess
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from lifecycle_msgs.srv import GetState  # noqa: E402
from test_stack import in_process_learner_of  # noqa: E402
from uav_collision_msgs.msg import LearnerStatus  # noqa: E402

from collision_learner.core.checkpoint import read_checkpoint  # noqa: E402
from ros_processes import ROOT, call_service, ros2_cli, spin_until  # noqa: E402
from uav_collision_common.endpoints import latched_qos  # noqa: E402

pytestmark = pytest.mark.ros

NAMESPACES = ("/uav1", "/uav2")
NODES = ("grid_sim", "learner", "lifecycle_manager", "rerun_viz", "random_walk")
DYNAMIC = ROOT / "config" / "dynamic.yaml"


def launch(environment, folder, *launch_arguments, output=subprocess.PIPE):
    """``ros2 launch`` in its own session with SIGINT restored, as a terminal would run it (a background job
    of a non-interactive shell inherits SIGINT ignored)."""
    folder.mkdir(exist_ok=True)
    return subprocess.Popen([ros2_cli(), "launch", "uav_collision_learning", "learning.launch.py", *launch_arguments],
                            cwd=folder, env=environment, stdout=output, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def start_launch(environment, folder, namespace, *launch_arguments):
    """A stack launched in ``namespace``, its output in the folder's launch.txt."""
    folder.mkdir()
    output = folder / "launch.txt"
    return launch(environment, folder, f"namespace:={namespace}", "iterations:=1",
                  f"frame_prefix:={namespace.strip('/')}/", *launch_arguments, output=output.open("w")), output


def test_two_launched_stacks_in_two_namespaces_learn_independently_and_stop_on_ctrl_c(tmp_path, domain_node):
    environment, node = domain_node
    statuses = {namespace: [] for namespace in NAMESPACES}
    for namespace in NAMESPACES:
        node.create_subscription(LearnerStatus, f"{namespace}/learner/status", statuses[namespace].append,
                                 latched_qos(10))
    # the second in the world of movers, three sensors and noise
    worlds = {"/uav1": (), "/uav2": (f"params_file:={DYNAMIC}",)}
    launches = {namespace: start_launch(environment, tmp_path / namespace.strip("/"), namespace, *worlds[namespace])
                for namespace in NAMESPACES}
    try:
        def learnt():
            return all(s and s[-1].collisions == 3 and s[-1].phase == LearnerStatus.PHASE_GATHERING
                       for s in statuses.values())
        assert spin_until(node, learnt, timeout=180), {ns: out.read_text() for ns, (_, out) in launches.items()}
        states = [call_service(node, node.create_client(GetState, f"{namespace}/learner/get_state"),
                               GetState.Request()).current_state.label for namespace in NAMESPACES]
        assert states == ["active", "active"], "started unconfigured, each learner is brought up by its launch"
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

    from collision_learner.core.self_learning import SelfLearner
    from uav_grid_sim.grid import generate_map
    from uav_grid_sim.world import World
    torch.set_num_threads(1)
    alone = {"/uav1": SelfLearner(World(generate_map(seed=0)), seed=0), "/uav2": in_process_learner_of(DYNAMIC)}
    for namespace in NAMESPACES:     # in lockstep each learns what the in-process loop learns: no cross-talk
        for _ in range(3):
            alone[namespace].learn_next_collision()
        expected = alone[namespace].memory.arrays()
        saved = read_checkpoint(tmp_path / namespace.strip("/") / "learner_checkpoint")
        assert saved["run"]["collisions"] == 3
        assert np.array_equal(saved["events"].numpy(), expected[0])
        assert np.array_equal(saved["labels"].numpy(), expected[1])





def test_launch_arguments_are_never_run_as_python_and_a_bad_one_is_one_line_with_no_node_left(tmp_path, domain_node):
    environment, node = domain_node
    crafted = "x' + str(__import__('os').system('touch INJECTED')) + '"
    process = launch(environment, tmp_path / "crafted", f"record:={crafted}", f"checkpoint_dir:={tmp_path / 'c'}")
    try:
        assert spin_until(node, lambda: node.count_publishers("veto") >= 1, timeout=60)
        assert not (tmp_path / "crafted" / "INJECTED").exists(), "launch-argument text ran as Python"
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=60)
    for argument, said in (("uavs:=two", "uavs:='two': expected an integer from 1 to 64, got 'two'"),
                           ("use_sim_time:=false", "use_sim_time:='false': expected true: the stack has one clock")):
        bad = launch(environment, tmp_path / "bad", argument, f"checkpoint_dir:={tmp_path / 'bad_checkpoint'}")
        printed, _ = bad.communicate(timeout=60)
        assert bad.returncode != 0 and said in printed, printed
        assert "Traceback" not in printed and "process started" not in printed, printed
        assert not subprocess.run(["pgrep", "-f", str(tmp_path / "bad_checkpoint")], capture_output=True).stdout


@pytest.mark.parametrize("params, node", [
    ("/**/grid_sim:\n  ros__parameters:\n    obstacle_count: \"many\"\n", "/grid_sim"),
    ("this: is: not yaml: [\n", "/"),
], ids=["an ill-typed parameter", "not YAML"])
def test_a_launch_whose_needed_node_dies_at_start_ends_non_zero_naming_it(tmp_path, domain_node, params, node):
    environment, _ = domain_node
    (tmp_path / "params.yaml").write_text(params)
    process = launch(environment, tmp_path / "run", f"params_file:={tmp_path / 'params.yaml'}",
                     f"checkpoint_dir:={tmp_path / 'checkpoint'}")
    try:
        printed, _ = process.communicate(timeout=90)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode != 0, printed
    assert f"{node}" in printed and "exited with code 2, and the run cannot go on without it" in printed, printed
    assert not subprocess.run(["pgrep", "-f", str(tmp_path / "params.yaml")], capture_output=True).stdout


def test_a_namespaced_launch_prefixes_its_frames_with_the_namespace(tmp_path, domain_node):
    from tf2_msgs.msg import TFMessage
    environment, node = domain_node
    frames = []
    node.create_subscription(TFMessage, "/tf_static",
                             lambda message: frames.extend(t.child_frame_id for t in message.transforms),
                             latched_qos(1))
    process = launch(environment, tmp_path / "ns", "namespace:=/uav7", f"checkpoint_dir:={tmp_path / 'c'}")
    try:
        assert spin_until(node, lambda: frames, timeout=60)
        assert set(frames) == {"uav7/odom", "uav7/range_sensor"}, frames
    finally:
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=60)
