"""The whole stack over real DDS: lockstep equivalence with the in-process loop, and the fail-safe controller."""

import math
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from test_rerun_view import rows_per_entity  # noqa: E402
from uav_collision_msgs.msg import CollisionEvent, LearnerStatus, SafetyVeto  # noqa: E402

from collision_learner.core.checkpoint import read_checkpoint  # noqa: E402
from collision_learner.core.classifier import load_classifier  # noqa: E402
from collision_learner.core.memory import load_memory  # noqa: E402
from collision_learner.core.model import ModelConfig  # noqa: E402
from collision_learner.core.self_learning import SelfLearner  # noqa: E402
from collision_learner.ros.fleet_layout import node_parameters  # noqa: E402
from collision_learner.ros.recording import read_bag, replay_memory  # noqa: E402
from ros_processes import (  # noqa: E402
    EXECUTABLES,
    ROOT,
    NodeProcess,
    assert_nothing_lost,
    call_service,
    range_reading,
    ros2_cli,
    ros_environment,
    spin_until,
)
from uav_collision_common.endpoints import available  # noqa: E402
from uav_collision_common.interface import TOPICS  # noqa: E402
from uav_grid_sim.grid import generate_map  # noqa: E402
from uav_grid_sim.motion import SPEEDS  # noqa: E402
from uav_grid_sim.wire import message_step  # noqa: E402
from uav_grid_sim.world import World, world_of_parameters  # noqa: E402


def last_line_of_collision(printed: str, collisions: int) -> str:
    return next(line for line in printed.splitlines() if f"collisions {collisions:4d}" in line)


@pytest.mark.ros
@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
def test_lockstep_stack_learns_exactly_what_the_in_process_loop_learns(tmp_path, composed):
    """Its nodes as processes, or (--composed) as nodes of the stack's own process."""
    environment = ros_environment(tmp_path / "log")
    checkpoint, recording, bag = tmp_path / "checkpoint", tmp_path / "run.rrd", tmp_path / "bag"
    run = subprocess.run([str(EXECUTABLES / "stack"), "--iterations", "3", "--checkpoint-dir", str(checkpoint),
                          "--rerun-save", str(recording), "--record", str(bag), *(["--composed"] * composed)],
                         env=environment, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "iteration   3  collisions    9" in run.stdout

    import torch
    torch.set_num_threads(1)
    learner = SelfLearner(World(generate_map(seed=0)), seed=0)
    records = [learner.learn_next_collision() for _ in range(9)]
    memory = load_memory(checkpoint / "memory.npz")
    events, labels = memory.arrays()
    expected_events, expected_labels = learner.memory.arrays()
    assert np.array_equal(events, expected_events) and np.array_equal(labels, expected_labels), \
        f"{len(events)} events live, {len(expected_events)} in process; the stack printed:\n{run.stdout}{run.stderr}"
    classifier = load_classifier(checkpoint / "model.pt")
    assert np.allclose(classifier.predict_proba(learner.test_events),
                       learner.classifier.predict_proba(learner.test_events), atol=1e-6)
    last = last_line_of_collision(run.stdout, 9)
    assert f"misclassified {records[-1].metrics['misclassified']} " in last
    assert "The paper's Table I, for comparison" in run.stdout
    assert f"{records[-1].safe_events} safe / {records[-1].collision_events} collision" in last

    # rerun_viz saw every reading: each step but the 9 colliding ones, plus the reading of each of the 9
    # resets; grid_sim's very first reading (step 0) comes before anyone listens, or just after.
    rows = rows_per_entity(recording)
    assert rows["world/uav"] in (records[-1].moves, records[-1].moves + 1), run.stdout + run.stderr
    assert rows["world/collisions"] == rows["metrics/accuracy"] == rows["memory/safe"] == 9, run.stdout + run.stderr
    first_seen = rows["world/uav"] - records[-1].moves            # step 0 seen: its own "reset to the start"
    assert rows["log"] == 4 * 9 + first_seen

    # the bag holds every topic; its range/odom/collision replay to the memory the learner built live
    recorded = Counter(topic for topic, _, _ in read_bag(bag))
    stack = {"grid_sim", "learner", "random_walk"}                          # no teleop or safety filter here
    published = {name for name, topic in TOPICS.items()
                 if available(name) and stack.intersection(topic.publishers) and not topic.when}
    assert set(recorded) == published and recorded["collision"] == 9
    for topic in ("range", "odom"):         # step 0's, or not (grid_sim repeats it until the first reset)
        steps = [message_step(message) for name, _, message in read_bag(bag) if name == topic]
        assert len(set(steps)) == len(steps) - max(steps.count(0) - 1, 0)
        assert len(set(steps)) in (records[-1].moves, records[-1].moves + 1), (topic, len(set(steps)))
    replayed = replay_memory(bag, window_length=3).arrays()
    assert np.array_equal(replayed[0], events) and np.array_equal(replayed[1], labels)
    converted = tmp_path / "bag.rrd"
    subprocess.run([str(Path(sys.executable).parent / "rerun"), "mcap", "convert", str(bag / "bag.mcap"),
                    "-o", str(converted)], check=True, capture_output=True, timeout=60)
    rows = rows_per_entity(converted)                      # Rerun opens it: one entity per topic
    assert all(rows[topic.lstrip("/")] >= count for topic, count in recorded.items())


def in_process_learner_of(params_file: Path) -> SelfLearner:
    """The in-process loop on the world a stack parameters file describes, with the learner's settings."""
    learning = node_parameters(str(params_file), "learner")
    model = ModelConfig(max_range=learning["max_range"], sensors=learning["sensors"])
    return SelfLearner(world_of_parameters(node_parameters(str(params_file), "grid_sim")), model,
                       seed=learning["seed"])


@pytest.mark.ros
@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
def test_lockstep_stack_with_movers_three_sensors_and_noise_learns_exactly_what_the_in_process_loop_learns(tmp_path,
                                                                                                            composed):
    environment = ros_environment(tmp_path / "log")
    checkpoint, recording = tmp_path / "checkpoint", tmp_path / "run.rrd"
    params_file = ROOT / "config" / "dynamic.yaml"
    run = subprocess.run([str(EXECUTABLES / "stack"), "--iterations", "3", "--checkpoint-dir", str(checkpoint),
                          "--rerun-save", str(recording), "--params-file", str(params_file),
                          *(["--composed"] * composed)], env=environment, capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "iteration   3  collisions    9" in run.stdout

    import torch
    torch.set_num_threads(1)
    learner = in_process_learner_of(params_file)
    assert len(learner.fleet[0].world.movers) == 4 and len(learner.fleet[0].world.sensors) == 3
    records = [learner.learn_next_collision() for _ in range(9)]
    events, counts = load_memory(checkpoint / "memory.npz").outcome_arrays()
    expected_events, expected_counts = learner.memory.outcome_arrays()
    assert events.shape[1] == 3 * 1 + 1                # several sensors: a window of 1 (window_length 0)
    assert np.array_equal(events, expected_events) and np.array_equal(counts, expected_counts), \
        f"{len(events)} events live, {len(expected_events)} in process; the stack printed:\n{run.stdout}{run.stderr}"
    classifier = load_classifier(checkpoint / "model.pt")
    assert np.allclose(classifier.predict_proba(learner.test_events),
                       learner.classifier.predict_proba(learner.test_events), atol=1e-6)
    rows = rows_per_entity(recording)            # the view: every step's movers and three rays
    assert rows["world/movers"] == rows["world/ray"] == rows["world/uav"] >= records[-1].moves
    # the world's yardstick, not the test set's: the saved model against the ideal veto on the world it learnt in
    assert "The paper's Table I" not in run.stdout and "met both ways" in last_line_of_collision(run.stdout, 9), \
        run.stdout
    assert re.search(r"\n\d+\.\d\d collisions per 1,000 steps against the ideal veto's \d+\.\d\d, ", run.stdout), \
        run.stdout


@pytest.mark.ros
def test_controller_never_moves_forward_on_a_stale_or_missing_veto(tmp_path, domain_node):
    environment, node = domain_node
    commands, readings = [], []
    node.create_subscription(Twist, "cmd_vel", commands.append, 10)
    vetoes = node.create_publisher(SafetyVeto, "veto", 10)
    status = node.create_publisher(LearnerStatus, "learner/status", 10)

    def answer_the_previous_step(reading):
        readings.append(reading)
        step = message_step(reading)
        if step % 2:       # odd steps: a stale answer (for the step before, and allowing forward); even: none
            vetoes.publish(SafetyVeto(step=step - 1, veto=False, known=True, speed=1))

    node.create_subscription(Range, "range", answer_the_previous_step, 10)
    node.create_subscription(Odometry, "odom", lambda odom: None, 10)      # the controller waits for a learner
    sim = NodeProcess("grid_sim", environment)
    walker = NodeProcess("random_walk", environment, "-p", "veto_timeout:=0.05", "-p", "learner_node:=/test_probe")
    try:
        deadline = time.monotonic() + 30
        while len(commands) < 20 and time.monotonic() < deadline:
            status.publish(LearnerStatus())
            rclpy.spin_once(node, timeout_sec=0.05)
        assert len(commands) >= 20, walker.output()
        assert all(c.linear.x == 0.0 and abs(c.angular.z) > 0 for c in commands)
        assert "no veto for the reading of step" in walker.output()
    finally:
        walker.stop()
        sim.stop()


@pytest.mark.ros
def test_learner_answers_every_reading_and_vetoes_a_learnt_collision(tmp_path, domain_node):
    environment, node = domain_node
    ranges = node.create_publisher(Range, "range", 10)
    odoms = node.create_publisher(Odometry, "odom", 10)
    collisions = node.create_publisher(CollisionEvent, "collision", 10)
    answers, statuses = {}, []
    node.create_subscription(SafetyVeto, "veto", lambda v: answers.__setitem__(v.step, v), 10)
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 10)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'checkpoint'}")

    def publish_step(step, reading, heading):
        message = range_reading(reading, heading, step)
        odom = Odometry()
        odom.header.stamp = message.header.stamp
        odom.pose.pose.position.x = odom.pose.pose.position.y = 12.5
        orientation = odom.pose.pose.orientation
        orientation.z, orientation.w = math.sin(heading * math.pi / 8), math.cos(heading * math.pi / 8)
        ranges.publish(message)
        odoms.publish(odom)
        assert spin_until(node, lambda: step in answers), learner.output()
        return answers[step]

    retrain = node.create_client(Trigger, "learner/retrain")

    def retrain_twice():
        """Two requests back to back: the second arrives while the first one's phase trains."""
        assert retrain.wait_for_service(timeout_sec=20)
        futures = [retrain.call_async(Trigger.Request()) for _ in range(2)]
        assert spin_until(node, lambda: all(f.done() for f in futures))
        return [(f.result().success, f.result().message) for f in futures]

    try:
        assert spin_until(node, lambda: statuses and node.count_subscribers("range") >= 1), learner.output()
        empty = call_service(node, retrain, Trigger.Request())   # answered: the learner now knows this client
        assert (empty.success, empty.message) == (False, "memory is empty: nothing to train on")
        assert retrain_twice() == [(False, "memory is empty: nothing to train on")] * 2
        turn = [publish_step(step, reading, step % 8) for step, reading in enumerate([9, 6, 4, 1], start=1)]
        assert [a.veto for a in turn] == [False] * 4    # a run's first reading fills the window; nothing learnt yet
        assert not turn[-1].known and math.isnan(turn[-1].collision_probability)
        for learnt, speed in enumerate(SPEEDS, start=1):      # one collision at each speed brings speed 1 back
            first = 10 * learnt
            if learnt > 1:
                for step, reading in enumerate([9, 6, 4, speed], start=first):
                    publish_step(step, reading, step % 8)
            step = first + 4 if learnt > 1 else 5        # where the last reading's pose was: (12, 12), step - 1
            collisions.publish(CollisionEvent(step=step, x=12, y=12, heading=(step - 1) % 8, speed=speed))
            assert spin_until(node, lambda: statuses[-1].collisions == learnt
                              and statuses[-1].phase == LearnerStatus.PHASE_GATHERING), learner.output()
        assert statuses[-1].collision_events == 3 and statuses[-1].safe_events == 0
        again = [publish_step(step, reading, step % 8) for step, reading in enumerate([9, 6, 4, 1], start=50)]
        assert again[-1].known and again[-1].veto and again[-1].collision_probability >= 0.5
        # a sensor whose range is not the learner's: refused with a logged error, answered with a veto
        far = range_reading(30, 0, 60, max_cells=40)
        odom = Odometry()
        odom.header.stamp = far.header.stamp
        ranges.publish(far)
        odoms.publish(odom)
        assert spin_until(node, lambda: 60 in answers) and answers[60].veto, learner.output()
        learner.wait_for_output("step 60 refused: a reading of 30 cells is outside 1..20")
        (started, _), refused = retrain_twice()
        assert started and refused == (False, "already training")
        assert spin_until(node, lambda: statuses[-1].phase == LearnerStatus.PHASE_GATHERING)
        assert statuses[-1].collisions == 3                 # a retrain on demand is no collision learnt
    finally:
        learner.stop()


@pytest.mark.ros
def test_a_learner_of_three_sensors_matches_their_readings_by_step_and_refuses_a_step_missing_one(tmp_path,
                                                                                                   domain_node):
    environment, node = domain_node
    suffixes = ("_right_45", "", "_left_45")                  # sensors -45,0,45: the learner's order
    ranges = [node.create_publisher(Range, "range" + suffix, 10) for suffix in suffixes]
    odoms = node.create_publisher(Odometry, "odom", 10)
    answers, statuses = {}, []
    node.create_subscription(SafetyVeto, "veto", lambda v: answers.__setitem__(v.step, v), 10)
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 10)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'checkpoint'}",
                          "-p", "sensors:=-45,0,45", "-p", "window_length:=3")      # a window that takes 3 steps

    def publish_step(step, readings, sensors=(2, 1, 0)):
        """Odometry, then the readings of ``sensors`` in that order: the learner must not rely on arrival order."""
        heading = step % 8
        odom = Odometry()
        odom.header.stamp = range_reading(1, heading, step).header.stamp
        odom.pose.pose.position.x = odom.pose.pose.position.y = 12.5
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = math.sin(heading * math.pi / 8), \
            math.cos(heading * math.pi / 8)
        odoms.publish(odom)
        for sensor in sensors:
            ray = (heading + (-1, 0, 1)[sensor]) % 8
            ranges[sensor].publish(range_reading(readings[sensor], ray, step))

    try:
        assert spin_until(node, lambda: statuses and node.count_publishers("veto") == 1 and
                          all(node.count_subscribers("range" + s) >= 1 for s in suffixes)), learner.output()
        for step in range(1, 4):
            publish_step(step, (step, 10 + step, 5))
            assert spin_until(node, lambda: step in answers), learner.output()
        assert not answers[3].veto              # a full window, nothing learnt yet: forward allowed, to gather
        publish_step(4, (4, 14, 5), sensors=(2, 0))             # the forward reading is lost
        publish_step(5, (5, 15, 5))
        assert spin_until(node, lambda: 5 in answers), learner.output()
        learner.wait_for_output("step 4 refused: not all of its 3 readings arrived")
        assert 4 not in answers
        # the run's window starts over after the refused step, filled with step 5's readings: judged as any step,
        # so nothing learnt yet lets it go forward
        assert not answers[5].veto and len(answers[5].veto_at_speed) == 3
    finally:
        assert learner.stop() == 0, learner.output()


@pytest.mark.ros
def test_a_learner_waiting_for_a_sensor_no_simulator_has_says_which_in_its_log_and_diagnostics(tmp_path, domain_node):
    """grid_sim with the forward sensor only, the learner with three: no step is ever complete, and it says why."""
    from diagnostic_msgs.msg import DiagnosticArray
    environment, node = domain_node
    learnings = []
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda array: learnings.extend(
        status for status in array.status if status.hardware_id == "learner"), 10)
    sim = NodeProcess("grid_sim", environment)
    learner = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'checkpoint'}",
                          "-p", "sensors:=-45,0,45", "-p", "window_length:=3")      # a window that takes 3 steps
    try:
        learner.wait_for_output("waiting for /range_right_45, /range_left_45: no node publishes it, though /odom "
                                "is published", timeout=30)
        assert spin_until(node, lambda: any("waiting for /range_right_45" in status.message for status in learnings),
                          timeout=10), [status.message for status in learnings]
    finally:
        codes = [learner.stop(), sim.stop()]          # both stopped before either is judged
    assert codes == [0, 0], learner.output()


@pytest.mark.ros
def test_the_learner_s_own_topic_and_services_move_with_its_name(tmp_path, domain_node):
    environment, node = domain_node
    statuses = []
    node.create_subscription(LearnerStatus, "brain/status", statuses.append, 10)
    renamed = NodeProcess("learner", environment, "-r", "__node:=brain", "-p", f"checkpoint_dir:={tmp_path}")
    try:
        assert spin_until(node, lambda: statuses, timeout=30), renamed.output()
        services = dict(node.get_service_names_and_types())
        assert {"/brain/retrain", "/brain/save"} <= set(services) and "/learner/retrain" not in services
    finally:
        assert renamed.stop() == 0, renamed.output()


@pytest.mark.ros
@pytest.mark.parametrize("executable", ["learner", "stack"])
def test_ctrl_c_while_a_node_still_imports_ends_it_cleanly(tmp_path, executable):
    """The learner and the stack import torch and rclpy for a second or two: a Ctrl-C then is no traceback."""
    folder = str(tmp_path / "checkpoint")
    process = NodeProcess("learner", ros_environment(tmp_path / "log"), "-p", f"checkpoint_dir:={folder}") \
        if executable == "learner" else \
        NodeProcess("stack", ros_environment(tmp_path / "log"), options=["--no-rerun", "--checkpoint-dir", folder])
    if executable == "learner":
        time.sleep(0.6)             # past the wheels' bootstrap, inside the imports
    else:                           # as its first node starts: the stack then stops nodes still starting up
        children = Path(f"/proc/{process.process.pid}/task/{process.process.pid}/children")
        deadline = time.monotonic() + 30
        while not children.read_text().split() and time.monotonic() < deadline:
            time.sleep(0.005)
    process.process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) == 0, process.output()
    assert "Traceback" not in process.output() and "KeyboardInterrupt" not in process.output(), process.output()


@pytest.mark.ros
def test_learner_refuses_a_corrupted_checkpoint_and_a_fresh_start_moves_it_aside(tmp_path):
    environment = ros_environment(tmp_path / "log")
    folder = tmp_path / "checkpoint"
    folder.mkdir()
    (folder / "checkpoint.pt").write_bytes(b"not a checkpoint")
    refused = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder}")
    assert refused.wait(timeout=30) == 2
    assert f"{folder / 'checkpoint.pt'}: not a readable checkpoint" in refused.output()
    assert "Traceback" not in refused.output()
    assert (folder / "checkpoint.pt").read_bytes() == b"not a checkpoint"
    fresh = NodeProcess("learner", environment, "-p", f"checkpoint_dir:={folder}", "-p", "fresh:=true")
    try:
        fresh.wait_for_output("fresh start: the previous checkpoint is now", timeout=30)
    finally:
        assert fresh.stop() == 0, fresh.output()
    assert not (folder / "checkpoint.pt").exists()
    assert [p.read_bytes() for p in folder.glob("checkpoint.pt.old-*")] == [b"not a checkpoint"]


@pytest.mark.ros
def test_a_learner_killed_mid_training_resumes_from_its_last_phase_and_the_run_goes_on(tmp_path, domain_node,
                                                                                          three_nodes):
    environment, node = domain_node
    folder = tmp_path / "checkpoint"
    learner_arguments = ("-p", f"checkpoint_dir:={folder}", "-p", "iterations:=4")   # 12 phases: one to catch
    statuses, commands = [], []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 50)
    node.create_subscription(Twist, "cmd_vel", commands.append, 50)
    nodes = three_nodes(learner=learner_arguments[2:])
    learner = nodes.learner

    try:
        assert spin_until(node, lambda: statuses and statuses[-1].phase == LearnerStatus.PHASE_TRAINING
                          and 2 <= statuses[-1].collisions < 11), learner.output()
        learner.process.kill()                                   # kill -9 in a training phase
        learner.process.wait()
        completed = statuses[-1].collisions
        spin_until(node, lambda: False, timeout=0.5)      # commands (and vetoes) already on their way
        down = len(commands)
        spin_until(node, lambda: False, timeout=2.5)
        # no veto, no forward move (a phase that ended just before the kill reset the world: the
        # controller then turns on its veto timeout)
        assert all(c.linear.x == 0.0 for c in commands[down:]), commands[down:]
        saved = read_checkpoint(folder)
        # the last completed phase (the one in flight may just have finished before the kill landed)
        assert saved["run"]["collisions"] in (completed, completed + 1)
        learner = NodeProcess("learner", environment, *learner_arguments)
        learner.wait_for_output("resumed from", timeout=30)
        assert f"{saved['run']['collisions']} collisions learnt" in learner.output()
        assert spin_until(node, lambda: statuses[-1].collisions == 12
                          and statuses[-1].phase == LearnerStatus.PHASE_GATHERING)
        final = read_checkpoint(folder)
        assert final["run"]["collisions"] == 12
        assert_nothing_lost(saved, final)                  # nothing learnt before the kill is lost
    finally:
        learner.stop()


@pytest.mark.ros
def test_ctrl_c_to_every_node_at_once_mid_training_stops_each_cleanly(tmp_path, domain_node):
    """What ``ros2 launch`` does on Ctrl-C: every node gets SIGINT in the same instant."""
    environment, node = domain_node
    statuses = []
    node.create_subscription(LearnerStatus, "learner/status", statuses.append, 50)
    nodes = [NodeProcess("grid_sim", environment),
             NodeProcess("record", environment, "-p", f"path:={tmp_path / 'bag'}"),
             NodeProcess("learner", environment, "-p", f"checkpoint_dir:={tmp_path / 'checkpoint'}"),
             NodeProcess("random_walk", environment)]
    try:
        assert spin_until(node, lambda: statuses and statuses[-1].phase == LearnerStatus.PHASE_TRAINING
                          and statuses[-1].collisions >= 2), nodes[2].output()
        for process in nodes:
            process.process.send_signal(signal.SIGINT)
        for process in nodes:
            assert process.wait() == 0, process.output()
            assert "Traceback" not in process.output(), process.output()
        assert (tmp_path / "bag" / "metadata.yaml").is_file()      # the recorder closed its bag
        assert read_checkpoint(tmp_path / "checkpoint")["run"]["collisions"] >= statuses[-1].collisions
    finally:
        for process in nodes:
            process.stop()


@pytest.mark.ros
@pytest.mark.parametrize("stop", [
    lambda stack: os.killpg(stack.pid, signal.SIGINT),    # a terminal's Ctrl-C: the stack and every node at once
    lambda stack: stack.send_signal(signal.SIGTERM),      # kill, docker stop, systemd: the stack alone
], ids=["ctrl-c", "sigterm"])
def test_a_signalled_stack_stops_its_nodes_and_prints_its_table(tmp_path, stop):
    environment = ros_environment(tmp_path / "log")
    output = tmp_path / "stack.txt"
    with output.open("w") as sink:
        stack = subprocess.Popen([str(EXECUTABLES / "stack"), "--checkpoint-dir", str(tmp_path / "checkpoint"),
                                  "--rerun-save", str(tmp_path / "run.rrd")], env=environment, stdout=sink,
                                 stderr=subprocess.STDOUT,
                                 start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while "iteration   2" not in output.read_text() and time.monotonic() < deadline and stack.poll() is None:
            time.sleep(0.1)
        assert "iteration   2" in output.read_text(), output.read_text()
        stop(stack)
        assert stack.wait(timeout=30) == 0, output.read_text()
    finally:
        if stack.poll() is None:
            os.killpg(stack.pid, signal.SIGKILL)
    printed = output.read_text()
    assert "stack: interrupted" in printed and "The paper's Table I, for comparison" in printed, printed
    assert "Traceback" not in printed and "ERROR" not in printed, printed
    assert read_checkpoint(tmp_path / "checkpoint")["run"]["collisions"] >= 4
    # the learner writes what a normal end writes, however it is stopped
    assert (tmp_path / "checkpoint" / "model.pt").is_file() and (tmp_path / "checkpoint" / "memory.npz").is_file()


@pytest.mark.ros
@pytest.mark.parametrize("fresh", [False, True], ids=["resuming", "fresh"])
def test_a_checkpoint_dir_that_is_a_file_is_refused_at_configure_in_one_line(tmp_path, fresh):
    """Found before the run learns anything, not at its first save."""
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    learner = NodeProcess("learner", ros_environment(tmp_path / "log"), "-p", f"checkpoint_dir:={blocker / 'inside'}",
                          "-p", f"fresh:={str(fresh).lower()}")
    try:
        assert learner.wait(timeout=30) == 2, learner.output()
    finally:
        learner.stop()             # one that did not refuse is not left running on the domain
    assert f"the checkpoint folder {blocker / 'inside'} cannot be made: {blocker} is a file, not a folder" \
        in learner.output() and "Traceback" not in learner.output(), learner.output()
    assert blocker.read_text() == ""


@pytest.mark.ros
def test_a_stack_resumed_past_its_iterations_says_so_in_one_line(tmp_path):
    import torch
    torch.set_num_threads(1)
    ahead = SelfLearner(World(generate_map(seed=0)), seed=0)
    for _ in range(4):
        ahead.learn_next_collision()
    ahead.save_checkpoint(tmp_path / "checkpoint")
    run = subprocess.run([str(EXECUTABLES / "stack"), "--iterations", "1", "--no-rerun",
                          "--checkpoint-dir", str(tmp_path / "checkpoint")],
                         env=ros_environment(tmp_path / "log"), capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    assert "is at iteration 2 (4 collisions learnt), past --iterations 1; give more iterations, or --fresh" \
        in run.stderr and "n/a" not in run.stdout and "Traceback" not in run.stderr, run.stdout + run.stderr


@pytest.mark.ros
@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
@pytest.mark.parametrize("broken", ["a missing map", "not YAML", "a corrupted checkpoint"])
def test_a_node_that_refuses_its_parameters_stops_the_stack_at_once_with_its_own_line(tmp_path, composed, broken):
    params = tmp_path / "stack.yaml"
    text = (ROOT / "config" / "stack.yaml").read_text()
    params.write_text(text.replace("    width: 25\n", f"    map_file: {tmp_path / 'missing.txt'}\n")
                      if broken == "a missing map" else text + "  oops: [\n" if broken == "not YAML" else text)
    (tmp_path / "checkpoint").mkdir()
    if broken == "a corrupted checkpoint":
        (tmp_path / "checkpoint" / "checkpoint.pt").write_bytes(b"not a checkpoint")
    started = time.monotonic()
    run = subprocess.run([str(EXECUTABLES / "stack"), "--rerun-save", str(tmp_path / "run.rrd"), "--params-file",
                          str(params), "--checkpoint-dir", str(tmp_path / "checkpoint"), *(["--composed"] * composed)],
                         env=ros_environment(tmp_path / "log"), capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stdout + run.stderr
    left = subprocess.run(["pgrep", "-af", str(tmp_path)], capture_output=True, text=True).stdout
    assert not left, f"processes of the stack outlived it:\n{left}"
    if broken == "a missing map":
        assert "grid_sim: cannot read map file" in run.stderr
        assert ("stack: grid_sim: cannot read map file" if composed else "stack: grid_sim exited with code 2") \
            in run.stderr
    elif broken == "not YAML":      # every node refuses it; the first to exit stops the stack
        assert f"Couldn't parse params file: '--params-file {params}'" in run.stderr, run.stderr
        assert ("stack: learner: Failed to parse ROS arguments" if composed else "exited with code 2") in run.stderr
    else:                           # the stack, the learner's lifecycle manager, asked it to configure
        assert f"cannot configure: {tmp_path / 'checkpoint' / 'checkpoint.pt'}: not a readable checkpoint" \
            in run.stdout + run.stderr, run.stdout + run.stderr
        assert "stack: the learner could not configure (its line above says why); stopping" in run.stderr
    assert "Traceback" not in run.stderr and "did not come up" not in run.stderr, run.stderr
    assert time.monotonic() - started < 30


@pytest.mark.ros
@pytest.mark.parametrize("composed", [False, True], ids=["processes", "composed"])
def test_a_checkpoint_that_cannot_be_written_stops_the_learner_and_the_stack_with_one_line(tmp_path, composed):
    """A folder where the checkpoint's temporary file goes: configure finds the folder fine, the first save fails."""
    folder = tmp_path / "checkpoint"
    (folder / ".checkpoint.pt.tmp").mkdir(parents=True)
    run = subprocess.run([str(EXECUTABLES / "stack"), "--no-rerun", "--iterations", "2",
                          "--checkpoint-dir", str(folder), *(["--composed"] * composed)],
                         env=ros_environment(tmp_path / "log"), capture_output=True, text=True, timeout=120)
    assert run.returncode == 1, run.stdout + run.stderr
    assert f"cannot write the checkpoint in {folder}" in run.stderr, run.stderr
    assert ("a node of the stack's process stopped for a fault" if composed else "stack: learner exited with code 1") \
        in run.stderr and "Traceback" not in run.stderr, run.stderr
    assert sorted(path.name for path in folder.iterdir()) == [".checkpoint.pt.tmp"]


@pytest.mark.ros
def test_on_an_open_map_the_stack_learns_and_says_what_happens_between_collisions(tmp_path):
    """An open 81 x 81 map: the start sees nothing in any heading, and the untrained network calls that event a
    collision. The walk goes on all the same, and a quiet stretch is reported, not silent."""
    params = tmp_path / "stack.yaml"
    params.write_text((ROOT / "config" / "stack.yaml").read_text().replace(
        "    width: 25\n    height: 25\n    obstacle_count: 8\n",
        "    width: 81\n    height: 81\n    obstacle_count: 0\n"))
    run = subprocess.run([str(EXECUTABLES / "stack"), "--no-rerun", "--iterations", "1", "--progress-every", "0.1",
                          "--params-file", str(params), "--checkpoint-dir", str(tmp_path / "checkpoint")],
                         env=ros_environment(tmp_path / "log"), capture_output=True, text=True, timeout=240)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "iteration   1  collisions    3" in run.stdout, run.stdout
    assert "no collision learnt in" in run.stdout and "new safe events" in run.stdout, run.stdout


def test_a_relative_namespace_is_taken_from_the_root_as_ros_takes_it():
    from collision_learner.ros.stack import parse_options
    config = str(ROOT / "config" / "stack.yaml")
    assert parse_options(["--namespace", "uav1", "--params-file", config]).namespace == "/uav1"
    assert parse_options(["--namespace", "/a/b", "--params-file", config]).namespace == "/a/b"


@pytest.mark.parametrize("arguments, message", [
    (["--iterations", "0"], "argument --iterations: expected an integer from 1 to 1000000, got '0'"),
    (["--progress-every", "nan"], "argument --progress-every: expected a number above 0 and at most 86400, got 'nan'"),
    (["--params-file", "/nonexistent.yaml"], "argument --params-file: no such file '/nonexistent.yaml'"),
    (["--record", "."], "argument --record: '.' exists already; bags are never overwritten"),
    (["--no-rerun", "--rerun-spawn"], "not allowed with argument"),
    (["--composed", "--uavs", "2"], "argument --composed: runs one UAV's nodes in this process, not a fleet's"),
    (["--uavs", "65"], "argument --uavs: expected an integer from 1 to 64, got '65'"),
])
def test_bad_stack_options_are_named_before_any_node_starts(arguments, message, capsys):
    from collision_learner.ros.stack import main
    with pytest.raises(SystemExit) as exit_:
        main(arguments)
    assert exit_.value.code == 2
    error = capsys.readouterr().err
    assert message in error and "Traceback" not in error


def test_a_bag_that_is_not_one_is_named(tmp_path):
    from collision_learner.ros.recording import RecordingError
    (tmp_path / "bag").mkdir()
    with pytest.raises(RecordingError, match=f"cannot read the bag {tmp_path / 'bag'}"):
        list(read_bag(tmp_path / "bag"))


def pid_of(*words: str) -> int:
    """The one process whose command line holds every word (a test's own paths make it unique)."""
    found = subprocess.run(["pgrep", "-f", ".*".join(words)], capture_output=True, text=True).stdout.split()
    assert len(found) == 1, found
    return int(found[0])


@pytest.mark.ros
def test_a_watcher_that_dies_is_said_once_and_the_run_goes_on_to_its_table(tmp_path):
    recording = tmp_path / "run.rrd"
    stack = NodeProcess("stack", ros_environment(tmp_path / "log"), options=[
        "--iterations", "3", "--checkpoint-dir", str(tmp_path / "checkpoint"), "--rerun-save", str(recording)])
    try:
        stack.wait_for_output("iteration   1", timeout=60)
        os.kill(pid_of("rerun_viz", str(recording)), signal.SIGKILL)
        assert stack.wait(timeout=120) == 0, stack.output()
    finally:
        stack.stop()
    assert stack.output().count("rerun_viz exited with code -9; the run goes on without it") == 1, stack.output()
    assert "| Accuracy (iter #) |" in stack.output() and "Traceback" not in stack.output(), stack.output()


@pytest.mark.ros
def test_a_learner_shut_down_ends_the_stack_with_its_table_and_a_non_zero_code(tmp_path):
    environment = ros_environment(tmp_path / "log")
    stack = NodeProcess("stack", environment, options=["--iterations", "1000", "--no-rerun", "--checkpoint-dir",
                                                       str(tmp_path / "checkpoint")])
    try:
        stack.wait_for_output("iteration   1", timeout=60)
        for _ in range(20):         # the ros2 command line may not have discovered the learner yet
            said = subprocess.run([ros2_cli(), "lifecycle", "set", "/learner", "shutdown"], env=environment,
                                  capture_output=True, text=True, timeout=60)
            if "Transitioning successful" in said.stdout:
                break
            time.sleep(0.5)
        assert "Transitioning successful" in said.stdout, said.stdout + said.stderr
        assert stack.wait(timeout=60) == 1, stack.output()
    finally:
        stack.stop()
    assert "stack: the learner publishes no status any more (shut down or cleaned up); stopping" in stack.output()
    assert "| Accuracy (iter #) |" in stack.output() and "Traceback" not in stack.output(), stack.output()


@pytest.mark.ros
def test_an_early_ctrl_c_names_no_recording_that_was_not_written(tmp_path):
    recording = tmp_path / "run.rrd"
    stack = NodeProcess("stack", ros_environment(tmp_path / "log"), options=[
        "--iterations", "3", "--checkpoint-dir", str(tmp_path / "checkpoint"), "--rerun-save", str(recording)])
    time.sleep(1.0)
    code = stack.stop()
    assert code in (0, 130) and "Traceback" not in stack.output(), stack.output()
    assert ("the run in Rerun" in stack.output()) == recording.is_file(), stack.output()
