"""A killed recorder's bag: what it flushed is salvaged into a closed bag, nothing else is touched."""

import math
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest

rclpy = pytest.importorskip("rclpy")
from nav_msgs.msg import Odometry  # noqa: E402
from sensor_msgs.msg import Range  # noqa: E402

from collision_learner.ros.recording import RecordingError, read_bag, salvage_bag, salvage_main  # noqa: E402
from ros_processes import NodeProcess, call_service, spin_until  # noqa: E402
from uav_collision_common.interface import BACKLOG  # noqa: E402

WRITER = textwrap.dedent("""
    import sys, time
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Range
    from collision_learner.ros.recording import BagWriter
    bag, stamp = BagWriter(sys.argv[1]), 0
    for count in (int(sys.argv[2]), int(sys.argv[3])):
        for reading in range(count):
            stamp += 1
            bag.write("range", stamp, serialize_message(Range(range=float(reading))))
        bag.flush()
        print(bag._writer.storage.bio.tell(), flush=True)
    for reading in range(5):           # never flushed: lost with the process
        bag.write("range", stamp + 1 + reading, serialize_message(Range(range=-1.0)))
    time.sleep(60)
""")


def killed_writer(path, first: int, second: int) -> list:
    """A process that writes ``first`` readings, flushes, ``second`` more, flushes, writes 5 more and is killed
    with SIGKILL; returns the file size after each flush."""
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(path), str(first), str(second)],
                              stdout=subprocess.PIPE, text=True)
    sizes = [int(writer.stdout.readline()) for _ in range(2)]
    writer.send_signal(signal.SIGKILL)
    writer.wait()
    return sizes


def ranges(path) -> list:
    return [message.range for topic, _, message in read_bag(path) if topic == "range"]


WARM_UP = {"range": Range(range=-1.0), "odom": Odometry(child_frame_id="warm-up")}


def flushed(bag) -> list:
    """The messages of a running recorder's bag flushed so far (a copy salvaged; the bag is left as it is)."""
    probe = bag.parent / f"probe-{time.monotonic_ns()}"
    try:
        shutil.copytree(bag, probe / "bag")
        return list(read_bag(salvage_bag(probe / "bag")[0]))
    except (FileNotFoundError, RecordingError):          # not yet made, or nothing flushed yet
        return []


def until_recorded(node, publishers: dict, bag) -> None:
    """A warm-up message on each of ``publishers``' topics, again until the recorder's bag holds one of each: a
    reader that matches a publisher after its first messages never gets them, so a test's own messages wait for
    both ends to have matched (``warm`` drops the warm-up messages from what was recorded)."""
    def recorded() -> bool:
        return set(publishers) <= {topic for topic, _, _ in flushed(bag)}
    deadline = time.monotonic() + 30
    while not recorded():
        assert time.monotonic() < deadline, "the recorder never recorded the warm-up messages"
        for name, publisher in publishers.items():
            publisher.publish(WARM_UP[name])
        spin_until(node, lambda: False, timeout=0.5)


def readings(messages) -> list:
    """The range readings among ``read_bag``'s messages, without the warm-up ones."""
    return [message.range for topic, _, message in warm(messages) if topic == "range"]


def warm(messages) -> list:
    """``read_bag``'s (topic, time, message) without ``until_recorded``'s warm-up messages."""
    return [(topic, time_ns, message) for topic, time_ns, message in messages
            if not (topic == "range" and message.range == WARM_UP["range"].range)
            and not (topic == "odom" and message.child_frame_id == WARM_UP["odom"].child_frame_id)]


def test_salvage_copies_every_flushed_message_of_a_killed_writer(tmp_path):
    killed_writer(tmp_path / "bag", 40, 30)
    with pytest.raises(RecordingError, match="never closed .* salvage_bag"):
        ranges(tmp_path / "bag")
    target, copied = salvage_bag(tmp_path / "bag")
    assert target == tmp_path / "bag-salvaged" and copied == 70
    assert ranges(target) == [float(r) for r in range(40)] + [float(r) for r in range(30)]
    with pytest.raises(RecordingError, match="bag-salvaged exists already"):
        salvage_bag(tmp_path / "bag")
    with pytest.raises(RecordingError, match="is not a bag left unclosed"):
        salvage_bag(target)


def test_salvage_stops_before_a_record_cut_short(tmp_path):
    sizes = killed_writer(tmp_path / "bag", 40, 30)
    mcap = tmp_path / "bag" / "bag.mcap"
    with mcap.open("r+b") as file:
        file.truncate(sizes[0] + 10)             # killed while writing the second chunk
    _, copied = salvage_bag(tmp_path / "bag")
    assert copied == 40


def test_salvage_bag_names_a_bad_path_without_a_traceback(tmp_path, capsys):
    assert salvage_main([str(tmp_path / "missing")]) == 2
    error = capsys.readouterr().err
    assert f"salvage_bag: {tmp_path / 'missing'} is not a bag left unclosed" in error and "Traceback" not in error
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "bag.mcap").write_bytes(b"not an mcap file at all")
    assert salvage_main([str(tmp_path / "bag")]) == 2
    assert "bag.mcap is not an MCAP file" in capsys.readouterr().err
    assert not (tmp_path / "bag-salvaged").exists()


@pytest.mark.ros
def test_a_record_node_killed_with_sigkill_leaves_all_but_its_last_second(tmp_path, domain_node):
    environment, node = domain_node
    publisher = node.create_publisher(Range, "range", BACKLOG)
    recorder = NodeProcess("record", environment, "-p", f"path:={tmp_path / 'bag'}")
    try:
        until_recorded(node, {"range": publisher}, tmp_path / "bag")
        for reading in range(20):
            publisher.publish(Range(range=float(reading)))
        assert spin_until(node, lambda: len(readings(flushed(tmp_path / "bag"))) == 20, timeout=20), \
            recorder.output()
        recorder.process.send_signal(signal.SIGKILL)
        assert recorder.stop() == -signal.SIGKILL
        assert readings(read_bag(salvage_bag(tmp_path / "bag")[0])) == [float(r) for r in range(20)]
    finally:
        recorder.stop()


@pytest.mark.ros
def test_a_recorder_stopped_far_behind_the_run_takes_in_what_had_arrived_first(tmp_path, domain_node):
    """The stack stops the recorder (and the viewer) last, when nothing more is published: what has arrived by
    then, however far behind the recorder is, goes into the bag before it stops (``SinkNode.drain``). Here the
    recorder is frozen (SIGSTOP, as a process starved of CPU) while a burst comes, and the stop is waiting for it
    when it wakes."""
    environment, node = domain_node
    publishers = {name: node.create_publisher(kind, name, BACKLOG) for name, kind in (("range", Range),
                                                                                      ("odom", Odometry))}
    recorder = NodeProcess("record", environment, "-p", f"path:={tmp_path / 'bag'}")
    burst = 100
    try:
        until_recorded(node, publishers, tmp_path / "bag")
        recorder.process.send_signal(signal.SIGSTOP)
        for reading in range(burst):
            publishers["range"].publish(Range(range=float(reading)))
            publishers["odom"].publish(Odometry(child_frame_id=str(reading)))
        recorder.process.send_signal(signal.SIGINT)
        recorder.process.send_signal(signal.SIGCONT)
        assert recorder.wait() == 0, recorder.output()
    finally:
        recorder.stop()
    recorded = warm(read_bag(tmp_path / "bag"))
    assert [message.range for topic, _, message in recorded if topic == "range"] == list(map(float, range(burst)))
    assert [message.child_frame_id for topic, _, message in recorded if topic == "odom"] == list(map(str, range(burst)))


@pytest.mark.ros
def test_a_sink_stopping_takes_what_its_subscriptions_hold_though_no_event_came(domain_node):
    """The viewer and the recorder, at their stop, take every message still queued, in the order it arrived:
    here an executor that never dispatches this node's events stands for one that missed them."""
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from uav_collision_common.sink import SinkNode
    _, node = domain_node
    sink, got = SinkNode("sink"), []
    for topic in ("a", "b"):
        sink.create_subscription(String, topic, lambda message, topic=topic: got.append((topic, message.data)), 10)
    publishers = {topic: node.create_publisher(String, topic, 10) for topic in ("a", "b")}
    assert spin_until(node, lambda: all(p.get_subscription_count() == 1 for p in publishers.values()))
    sent = []
    for index in range(3):
        for topic in ("b", "a"):
            publishers[topic].publish(String(data=f"{topic}{index}"))
            sent.append((topic, f"{topic}{index}"))
            time.sleep(0.01)
    time.sleep(0.5)
    sink.drain(SingleThreadedExecutor())
    assert got == sent
    sink.destroy_node()


@pytest.mark.ros
def test_a_node_s_last_messages_reach_a_recorder_that_lags_behind_when_the_node_stops(tmp_path, domain_node):
    """A recorder frozen (SIGSTOP, as a process starved of CPU) while grid_sim steps and then stops: grid_sim waits
    for the recorder's acknowledgement before it ends (``delivery``), so the bag holds every step. Without that
    wait Fast DDS dropped every message the recorder had not read when grid_sim's process ended."""
    from geometry_msgs.msg import Twist
    from uav_collision_msgs.srv import Reset

    from uav_grid_sim.motion import Action
    from uav_grid_sim.wire import Command, fill_twist, message_step
    environment, node = domain_node
    seen = []
    node.create_subscription(Odometry, "odom", lambda odom: seen.append(message_step(odom)), BACKLOG)
    commands = node.create_publisher(Twist, "cmd_vel", BACKLOG)
    recorder = NodeProcess("record", environment, "-p", f"path:={tmp_path / 'bag'}")
    sim = NodeProcess("grid_sim", environment, "-p", "repeat_after:=0.0")
    try:
        reset = node.create_client(Reset, "reset")
        while not seen:                                       # the start's state, once grid_sim has matched
            call_service(node, reset, Reset.Request())
            spin_until(node, lambda: seen and commands.get_subscription_count() == 1, timeout=1)
        def turn() -> None:                                   # in place: never a collision
            before = seen[-1]
            commands.publish(fill_twist(Twist(), Command(Action.ROTATE_LEFT), 1.0))
            assert spin_until(node, lambda: seen[-1] > before, timeout=5), sim.output()
        deadline = time.monotonic() + 30
        while "odom" not in {topic for topic, _, _ in flushed(tmp_path / "bag")}:
            assert time.monotonic() < deadline, recorder.output()
            turn()
            spin_until(node, lambda: False, timeout=0.5)
        recorder.process.send_signal(signal.SIGSTOP)
        for _ in range(20):
            turn()
        sim.process.send_signal(signal.SIGTERM)
        time.sleep(0.3)
        recorder.process.send_signal(signal.SIGCONT)
        assert sim.wait() == 0, sim.output()
        assert recorder.stop() == 0, recorder.output()
    finally:
        recorder.process.send_signal(signal.SIGCONT)
        sim.stop()
        recorder.stop()
    recorded = [message_step(message) for topic, _, message in read_bag(tmp_path / "bag") if topic == "odom"]
    assert recorded[-20:] == seen[-20:], (recorded, seen)


@pytest.mark.ros
def test_record_keeps_the_order_of_arrival_while_simulated_time_stands_still(tmp_path, domain_node):
    """Every node is on simulated time, and no /clock ticks here: the bag's times still follow arrival, so it
    reads back in the order the messages came (the learner's replay depends on it)."""
    environment, node = domain_node
    publishers = {name: node.create_publisher(kind, name, BACKLOG) for name, kind in (("range", Range),
                                                                                      ("odom", Odometry))}
    recorder = NodeProcess("record", environment, "-p", f"path:={tmp_path / 'bag'}")
    try:
        until_recorded(node, publishers, tmp_path / "bag")
        for reading in range(30):
            publishers["range" if reading % 2 else "odom"].publish(Range(range=float(reading)) if reading % 2
                                                                   else Odometry(child_frame_id=str(reading)))
            spin_until(node, lambda: False, timeout=0.01)
        spin_until(node, lambda: False, timeout=1.5)
    finally:
        assert recorder.stop() == 0, recorder.output()
    recorded = [(topic, time_ns, message) for topic, time_ns, message in warm(read_bag(tmp_path / "bag"))
                if topic in ("range", "odom")]
    times = [time_ns for _, time_ns, _ in recorded]
    assert all(earlier < later for earlier, later in zip(times, times[1:])) and times[0] > 10**18, times[:5]
    assert [message.range for topic, _, message in recorded if topic == "range"] == list(map(float, range(1, 30, 2)))
    assert [message.child_frame_id for topic, _, message in recorded if topic == "odom"] == \
        list(map(str, range(0, 30, 2)))


def write_run(path, speed: int, actions: list, cell_size: float = 1.0, first_veto: int = 0,
              overtaken_at: int = None):
    """A bag of one run of the core world at ``speed`` (a resumed learner's run need not start at 1): the
    readings, odometry and vetoes grid_sim and the learner publish (those before step ``first_veto`` not
    recorded: a recorder the learner had not yet matched), and the run's collision if it has one; with
    ``overtaken_at``, the next run's first reading and veto (at that speed) arrive before the collision. Returns the
    events a forward move labelled, in order, with their labels."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from uav_collision_msgs.msg import CollisionEvent, SafetyVeto

    from collision_learner.ros.recording import BagWriter
    from uav_grid_sim.grid import generate_map
    from uav_grid_sim.motion import Action
    from uav_grid_sim.runs import ReadingWindow
    from uav_grid_sim.wire import range_limits, range_metres, step_stamp
    from uav_grid_sim.world import World
    world, bag, window, labelled = World(generate_map(seed=0), speed=speed), BagWriter(path), ReadingWindow(3), []

    def publish(step, speed=speed):
        pose, stamp = world.pose, step_stamp(step)
        low, high = range_limits(pose.heading, cell_size, world.max_range)
        reading = Range(range=range_metres(world.reading, pose.heading, cell_size, world.max_range),
                        min_range=low, max_range=high)
        reading.header.stamp.sec, reading.header.stamp.nanosec = stamp
        odom = Odometry()
        odom.header.stamp = reading.header.stamp
        odom.pose.pose.position.x, odom.pose.pose.position.y = (pose.x + 0.5) * cell_size, (pose.y + 0.5) * cell_size
        odom.pose.pose.orientation.z, odom.pose.pose.orientation.w = (math.sin(pose.heading * math.pi / 8),
                                                                      math.cos(pose.heading * math.pi / 8))
        for topic, message in (("range", reading), ("odom", odom), ("veto", SafetyVeto(step=step, speed=speed))):
            if topic != "veto" or step >= first_veto:
                bag.write(topic, step, serialize_message(message))
        window.push(world.readings)

    step = 1
    publish(step)
    for action in actions:
        event = window.event(speed) if window.full else None
        result = world.step(action)
        step += 1
        if action == Action.FORWARD and event is not None:
            labelled.append((event, int(result.collided)))
        if result.collided:
            collision = serialize_message(CollisionEvent(step=step, x=result.pose.x, y=result.pose.y,
                                                         heading=result.pose.heading, speed=speed))
            if overtaken_at is not None:
                world.reset()
                world.set_speed(overtaken_at)
                publish(step + 1, overtaken_at)
            bag.write("collision", step + 2 * (overtaken_at is not None), collision)
            break
        publish(step)
    bag.close()
    return labelled


def test_replay_takes_each_run_s_speed_from_the_bag_and_checks_the_cell_size(tmp_path):
    from collision_learner.ros.recording import replay_memory
    from uav_grid_sim.motion import Action
    actions = [Action.ROTATE_LEFT] * 8 + [Action.FORWARD] * 3 + [Action.ROTATE_LEFT] + [Action.FORWARD] * 20
    labelled = write_run(tmp_path / "bag", speed=2, actions=actions, first_veto=11)
    assert labelled and labelled[-1][1] == 1          # safe moves, then the collision, all at speed 2
    events, labels = replay_memory(tmp_path / "bag", window_length=3).arrays()
    assert [(tuple(e), label) for e, label in zip(events.tolist(), labels.tolist())] == labelled
    with pytest.raises(RecordingError, match="was recorded with cells of 1 m, not the cell_size 2"):
        replay_memory(tmp_path / "bag", window_length=3, cell_size=2.0)


def test_replay_gives_a_collision_to_its_own_run_though_the_next_run_s_first_reading_came_before_it(tmp_path):
    """The recorder writes messages as they arrive; a collision of one topic may come after the reset's reading
    and veto of others (likely what failed the lockstep stack's test once, under load)."""
    from collision_learner.ros.recording import replay_memory
    from uav_grid_sim.motion import Action
    actions = [Action.ROTATE_LEFT] * 8 + [Action.FORWARD] * 20
    labelled = write_run(tmp_path / "bag", speed=2, actions=actions, overtaken_at=3)
    assert labelled and labelled[-1][1] == 1
    events, labels = replay_memory(tmp_path / "bag", window_length=3).arrays()
    assert [(tuple(e), label) for e, label in zip(events.tolist(), labels.tolist())] == labelled
