"""Recorded runs: every topic of the stack in a rosbag2 MCAP bag (``rosbags``, no rosbag2 needed), and the
replay of a bag's ``range``/``odom``/``collision`` through the same labelling the learner runs live.

No rclpy: the ``record`` node hands over the serialized bytes it receives, in the order it receives them.
A bag whose recorder was killed has no index and no metadata.yaml; ``salvage_bag`` copies what it flushed
into a closed bag.
"""

import argparse
import math
import os
import struct
import sys
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import McapReader, ReaderError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from collision_learner.core.labelling import EventLabeller
from collision_learner.core.memory import EventMemory
from collision_learner.ros.step_pairing import StepParts
from uav_collision_common.interface import INTERFACES, TOPICS, split_uav, table_name, uav_prefix
from uav_grid_sim.motion import Pose
from uav_grid_sim.wire import cells_of, message_step, pose_of, ray_step

MCAP_MAGIC = b"\x89MCAP0\r\n"


class RecordingError(ValueError):
    """A bag that cannot be written or read; the message names the path."""


def typestore():
    """Jazzy's standard types and this project's messages, read from their installed .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        folder = Path(get_package_share_directory(INTERFACES)) / "msg"
    except (PackageNotFoundError, OSError):      # OSError: no AMENT_PREFIX_PATH at all
        raise RecordingError(f"{INTERFACES} is not installed here: source colcon_ws/install/setup.bash, or run "
                             f"through scripts/ros-env") from None
    types = {}
    for definition in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(definition.read_text(), f"{INTERFACES}/msg/{definition.stem}"))
    store.register(types)
    return store


def bag_topic(name: str) -> str:
    """A table name as a bag names it: absolute."""
    return name if name.startswith("/") else f"/{name}"


TABLE_NAMES = {bag_topic(name): name for name in TOPICS}


def recorded_name(topic: str):
    """A bag's topic as the table names it (``/range`` -> ``range``; a fleet's ``/uav1/range`` -> ``uav1/range``),
    or None for a topic this stack does not record."""
    name = topic[1:]
    return TABLE_NAMES.get(topic) or (name if table_name(name) != name and table_name(name) in TOPICS else None)


class BagWriter:
    """Writes serialized CDR messages of ``topics`` (names of the interface table, a fleet's under their UAV's
    prefix, ``interface.fleet_topics``; the table's by default) to a new MCAP bag folder ``path``; with
    ``stamped``, the commands as TwistStamped."""

    def __init__(self, path: Path, topics=tuple(TOPICS), stamped: bool = False):
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already: give --record a new folder, bags are never overwritten")
        store = typestore()
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except OSError as error:
            raise RecordingError(f"cannot create the bag {self.path}: {error.strerror}") from None
        self._connections = {name: self._writer.add_connection(bag_topic(name),
                                                               TOPICS[table_name(name)].type_for(stamped),
                                                               typestore=store) for name in topics}

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], stamp_ns, data)

    def flush(self) -> None:
        """Writes what is buffered as a complete MCAP chunk and syncs the file, so a recorder killed after this
        loses only what came later; rosbags has no flush of its own (docs/design-notes.md)."""
        storage = self._writer.storage
        if storage.chunk.bio.tell():
            storage.close_chunk()
        storage.bio.flush()
        os.fsync(storage.bio.fileno())

    def close(self) -> None:
        """Writes the bag's index and metadata.yaml; a bag not closed (the recorder killed) has neither."""
        self._writer.close()


def _unclosed_mcap(path: Path) -> Path:
    """The MCAP file of a bag folder that was never closed, or None if ``path`` does not look like one."""
    files = sorted(path.glob("*.mcap")) if path.is_dir() else []
    return files[0] if len(files) == 1 and not (path / "metadata.yaml").exists() else None


def _complete_records_end(bio) -> int:
    """The file offset after the last whole top-level MCAP record (each is an opcode byte, a little-endian
    uint64 length and that many bytes): a killed writer leaves a partial one after it."""
    size = bio.seek(0, os.SEEK_END)
    offset = len(MCAP_MAGIC)
    while offset + 9 <= size:
        bio.seek(offset + 1)
        (length,) = struct.unpack("<Q", bio.read(8))
        if offset + 9 + length > size:
            break
        offset += 9 + length
    return offset


def salvage_bag(path: Path) -> tuple:
    """Copies every message in the flushed chunks of a bag whose recorder was killed into the new, closed
    bag ``<path>-salvaged`` (the broken one is left as it is); returns that path and the messages copied."""
    path = Path(path)
    source = _unclosed_mcap(path)
    if source is None:
        raise RecordingError(f"{path} is not a bag left unclosed by a killed recorder "
                             f"(expected a folder with one .mcap file and no metadata.yaml)")
    target = path.with_name(path.name + "-salvaged")
    if target.exists():
        raise RecordingError(f"{target} exists already: move it away to salvage {path} again")
    mcap = McapReader(source)
    copied = 0
    try:
        with source.open("rb") as bio:
            if bio.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise RecordingError(f"{source} is not an MCAP file (it does not start with the MCAP magic)")
            mcap.bio = bio
            mcap.data_end = _complete_records_end(bio)
            bio.seek(len(MCAP_MAGIC) + 1)            # the header record's length, after its opcode
            mcap.data_start = len(MCAP_MAGIC) + 9 + struct.unpack("<Q", bio.read(8))[0]
            mcap.meta_scan()
            if not mcap.statistics.message_count:
                raise RecordingError(f"{source} holds no flushed message: its recorder was killed within a second")
            unknown = {c.topic for c in mcap.connections if recorded_name(c.topic) is None}
            if unknown:
                raise RecordingError(f"{path} has topics this stack does not record: {', '.join(sorted(unknown))}")
            bag = BagWriter(target, sorted({recorded_name(c.topic) for c in mcap.connections}))
            try:
                for connection, stamp_ns, data in mcap.messages_scan(mcap.connections):
                    bag.write(recorded_name(connection.topic), stamp_ns, data)
                    copied += 1
            finally:
                bag.close()
    except (ReaderError, OSError, struct.error) as error:
        raise RecordingError(f"cannot salvage {source}: {error}") from None
    return target, copied


def salvage_main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="salvage_bag", description=(
        "Copy what a killed record node flushed (all but its last second) into the closed bag PATH-salvaged, "
        "which rosbags reads and rerun mcap convert opens."))
    parser.add_argument("path", type=Path, help="the bag folder the killed recorder left")
    options = parser.parse_args(argv)
    try:
        target, copied = salvage_bag(options.path)
    except RecordingError as error:
        print(f"salvage_bag: {error}", file=sys.stderr)
        return 2
    print(f"{copied} messages of {options.path} salvaged into {target}")
    return 0


def read_bag(path: Path):
    """Yields (topic as the interface table names it, ``recorded_name``, receive time ns, message) in the order
    they were recorded."""
    if _unclosed_mcap(Path(path)) is not None:
        raise RecordingError(f"the bag {path} was never closed (its recorder was killed): "
                             f"salvage_bag {path} copies what it flushed into a closed bag")
    store = typestore()
    try:
        with Reader(Path(path)) as reader:
            for connection, stamp_ns, data in reader.messages():
                yield (recorded_name(connection.topic) or connection.topic, stamp_ns,
                       store.deserialize_cdr(data, connection.msgtype))
    except Exception as error:      # rosbags raises its own ReaderError and OSError kinds
        if isinstance(error, RecordingError):
            raise
        raise RecordingError(f"cannot read the bag {path}: {error}") from None


STEPPED = ("range", "odom", "collision", "veto")      # the topics a replay reads, each message of one step


def in_step_order(path: Path) -> list:
    """The bag's ``STEPPED`` messages as (UAV prefix, name, message), in the order of their steps (a UAV's steps
    only grow) and in bag order within one step. The recorder writes messages as they arrive, and a collision may
    arrive after the next run's first reading or veto, which would give that reading to the run before."""
    stepped = []
    for topic, _, message in read_bag(path):
        prefix, name = split_uav(topic)
        if name in STEPPED:
            step = message.step if name in ("collision", "veto") else message_step(message)
            stepped.append((step, len(stepped), prefix, name, message))
    return [(prefix, name, message) for _, _, prefix, name, message in sorted(stepped, key=lambda s: s[:2])]


def run_speeds(stepped: list, uav: str = "") -> list:
    """The speed of each stretch between two collisions of the UAV with prefix ``uav`` in ``stepped``
    (``in_step_order``), from the learner's ``veto`` in it (the last one); None where none was recorded. The
    learner's speed changes only after a collision, so a resumed learner's runs come out right even where the first
    vetoes of the run were not recorded."""
    speeds = [None]
    for prefix, name, message in stepped:
        if prefix == uav and name == "collision":
            speeds.append(None)
        elif prefix == uav and name == "veto":
            speeds[-1] = message.speed
    return speeds


def replay_memory(path: Path, window_length: int, cell_size: float = 1.0, uavs: int = 1) -> EventMemory:
    """The memory a learner builds from the bag's ``range``, ``odom`` and ``collision`` (of each of a fleet's
    ``uavs``), in the order of their steps (``in_step_order``), through the learner's labelling, with the speed
    the learner itself used (its ``veto``). A bag whose readings were taken with another cell size, or that holds
    no veto, is a RecordingError. A fleet's learner stores in rounds, not in step order: the same events and
    labels, in another order."""
    prefixes = [uav_prefix(index, uavs) for index in range(uavs)]
    stepped = in_step_order(path)
    speeds = {prefix: run_speeds(stepped, prefix) for prefix in prefixes}
    if not any(any(runs) for runs in speeds.values()):
        raise RecordingError(f"the bag {path} holds no veto: the speed of its runs is unknown (was the learner "
                             f"running, and recorded?)")
    memory = EventMemory()
    labellers = {prefix: EventLabeller(window_length, memory) for prefix in prefixes}
    halves = {prefix: StepParts() for prefix in prefixes}
    stretches = dict.fromkeys(prefixes, 0)
    for prefix, name, message in stepped:
        if prefix not in labellers:
            continue
        if name == "collision":
            labellers[prefix].collision(message.step, Pose(message.x, message.y, message.heading), message.speed)
            stretches[prefix] += 1
        elif name in ("range", "odom"):
            half = {"reading": message} if name == "range" else {"odometry": message}
            for number, (reading,), odom in halves[prefix].add(message_step(message), **half):
                pose = pose_of(odom, cell_size)
                check_cell_size(path, reading, pose.heading, cell_size)
                speed = speeds[prefix][stretches[prefix]]
                if speed is not None:
                    labellers[prefix].step(number, (cells_of(reading, pose.heading, cell_size),), pose, speed)
    return memory


def check_cell_size(path: Path, reading, heading: int, cell_size: float) -> None:
    """A Range from grid_sim has a min_range of one cell along its heading."""
    recorded = reading.min_range / ray_step(heading, 1.0)
    if not math.isclose(recorded, cell_size, rel_tol=1e-4):
        raise RecordingError(f"the bag {path} was recorded with cells of {recorded:g} m, not the cell_size "
                             f"{cell_size:g} asked for")
