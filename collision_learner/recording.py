"""Recorded runs: every topic of the stack in a rosbag2 MCAP bag (``rosbags``, no rosbag2 needed), and the
replay of a bag's ``range``/``odom``/``collision`` through the same labelling the learner runs live.

No rclpy: the ``record`` node hands over the serialized bytes it receives, in the order it receives them.
"""

from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore, get_types_from_msg

from collision_learner.labelling import EventLabeller
from collision_learner.memory import EventMemory
from collision_learner.schedule import speed_for_run
from uav_grid_sim.commands import StepHalves, cells_of, message_step, pose_of

INTERFACES = "uav_collision_msgs"
TOPICS = {           # the stack's topics (relative names, as the nodes use them) and their types
    "map": "nav_msgs/msg/OccupancyGrid",
    "range": "sensor_msgs/msg/Range",
    "odom": "nav_msgs/msg/Odometry",
    "cmd_vel": "geometry_msgs/msg/Twist",
    "collision": f"{INTERFACES}/msg/CollisionEvent",
    "veto": f"{INTERFACES}/msg/SafetyVeto",
    "learner/status": f"{INTERFACES}/msg/LearnerStatus",
}


class RecordingError(ValueError):
    """A bag that cannot be written or read; the message names the path."""


def typestore():
    """Jazzy's standard types and this project's messages, read from their installed .msg files."""
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        folder = Path(get_package_share_directory(INTERFACES)) / "msg"
    except PackageNotFoundError:
        raise RecordingError(f"{INTERFACES} is not installed: source colcon_ws/install/setup.bash") from None
    types = {}
    for definition in sorted(folder.glob("*.msg")):
        types.update(get_types_from_msg(definition.read_text(), f"{INTERFACES}/msg/{definition.stem}"))
    store.register(types)
    return store


class BagWriter:
    """Writes serialized CDR messages of ``TOPICS`` to a new MCAP bag folder ``path``."""

    def __init__(self, path: Path):
        self.path = Path(path)
        if self.path.exists():
            raise RecordingError(f"{self.path} exists already: give --record a new folder, bags are never overwritten")
        store = typestore()
        self._writer = Writer(self.path, version=8, storage_plugin=StoragePlugin.MCAP)
        try:
            self._writer.open()
        except OSError as error:
            raise RecordingError(f"cannot create the bag {self.path}: {error.strerror}") from None
        self._connections = {topic: self._writer.add_connection(f"/{topic}", msgtype, typestore=store)
                             for topic, msgtype in TOPICS.items()}

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], stamp_ns, data)

    def close(self) -> None:
        """Writes the bag's index and metadata.yaml; a bag not closed (the recorder killed) has neither."""
        self._writer.close()


def read_bag(path: Path):
    """Yields (topic without the leading /, receive time ns, message) in the order they were recorded."""
    store = typestore()
    try:
        with Reader(Path(path)) as reader:
            for connection, stamp_ns, data in reader.messages():
                yield connection.topic.lstrip("/"), stamp_ns, store.deserialize_cdr(data, connection.msgtype)
    except Exception as error:      # rosbags raises its own ReaderError and OSError kinds
        if isinstance(error, RecordingError):
            raise
        raise RecordingError(f"cannot read the bag {path}: {error}") from None


def replay_memory(path: Path, window_length: int, cell_size: float = 1.0) -> EventMemory:
    """The memory a learner builds from the bag's ``range``, ``odom`` and ``collision``, in bag order; the
    speed follows the collisions learnt, as the learner's schedule does."""
    memory = EventMemory()
    labeller, halves, learnt = EventLabeller(window_length, memory), StepHalves(), 0
    for topic, _, message in read_bag(path):
        if topic == "collision":
            learnt += labeller.collision(message.step) is not None
        elif topic in ("range", "odom"):
            half = {"reading": message} if topic == "range" else {"odometry": message}
            for number, reading, odom in halves.add(message_step(message), **half):
                labeller.step(number, cells_of(reading, cell_size), pose_of(odom, cell_size), speed_for_run(learnt))
    return memory
