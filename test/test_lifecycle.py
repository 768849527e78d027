"""The learner and the safety filter as managed (lifecycle) nodes, driven with the real ``ros2 lifecycle`` as a
Nav2 user would, over DDS; and the one clock every node keeps (``use_sim_time`` true, false refused)."""

import subprocess
import time

import pytest

rclpy = pytest.importorskip("rclpy")
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from test_ros2_cli import ros2, wait_until_listed  # noqa: E402
from uav_collision_msgs.msg import LearnerStatus, SafetyFilterState, SafetyVeto  # noqa: E402

from collision_learner.core.checkpoint import read_checkpoint  # noqa: E402
from ros_processes import NodeProcess, range_reading, ros2_cli, spin_until  # noqa: E402
from uav_grid_sim.motion import Action  # noqa: E402
from uav_grid_sim.wire import Command, fill_twist  # noqa: E402

pytestmark = pytest.mark.ros

WALL_CLOCK_SECONDS = 1_000_000_000      # a stamp past this is wall time (2001 on); the simulated clock starts at 0


def lifecycle(environment, node: str, transition: str) -> str:
    return ros2(environment, "lifecycle", "set", node, transition).strip()


def wait_for_state(environment, node: str, state: str) -> str:
    """``ros2 lifecycle get`` until it answers ``state`` (a node just started may not be discovered yet)."""
    answer = ""
    for _ in range(20):
        run = subprocess.run([ros2_cli(), "lifecycle", "get", node], env=environment, capture_output=True,
                             text=True, timeout=60)
        answer = (run.stdout + run.stderr).strip()
        if answer.startswith(state):
            return answer
        time.sleep(0.5)
    raise AssertionError(f"{node} is not {state}: ros2 lifecycle get said {answer!r}")


def quiet_for(node, seconds: float, *received: list) -> bool:
    """Nothing arrived in any of the lists ``received`` for ``seconds`` of spinning."""
    before = [len(messages) for messages in received]
    spin_until(node, lambda: False, timeout=seconds)
    return [len(messages) for messages in received] == before


def test_a_managed_learner_publishes_nothing_until_active_and_ros2_lifecycle_drives_it(tmp_path, domain_node,
                                                                                          three_nodes):
    environment, node = domain_node
    statuses, vetoes, diagnostics = [], [], []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 100)
    node.create_subscription(SafetyVeto, "veto", vetoes.append, 1000)
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda array: diagnostics.extend(
        status for status in array.status if status.name == "/learner"), 100)
    nodes = three_nodes(learner=("-p", "autostart:=false"))
    checkpoint = tmp_path / "checkpoint"
    try:
        assert wait_for_state(environment, "/learner", "unconfigured") == "unconfigured [1]"
        assert quiet_for(node, 3.0, statuses, vetoes, diagnostics), (statuses, vetoes, diagnostics)
        assert not statuses and not vetoes and not diagnostics
        assert node.count_publishers("veto") == 0 and node.count_subscribers("range") == 1     # random_walk's
        assert "use_sim_time" in ros2(environment, "param", "list", "/learner")     # parameters: from the start

        assert lifecycle(environment, "/learner", "configure") == "Transitioning successful"
        assert wait_for_state(environment, "/learner", "inactive")
        assert spin_until(node, lambda: node.count_publishers("veto") == 1)
        assert quiet_for(node, 2.0, statuses) and not statuses and not vetoes

        assert lifecycle(environment, "/learner", "activate") == "Transitioning successful"
        assert spin_until(node, lambda: statuses and len(vetoes) > 20 and diagnostics, timeout=30), \
            nodes.learner.output()
        # one clock: the learner, started with no parameters file, stamps in the simulator's steps as grid_sim does
        assert all(message.header.stamp.sec < WALL_CLOCK_SECONDS for message in (statuses[-1], vetoes[-1]))
        assert "Boolean value is: True" in ros2(environment, "param", "get", "/learner", "use_sim_time")

        assert lifecycle(environment, "/learner", "deactivate") == "Transitioning successful"
        spin_until(node, lambda: False, timeout=0.5)                # what was already on its way
        assert quiet_for(node, 2.0, statuses, vetoes, diagnostics), (len(statuses), len(vetoes), len(diagnostics))
        assert lifecycle(environment, "/learner", "cleanup") == "Transitioning successful"
        assert wait_for_state(environment, "/learner", "unconfigured")
        assert spin_until(node, lambda: node.count_publishers("veto") == 0)
        assert (checkpoint / "model.pt").is_file() and (checkpoint / "memory.npz").is_file()   # cleaned up: saved

        learnt = read_checkpoint(checkpoint)["run"]["collisions"]      # a phase in flight at deactivate finished
        assert learnt >= statuses[-1].collisions
        statuses.clear()
        for transition in ("configure", "activate"):
            assert lifecycle(environment, "/learner", transition) == "Transitioning successful"
        assert spin_until(node, lambda: statuses, timeout=20)
        assert statuses[0].collisions == learnt, "configured again, it resumes what it learnt"
    finally:
        codes = nodes.stop()
    assert codes == [0, 0, 0], nodes.learner.output()


def test_a_learner_that_cannot_configure_says_why_and_stays_unconfigured(tmp_path, domain_node):
    environment, node = domain_node
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path}", "-p", "autostart:=false")
    try:
        wait_for_state(environment, "/learner", "unconfigured")
        run = subprocess.run([ros2_cli(), "lifecycle", "set", "/learner", "configure"], env=environment,
                             capture_output=True, text=True, timeout=60)
        assert "Transitioning failed" in run.stdout + run.stderr, run.stdout + run.stderr
        learner.wait_for_output(f"cannot configure: {tmp_path / 'checkpoint.pt'}: not a readable checkpoint")
        assert wait_for_state(environment, "/learner", "unconfigured")
        assert node.count_publishers("veto") == 0
    finally:
        assert learner.stop() == 0, learner.output()
    assert "Traceback" not in learner.output(), learner.output()
    assert (tmp_path / "checkpoint.pt").read_bytes() == b"not a checkpoint"


def test_a_lifecycle_manager_goes_on_from_the_state_it_finds_its_node_in(tmp_path, domain_node):
    """Configured already (as when the answer to its own request was lost), the learner refuses the manager's
    configure: the manager asks its state, finds it inactive, and activates it rather than give up."""
    environment, _ = domain_node
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path}", "-p", "autostart:=false")
    manager = None
    try:
        wait_for_state(environment, "/learner", "unconfigured")
        assert "Transitioning successful" in lifecycle(environment, "/learner", "configure")
        manager = NodeProcess("lifecycle_manager", environment, "-p", "node_names:=learner")
        manager.wait_for_output("learner is active", timeout=30)
        assert wait_for_state(environment, "/learner", "active")
    finally:
        codes = [learner.stop(), manager.stop() if manager is not None else 0]
    assert codes == [0, 0], learner.output() + "\n" + manager.output()
    assert "refused" not in manager.output() and "Traceback" not in learner.output(), learner.output()


def test_a_lifecycle_manager_names_the_node_that_refuses_and_leaves_it_where_it_is(tmp_path, domain_node):
    environment, _ = domain_node
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path}", "-p", "autostart:=false")
    manager = NodeProcess("lifecycle_manager", environment, "-p", "node_names:=/learner")
    try:
        manager.wait_for_output("/learner refused to configure (its own line says why)", timeout=30)
        learner.wait_for_output("cannot configure:")
        assert wait_for_state(environment, "/learner", "unconfigured")
    finally:
        codes = [manager.stop(), learner.stop()]
    assert codes == [0, 0], manager.output() + "\n" + learner.output()


def test_a_managed_safety_filter_passes_nothing_until_active(domain_node):
    """Unconfigured or inactive, no command reaches ``cmd_vel`` (the filter fails closed); active, a turn on a
    fresh reading passes."""
    environment, node = domain_node
    passed, states = [], []
    node.create_subscription(Twist, "cmd_vel", passed.append, 100)
    node.create_subscription(SafetyFilterState, "safety_filter/state", states.append, 100)
    controller = node.create_publisher(Twist, "cmd_vel_in", 10)
    readings = node.create_publisher(Range, "range", 10)
    safety = NodeProcess("safety_filter", environment, "-p", "autostart:=false")
    turn = fill_twist(Twist(), Command(Action.ROTATE_LEFT), 1.0)    # needs no veto, only a reading

    def command_after_a_reading(step: int) -> None:
        readings.publish(range_reading(5, 0, step))
        spin_until(node, lambda: False, timeout=0.2)
        controller.publish(turn)

    try:
        wait_for_state(environment, "/safety_filter", "unconfigured")
        assert node.count_publishers("cmd_vel") == 0
        command_after_a_reading(1)
        assert quiet_for(node, 2.0, passed, states) and not passed and not states
        lifecycle(environment, "/safety_filter", "configure")
        assert spin_until(node, lambda: node.count_publishers("cmd_vel") == 1)
        command_after_a_reading(2)
        assert quiet_for(node, 2.0, passed, states) and not passed and not states
        lifecycle(environment, "/safety_filter", "activate")
        assert spin_until(node, lambda: node.count_subscribers("cmd_vel_in") == 1)
        for step in range(3, 8):
            command_after_a_reading(step)
            if spin_until(node, lambda: passed and states, timeout=1.0):
                break
        assert passed and passed[0].angular.z == turn.angular.z, states
        assert states[-1].action == SafetyFilterState.PASSED
    finally:
        assert safety.stop() == 0, safety.output()


def test_a_node_keeps_simulated_time_and_refuses_a_change_to_wall_time(domain_node):
    environment, node = domain_node
    grid_sim = NodeProcess("grid_sim", environment)          # no parameters file: nothing sets use_sim_time
    try:
        assert spin_until(node, lambda: node.count_publishers("range") == 1), grid_sim.output()
        wait_until_listed(environment, "grid_sim")
        assert "Boolean value is: True" in ros2(environment, "param", "get", "/grid_sim", "use_sim_time")
        refused = ros2(environment, "param", "set", "/grid_sim", "use_sim_time", "false")
        assert "Setting parameter failed: use_sim_time:=false: expected true" in refused, refused
        assert "Boolean value is: True" in ros2(environment, "param", "get", "/grid_sim", "use_sim_time")
    finally:
        assert grid_sim.stop() == 0, grid_sim.output()
