"""A killed recorder's bag: what it flushed is salvaged into a closed bag, nothing else is touched."""

import shutil
import signal
import subprocess
import sys
import textwrap
import time

import pytest

rclpy = pytest.importorskip("rclpy")
from sensor_msgs.msg import Range  # noqa: E402

from collision_learner.ros.recording import RecordingError, read_bag, salvage_bag, salvage_main  # noqa: E402
from ros_processes import NodeProcess, spin_until  # noqa: E402
from uav_grid_sim.ros.interface import BACKLOG  # noqa: E402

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


def test_a_record_node_killed_with_sigkill_leaves_all_but_its_last_second(tmp_path, domain_node):
    environment, node = domain_node
    publisher = node.create_publisher(Range, "range", BACKLOG)
    recorder = NodeProcess("record", environment, "-p", f"path:={tmp_path / 'bag'}")
    try:
        assert spin_until(node, lambda: publisher.get_subscription_count() >= 1), recorder.output()
        for reading in range(20):
            publisher.publish(Range(range=float(reading)))

        def flushed() -> int:
            probe = tmp_path / f"probe-{time.monotonic_ns()}"
            shutil.copytree(tmp_path / "bag", probe / "bag")
            try:
                return salvage_bag(probe / "bag")[1]
            except RecordingError:
                return 0
        assert spin_until(node, lambda: flushed() == 20, timeout=20), recorder.output()
        recorder.process.send_signal(signal.SIGKILL)
        assert recorder.stop() == -signal.SIGKILL
        assert ranges(salvage_bag(tmp_path / "bag")[0]) == [float(r) for r in range(20)]
    finally:
        recorder.stop()
