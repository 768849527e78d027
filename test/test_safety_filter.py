"""The learned veto as a safety layer: ``safety_filter`` over DDS, and ``teleop_key`` in a real terminal."""

import math
import shutil
import subprocess
import time
import uuid

import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402
from uav_collision_msgs.msg import SafetyFilterState, SafetyVeto  # noqa: E402

from collision_learner.ros.publisher_watch import CHECK_SECONDS as WATCH_SECONDS, publishers_of  # noqa: E402
from ros_processes import EXECUTABLES, NodeProcess, call_service, range_reading, require, spin_until  # noqa: E402
from uav_grid_sim.motion import Action  # noqa: E402
from uav_grid_sim.wire import Command, fill_twist  # noqa: E402

pytestmark = pytest.mark.ros

LEFT, RIGHT = Command(Action.ROTATE_LEFT), Command(Action.ROTATE_RIGHT)


def forward(speed):
    return Command(Action.FORWARD, speed)


def allowed(step: int, at_speed=(False, False, False), speed: int = 1) -> SafetyVeto:
    return SafetyVeto(step=step, veto=at_speed[speed - 1], speed=speed, judged=True, veto_at_speed=list(at_speed),
                      probability_at_speed=[0.9 if vetoed else 0.1 for vetoed in at_speed],
                      judged_at_speed=[True] * 3)


def test_the_filter_judges_each_command_at_its_speed_once_per_reading_and_says_why(domain_node):
    environment, node = domain_node
    ranges = node.create_publisher(Range, "range", 10)
    vetoes = node.create_publisher(SafetyVeto, "veto", 10)
    commands = node.create_publisher(Twist, "cmd_vel_in", 10)
    passed, states = [], []
    node.create_subscription(Twist, "cmd_vel", passed.append, 10)
    node.create_subscription(SafetyFilterState, "safety_filter/state", states.append, 100)
    enable = node.create_client(SetBool, "safety_filter/enable")
    safety = NodeProcess("safety_filter", environment, "-p", "learner_node:=/test_probe", "-p", "veto_timeout:=5.0")

    def settle():
        spin_until(node, lambda: False, timeout=0.4)       # what was published reaches the filter first

    def send(command, cell_size=1.0):
        commands.publish(fill_twist(Twist(), command, cell_size))
        settle()

    try:
        assert spin_until(node, lambda: all(node.count_subscribers(topic) >= 1 for topic in
                                            ("range", "veto", "cmd_vel_in")) and node.count_publishers("cmd_vel"),
                          timeout=20), safety.output()
        for step in range(1, 40):                 # until the filter hears all three: one command passes
            ranges.publish(range_reading(5, 0, step=step))
            vetoes.publish(allowed(step))
            send(forward(1))
            if passed:
                break
        assert passed and spin_until(node, lambda: states and states[-1].passed >= 1), safety.output()
        ranges.publish(range_reading(5, 0, step=50))
        vetoes.publish(allowed(50))
        settle()                                  # a command the loop left held passes on it, not on step 100
        passed.clear()
        passed_before, dropped_before = states[-1].passed, states[-1].dropped
        ranges.publish(range_reading(5, 0, step=100))
        settle()
        send(forward(2))                          # no veto yet for this reading: held until it comes
        assert states[-1].action == SafetyFilterState.HELD, states[-1]
        vetoes.publish(allowed(100, at_speed=(False, False, True), speed=1))
        settle()                                  # the learner's run is at speed 1; speed 2 is allowed: passes
        send(forward(3))                          # a second command on the same reading: held
        ranges.publish(range_reading(4, 0, step=101))
        vetoes.publish(allowed(101, at_speed=(False, False, True)))
        settle()                                  # judged against step 101 at speed 3: dropped
        assert states[-1].action == SafetyFilterState.DROPPED and "at speed 3 at step 101" in states[-1].reason
        send(forward(1))                          # on step 101, allowed at speed 1: passes
        send(Command(Action.ROTATE_LEFT), cell_size=2.0)     # 2-m cells: a turn decodes all the same, but held
        ranges.publish(range_reading(4, 1, step=102))
        vetoes.publish(allowed(102))
        settle()
        send(forward(1), cell_size=2.0)           # 2 m, which is 2 cells of grid_sim's 1 m: not speed 1 ...
        ranges.publish(range_reading(4, 1, step=103))
        vetoes.publish(allowed(103, at_speed=(False, True, False)))
        settle()                                  # ... but speed 2, which the veto of step 103 forbids: dropped
        assert states[-1].action == SafetyFilterState.DROPPED and "speed 2" in states[-1].reason
        half = Twist()
        half.linear.x = 0.5
        commands.publish(half)                    # half a cell: not one action, dropped
        settle()
        assert states[-1].action == SafetyFilterState.DROPPED and "cannot decode it" in states[-1].reason
        intruder = rclpy.create_node("intruder")
        intruder.create_publisher(SafetyVeto, "veto", 10)
        safety.wait_for_output("/intruder now publishing on veto")
        send(forward(1))                          # allowed, but not only the learner publishes vetoes: dropped
        assert "/intruder publish vetoes besides /test_probe" in states[-1].reason
        intruder.destroy_node()
        safety.wait_for_output("only the expected nodes publish on veto again")
        assert call_service(node, enable, SetBool.Request(data=False)).success
        send(forward(3))                          # off: passes unjudged
        assert not states[-1].enabled and states[-1].action == SafetyFilterState.PASSED
        assert call_service(node, enable, SetBool.Request(data=True)).success
        spin_until(node, lambda: len(passed) >= 5, timeout=5)
        assert [(t.linear.x, round(t.angular.z, 4)) for t in passed] == [
            (2.0, 0.0), (1.0, 0.0), (0.0, round(math.pi / 4, 4)), (3.0, 0.0)], passed
        assert states[-1].dropped - dropped_before == 4 and states[-1].passed - passed_before == 4
    finally:
        assert safety.stop() == 0, safety.output()


def test_monitor_only_passes_every_command_and_says_what_it_would_have_dropped(domain_node):
    environment, node = domain_node
    commands = node.create_publisher(Twist, "cmd_vel_in", 10)
    passed, states = [], []
    node.create_subscription(Twist, "cmd_vel", passed.append, 10)
    node.create_subscription(SafetyFilterState, "safety_filter/state", states.append, 100)
    safety = NodeProcess("safety_filter", environment, "-p", "learner_node:=/test_probe", "-p", "monitor_only:=true")
    try:
        assert spin_until(node, lambda: node.count_subscribers("cmd_vel_in") and node.count_publishers("cmd_vel"),
                          timeout=20), safety.output()
        commands.publish(fill_twist(Twist(), forward(3), 1.0))       # no reading at all
        assert spin_until(node, lambda: passed and states, timeout=5), safety.output()
        assert states[-1].action == SafetyFilterState.WOULD_DROP and states[-1].monitor_only
        safety.wait_for_output("would drop a command: no reading yet")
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
    verdicts = node.create_publisher(SafetyFilterState, "safety_filter/state", 10)
    socket = f"teleop-{uuid.uuid4().hex[:8]}"        # a tmux server of this test's own, with its environment
    tmux(socket, "new-session", "-d", "-x", "120", "-y", "20",
         f"{EXECUTABLES / 'teleop_key'}; echo teleop_key exited $?; sleep 60", environment=environment)
    try:
        assert spin_until(node, lambda: node.count_subscribers("veto") >= 1 and node.count_publishers("cmd_vel_in"),
                          timeout=20), tmux(socket, "capture-pane", "-p")
        vetoes.publish(allowed(1, speed=2))       # the run's speed: forward goes at 2; a full window, so no turn
        spin_until(node, lambda: False, timeout=0.5)
        for key in ("Left", "Up", "d", "3", "w"):
            tmux(socket, "send-keys", key)
            spin_until(node, lambda: False, timeout=0.3)
        assert spin_until(node, lambda: len(sent) >= 4, timeout=5), tmux(socket, "capture-pane", "-p")
        assert [(t.linear.x, round(t.angular.z, 4)) for t in sent] == [
            (0.0, round(math.pi / 4, 4)), (2.0, 0.0), (0.0, round(-math.pi / 4, 4)), (3.0, 0.0)]
        assert spin_until(node, lambda: node.count_subscribers("safety_filter/state") >= 1, timeout=10)
        verdicts.publish(SafetyFilterState(action=SafetyFilterState.DROPPED, reason="the learner vetoes forward"))
        spin_until(node, lambda: False, timeout=0.5)
        tmux(socket, "send-keys", "q")
        deadline = time.monotonic() + 15
        while "teleop_key exited" not in tmux(socket, "capture-pane", "-p") and time.monotonic() < deadline:
            time.sleep(0.2)
        screen = tmux(socket, "capture-pane", "-p")
        assert "arrows (or a, w, d)" in screen and "forward at speed 2" in screen, screen
        assert "safety_filter dropped it: the learner vetoes forward" in screen, screen
        assert "teleop_key exited 0" in screen and "Traceback" not in screen, screen
    finally:
        subprocess.run(["tmux", "-L", socket, "kill-server"], capture_output=True, timeout=10)


def test_a_stamped_filter_takes_and_passes_twist_stamped(domain_node):
    from geometry_msgs.msg import TwistStamped
    environment, node = domain_node
    commands = node.create_publisher(TwistStamped, "cmd_vel_in", 10)
    passed = []
    node.create_subscription(TwistStamped, "cmd_vel", passed.append, 10)
    ranges = node.create_publisher(Range, "range", 10)
    safety = NodeProcess("safety_filter", environment, "-p", "use_stamped:=true")
    try:
        assert spin_until(node, lambda: node.count_subscribers("cmd_vel_in") and node.count_publishers("cmd_vel"),
                          timeout=20), safety.output()
        turn = TwistStamped()
        turn.header.frame_id = "base_link"
        fill_twist(turn.twist, LEFT, 1.0)
        for step in range(20):                 # until the filter hears both: a turn passes on a new reading
            ranges.publish(range_reading(5, 0, step=step))
            commands.publish(turn)
            if spin_until(node, lambda: passed, timeout=0.5):
                break
        assert passed and passed[0].header.frame_id == "base_link" and passed[0].twist.angular.z > 0
    finally:
        assert safety.stop() == 0, safety.output()


def test_a_controller_behind_the_filter_moves_from_its_first_keys_without_a_reset(tmp_path, domain_node):
    """No reset, no random_walk: grid_sim repeats its state before any run (step 0), so a filter started after it
    has a reading and the first turn passes on it; the learner fills a run's window with its first reading, so a
    forward move right after that turn is judged and passes, and the UAV moves."""
    environment, node = domain_node
    commands = node.create_publisher(Twist, "cmd_vel_in", 10)
    states, odoms, vetoes = [], [], []
    node.create_subscription(SafetyFilterState, "safety_filter/state", states.append, 100)
    node.create_subscription(Odometry, "odom", odoms.append, 10)
    node.create_subscription(SafetyVeto, "veto", vetoes.append, 10)
    sim = NodeProcess("grid_sim", environment)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'checkpoint'}")
    safety = None

    def send(command, verdict: str):
        seen = len(states)
        commands.publish(fill_twist(Twist(), command, 1.0))
        assert spin_until(node, lambda: any(state.action != SafetyFilterState.HELD for state in states[seen:]),
                          timeout=5), safety.output()
        done = next(state for state in states[seen:] if state.action != SafetyFilterState.HELD)
        assert done.action == SafetyFilterState.PASSED and done.reason == verdict, (done, safety.output())

    try:
        assert spin_until(node, lambda: node.count_subscribers("range") >= 1, timeout=20), learner.output()
        spin_until(node, lambda: False, timeout=1.0)          # grid_sim's step 0 went out before the filter was up
        safety = NodeProcess("safety_filter", environment)
        assert spin_until(node, lambda: node.count_subscribers("cmd_vel_in") >= 1
                          and node.count_publishers("safety_filter/state") >= 1, timeout=20), safety.output()
        spin_until(node, lambda: False, timeout=1.0)          # the filter hears step 0 again (repeat_after 0.5 s)
        send(LEFT, "a turn")
        # as a user at the keys would: with the other tests' load the learner's first answer took over veto_timeout,
        # or the filter's graph did not name the learner's publisher yet (it obeys no veto of a publisher unnamed)
        assert spin_until(node, lambda: any(veto.step >= 1 for veto in vetoes)
                          and publishers_of(node, "veto") == {"/learner"}, timeout=10), learner.output()
        spin_until(node, lambda: False, timeout=WATCH_SECONDS + 0.2)     # the filter's watch looks again
        send(forward(1), "the veto allows it")
        assert spin_until(node, lambda: len({(o.pose.pose.position.x, o.pose.pose.position.y) for o in odoms}) > 1,
                          timeout=5), sim.output()         # it moved
    finally:
        codes = [process.stop() for process in (safety, learner, sim) if process is not None]
    assert codes == [0] * len(codes), (sim.output(), learner.output())
