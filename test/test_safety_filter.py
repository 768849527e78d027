"""The learned veto as a safety layer: ``safety_filter`` over DDS, and ``teleop_key`` in a real terminal."""

import math
import shutil
import subprocess
import time
import uuid

import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from uav_collision_msgs.msg import SafetyVeto  # noqa: E402

from ros_processes import EXECUTABLES, NodeProcess, range_reading, require, spin_until  # noqa: E402
from uav_grid_sim.motion import Action  # noqa: E402
from uav_grid_sim.ros.wire import Command, fill_twist  # noqa: E402

LEFT, RIGHT = Command(Action.ROTATE_LEFT), Command(Action.ROTATE_RIGHT)


def forward(speed):
    return Command(Action.FORWARD, speed)


def test_the_filter_passes_turns_and_only_the_forward_moves_the_veto_allows(domain_node):
    environment, node = domain_node
    ranges = node.create_publisher(Range, "range", 10)
    vetoes = node.create_publisher(SafetyVeto, "veto", 10)
    commands = node.create_publisher(Twist, "cmd_vel_in", 10)
    passed = []
    node.create_subscription(Twist, "cmd_vel", passed.append, 10)
    safety = NodeProcess("safety_filter", environment, "-p", "learner_node:=/test_probe")

    def settle():
        spin_until(node, lambda: False, timeout=0.4)       # what was published reaches the filter first

    def send(command):
        commands.publish(fill_twist(Twist(), command, 1.0))
        settle()

    try:
        assert spin_until(node, lambda: all(node.count_subscribers(topic) >= 1 for topic in
                                            ("range", "veto", "cmd_vel_in")) and node.count_publishers("cmd_vel"),
                          timeout=20), safety.output()
        ranges.publish(range_reading(5, 0, step=5))
        settle()
        send(forward(1))                          # no veto yet for this reading: dropped
        send(LEFT)                                # a turn always passes
        vetoes.publish(SafetyVeto(step=5, veto=False, speed=1))
        settle()
        send(forward(1))                          # allowed: passes
        send(forward(2))                          # the veto answered for speed 1: dropped
        ranges.publish(range_reading(4, 0, step=6))
        settle()
        send(forward(1))                          # the veto is for step 5, the reading is step 6: dropped
        vetoes.publish(SafetyVeto(step=6, veto=True, speed=1, collision_probability=0.9))
        settle()
        send(forward(1))                          # vetoed: dropped
        send(RIGHT)
        intruder = rclpy.create_node("intruder")
        intruder.create_publisher(SafetyVeto, "veto", 10)
        safety.wait_for_output("/intruder now publishing on veto")
        vetoes.publish(SafetyVeto(step=6, veto=False, speed=1))
        spin_until(node, lambda: False, timeout=2.5)        # past the throttle of the drops logged above
        send(forward(1))                          # allowed, but not only the learner publishes vetoes: dropped
        intruder.destroy_node()
        safety.wait_for_output("only the expected nodes publish on veto again")
        vetoes.publish(SafetyVeto(step=6, veto=False, speed=1))
        settle()
        send(forward(1))                          # passes again
        assert spin_until(node, lambda: len(passed) >= 4, timeout=5)
        spin_until(node, lambda: False, timeout=0.5)
        assert [(t.linear.x, round(t.angular.z, 4)) for t in passed] == [
            (0.0, round(math.pi / 4, 4)), (1.0, 0.0), (0.0, round(-math.pi / 4, 4)), (1.0, 0.0)]
        safety.wait_for_output("dropped a forward move: no veto yet for the reading of step 5")
        safety.wait_for_output("dropped a forward move: /intruder publish vetoes besides /test_probe")
    finally:
        assert safety.stop() == 0, safety.output()


def tmux(socket: str, *arguments, environment=None) -> str:
    run = subprocess.run(["tmux", "-L", socket, *arguments], env=environment, capture_output=True, text=True,
                         timeout=10)
    assert run.returncode == 0, run.stderr
    return run.stdout


def test_teleop_key_in_a_terminal_sends_one_action_per_key(domain_node):
    require(shutil.which("tmux") is not None, "tmux is not installed (bash scripts/setup.sh installs it as root)")
    environment, node = domain_node
    sent = []
    node.create_subscription(Twist, "cmd_vel_in", sent.append, 10)
    vetoes = node.create_publisher(SafetyVeto, "veto", 10)
    socket = f"teleop-{uuid.uuid4().hex[:8]}"        # a tmux server of this test's own, with its environment
    tmux(socket, "new-session", "-d", "-x", "120", "-y", "20",
         f"{EXECUTABLES / 'teleop_key'}; echo teleop_key exited $?; sleep 60", environment=environment)
    try:
        assert spin_until(node, lambda: node.count_subscribers("veto") >= 1 and node.count_publishers("cmd_vel_in"),
                          timeout=20), tmux(socket, "capture-pane", "-p")
        vetoes.publish(SafetyVeto(step=1, veto=False, speed=2))       # the run's speed: forward goes at 2
        spin_until(node, lambda: False, timeout=0.5)
        for key in ("Left", "Up", "d"):
            tmux(socket, "send-keys", key)
            spin_until(node, lambda: False, timeout=0.3)
        assert spin_until(node, lambda: len(sent) >= 3, timeout=5), tmux(socket, "capture-pane", "-p")
        assert [(t.linear.x, round(t.angular.z, 4)) for t in sent] == [
            (0.0, round(math.pi / 4, 4)), (2.0, 0.0), (0.0, round(-math.pi / 4, 4))]
        tmux(socket, "send-keys", "q")
        deadline = time.monotonic() + 15
        while "teleop_key exited" not in tmux(socket, "capture-pane", "-p") and time.monotonic() < deadline:
            time.sleep(0.2)
        screen = tmux(socket, "capture-pane", "-p")
        assert "arrows (or a, w, d)" in screen and "forward at speed 2" in screen, screen
        assert "teleop_key exited 0" in screen and "Traceback" not in screen, screen
    finally:
        subprocess.run(["tmux", "-L", socket, "kill-server"], capture_output=True, timeout=10)
