"""``record``: every topic of the stack into a rosbag2 MCAP bag, for users without rosbag2.

Subscribes every topic of the interface table (``uav_collision_common.interface.TOPICS``) and writes each message's
serialized bytes as received, logged at its receive time on the system clock, as ``ros2 bag record`` does (the
messages keep their simulated stamps). Parameter ``path``: the bag folder to create (it
must not exist); ``uavs`` > 1: a fleet's, each UAV's topics under ``uav<i>/``. The bag is closed (index and
metadata.yaml written) on exit; ``rosbags`` reads it back, and ``rerun mcap convert`` turns it into a Rerun
recording. It is flushed every second, so the bag of a killed
recorder still holds all but its last second, which ``salvage_bag`` copies into a closed bag.
"""

import sys
import time

from collision_learner.ros.recording import BagWriter
from uav_collision_common.diagnostics import OK, report_diagnostics
from uav_collision_common.endpoints import available, steady_timer, subscription
from uav_collision_common.interface import UAVS, fleet_topics, split_uav, table_name
from uav_collision_common.node_runner import run_node
from uav_collision_common.parameters import declare
from uav_collision_common.sink import SinkNode
from uav_grid_sim.settings import Setting
from uav_grid_sim.wire import USE_STAMPED

PATH = Setting("path", "", "folder of the rosbag2 MCAP bag to create; must not exist")
FLUSH_SECONDS = 1.0       # a kill -9 loses at most this much of the run (salvage_bag copies the rest)


class RecordNode(SinkNode):
    def __init__(self):
        super().__init__("record")
        path = declare(self, PATH)
        if not path:
            raise ValueError("record: set path to the bag folder to create, e.g. -p path:=runs/run1")
        uavs, stamped = declare(self, UAVS), declare(self, USE_STAMPED)
        topics = [name for name in fleet_topics(uavs) if available(table_name(name))]
        self.bag = BagWriter(path, topics, stamped)
        self._logged_at = 0
        for topic in topics:
            prefix, name = split_uav(topic)
            subscription(self, name, self._writer_of(topic), catch_up=True, raw=True, uav=prefix, stamped=stamped)
        steady_timer(self, FLUSH_SECONDS, self.bag.flush)
        report_diagnostics(self, lambda: (OK, f"recording to {path}", {"topics": len(topics)}))
        self.get_logger().info(f"recording {', '.join(topics)} to {path}")

    def _writer_of(self, topic: str):
        return lambda data: self.bag.write(topic, self._receive_time(), data)

    def _receive_time(self) -> int:
        """System-clock nanoseconds, strictly increasing: a bag is read back in the order of these times, and on
        simulated time, which stands still while the world waits, a training phase's messages would all tie and
        come back in any order."""
        self._logged_at = max(time.time_ns(), self._logged_at + 1)
        return self._logged_at

    def destroy_node(self) -> None:
        self.bag.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node("record", RecordNode, args)


if __name__ == "__main__":
    sys.exit(main())
