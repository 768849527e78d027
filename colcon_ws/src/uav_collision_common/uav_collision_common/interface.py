"""The stack's ROS interface in one table: every topic and service, its type, its QoS, which node serves or
publishes it and which nodes use it. The nodes create their endpoints from it (``endpoints.publisher`` and
``subscription``), the recorder records its topics, and docs/node_graph.svg is drawn from it.

Plain data, no ROS import: the table is read by the docs and tests without a ROS environment.
"""

import re
from dataclasses import dataclass

from uav_grid_sim.settings import Setting

# Messages a watcher (viewer, recorder) may lag behind on a topic; the walk never waits for it. Both ends need
# it: a reliable keep-last publisher overwrites what a lagging reader has not yet acknowledged.
BACKLOG = 1000
INTERFACES = "uav_collision_msgs"


@dataclass(frozen=True)
class Topic:
    name: str                    # relative, so a namespace moves the whole stack ("/" first: global by ROS custom)
    type: str                    # package/msg/Name
    publishers: tuple            # node names
    subscribers: tuple
    latched: int = 0             # > 0: transient local, a late subscriber gets the last this many messages
    private: bool = False        # "<node>/<topic>": the publisher's own name, ~/<topic>, so renaming it moves it
    what: str = ""
    stamped: str = ""            # the type with a header, for nodes whose use_stamped is true
    when: str = ""               # published only then (empty: always)

    @property
    def depth(self) -> int:
        return self.latched or BACKLOG

    def type_for(self, stamped: bool) -> str:
        return self.stamped if stamped and self.stamped else self.type


@dataclass(frozen=True)
class Service:
    name: str
    type: str                    # package/srv/Name
    servers: tuple
    clients: tuple
    private: bool = False        # "<node>/<service>": the server's own name, ~/<service>
    what: str = ""


UAVS = Setting("uavs", 1, "UAVs of the stack: 1, the UAV's topics beside this node's (range, veto, reset, ...); "
               "N > 1, a fleet, UAV i's in the namespace uav<i> below this node's (uav0/range, ...)", low=1, high=64)


def uav_prefix(index: int, uavs: int) -> str:
    """Where UAV ``index``'s topics and services are, relative to the learner: a lone UAV's beside it
    (``range``), a fleet's each in its own namespace below it (``uav0/range``, ``uav1/range``, ...)."""
    return "" if uavs == 1 else f"uav{index}/"


def fleet_topics(uavs: int) -> list:
    """Every topic of the table as a fleet of ``uavs`` names it: each UAV's own under its prefix, the
    learner's private ones and the global ones once."""
    return [name if topic.private or name.startswith("/") else uav_prefix(index, uavs) + name
            for name, topic in TOPICS.items() for index in range(1 if topic.private or name.startswith("/") else uavs)]


def split_uav(name: str) -> tuple:
    """A fleet's topic as (its UAV's prefix, the table's name): ``uav1/range`` -> (``uav1/``, ``range``);
    (``""``, the name) for one that belongs to no UAV."""
    prefix, table = re.fullmatch(r"(uav[0-9]+/)?(.*)", name).groups()
    return prefix or "", table


def table_name(name: str) -> str:
    """The table's name of a fleet's topic: ``uav1/range`` -> ``range``."""
    return split_uav(name)[1]


def own_name(name: str) -> str:
    """What the owner of a private name calls it: ``learner/status`` -> ``~/status``."""
    return "~/" + name.split("/", 1)[1]


WATCHERS = ("rerun_viz", "record")
STAMPED_TWIST = "geometry_msgs/msg/TwistStamped"
DIAGNOSED = ("grid_sim", "learner", "random_walk", "safety_filter", "rerun_viz", "record", "teleop_key")

TOPICS = {topic.name: topic for topic in (
    Topic("map", "nav_msgs/msg/OccupancyGrid", ("grid_sim",), ("safety_filter", *WATCHERS), latched=1,
          what="the static map: 100 obstacle, 0 free; its resolution is the cell size"),
    Topic("range", "sensor_msgs/msg/Range", ("grid_sim",), ("learner", "random_walk", "safety_filter", *WATCHERS),
          what="the forward reading of every step; each further sensor's on range_left_45, range_right_90, "
               "range_back, ... (grid_sim's sensors), read by the learner and rerun_viz"),
    Topic("movers", "visualization_msgs/msg/MarkerArray", ("grid_sim",), ("rerun_viz", "record"),
          what="the moving obstacles at every step, a cube each (for RViz and Foxglove too)",
          when="in a world with movers"),
    Topic("occupancy", "nav_msgs/msg/OccupancyGrid", ("grid_sim",), ("record",),
          what="the map with the movers where they are, at every step", when="in a world with movers"),
    Topic("odom", "nav_msgs/msg/Odometry", ("grid_sim",), ("learner", *WATCHERS),
          what="the pose of every step"),
    Topic("collision", f"{INTERFACES}/msg/CollisionEvent", ("grid_sim",), ("learner", "random_walk", *WATCHERS),
          what="a forward move that hit an obstacle or the edge"),
    Topic("veto", f"{INTERFACES}/msg/SafetyVeto", ("learner",),
          ("random_walk", "safety_filter", "teleop_key", *WATCHERS),
          what="the learner's answer to each reading: may the UAV move forward?"),
    Topic("learner/status", f"{INTERFACES}/msg/LearnerStatus", ("learner",),
          ("random_walk", *WATCHERS, "stack"), latched=10, private=True,
          what="phase, counts and test-set metrics"),
    Topic("cmd_vel", "geometry_msgs/msg/Twist", ("random_walk", "safety_filter"), ("grid_sim", "record"),
          what="one discrete action per message", stamped=STAMPED_TWIST),
    Topic("cmd_vel_in", "geometry_msgs/msg/Twist", ("teleop_key",), ("safety_filter", "record"),
          what="any controller's commands, for the safety filter to pass or drop", stamped=STAMPED_TWIST),
    Topic("safety_filter/state", f"{INTERFACES}/msg/SafetyFilterState", ("safety_filter",), ("teleop_key", "record"),
          private=True, what="what the filter did with the last command, and why"),
    Topic("/clock", "rosgraph_msgs/msg/Clock", ("grid_sim",), (),
          what="simulated time: the stamp of the last step, for use_sim_time"),
    Topic("/tf", "tf2_msgs/msg/TFMessage", ("grid_sim",), (), what="odom -> base_link at every step"),
    Topic("/tf_static", "tf2_msgs/msg/TFMessage", ("grid_sim",), (), latched=1,
          what="map -> odom, and base_link -> range_sensor and each further sensor's frame (range_sensor_left_45, "
               "...), turned by its angle"),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DIAGNOSED, ("stack",),
          what="each node's state once a second, for rqt_robot_monitor and diagnostic_aggregator"),
)}
# Published only where their message package is installed (a full ROS install; the ../shared/ros2cli bundle).
OPTIONAL_PACKAGES = ("tf2_msgs",)

SERVICES = {service.name: service for service in (
    Service("reset", f"{INTERFACES}/srv/Reset", ("grid_sim",), ("learner", "teleop_key", "random_walk"),
            what="back to the start pose; the only way out of a collision; replies with the run's first step"),
    Service("learner/retrain", "std_srvs/srv/Trigger", ("learner",), (), private=True,
            what="retrain on the whole memory now"),
    Service("learner/save", "std_srvs/srv/Trigger", ("learner",), ("stack",), private=True,
            what="write model.pt and memory.npz"),
    Service("safety_filter/enable", "std_srvs/srv/SetBool", ("safety_filter",), (), private=True,
            what="switch the filter on (true) or off (false: every command passes unjudged)"),
)}
