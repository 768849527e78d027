"""``record``: every topic of the stack into a rosbag2 MCAP bag, for users without rosbag2.

Subscribes the topics of ``collision_learner.recording.TOPICS`` and writes each message's serialized bytes
as received, stamped with the receive time. Parameter ``path``: the bag folder to create (it must not
exist). The bag is closed (index and metadata.yaml written) on exit; ``rosbags`` reads it back, and
``rerun mcap convert`` turns it into a Rerun recording. It is flushed every second, so the bag of a killed
recorder still holds all but its last second, which ``salvage_bag`` copies into a closed bag.
"""

import importlib
import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from collision_learner.recording import TOPICS, BagWriter
from uav_grid_sim.node_main import BACKLOG, latched_qos, run_node

LATCHED = ("map", "learner/status")
FLUSH_SECONDS = 1.0       # a kill -9 loses at most this much of the run (salvage_bag copies the rest)


def message_class(msgtype: str):
    """``sensor_msgs/msg/Range`` -> sensor_msgs.msg.Range"""
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


class RecordNode(Node):
    def __init__(self):
        super().__init__("record")
        path = self.declare_parameter("path", "", ParameterDescriptor(
            description="folder of the rosbag2 MCAP bag to create; must not exist")).value
        if not path:
            raise ValueError("record: set path to the bag folder to create, e.g. -p path:=runs/run1")
        self.bag = BagWriter(path)
        for topic, msgtype in TOPICS.items():
            qos = latched_qos(10) if topic in LATCHED else BACKLOG
            self.create_subscription(message_class(msgtype), topic, self._writer_of(topic), qos, raw=True)
        self.create_timer(FLUSH_SECONDS, self.bag.flush)
        self.get_logger().info(f"recording {', '.join(TOPICS)} to {path}")

    def _writer_of(self, topic: str):
        return lambda data: self.bag.write(topic, self.get_clock().now().nanoseconds, data)

    def destroy_node(self) -> None:
        self.bag.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node("record", RecordNode, args)


if __name__ == "__main__":
    sys.exit(main())
