"""The stack's ROS interface in one table: every topic and service, its type, its QoS, which node serves or
publishes it and which nodes use it. The nodes create their endpoints from it (``node_main.publisher`` and
``subscription``), the recorder records its topics, and docs/node_graph.svg is drawn from it.

Plain data, no ROS import: the table is read by the docs and tests without a ROS environment.
"""

from dataclasses import dataclass

# Messages a watcher (viewer, recorder) may lag behind on a topic; the walk never waits for it. Both ends need
# it: a reliable keep-last publisher overwrites what a lagging reader has not yet acknowledged.
BACKLOG = 1000
INTERFACES = "uav_collision_msgs"


@dataclass(frozen=True)
class Topic:
    name: str                    # relative, so a namespace moves the whole stack
    type: str                    # package/msg/Name
    publishers: tuple            # node names
    subscribers: tuple
    latched: int = 0             # > 0: transient local, a late subscriber gets the last this many messages
    what: str = ""

    @property
    def depth(self) -> int:
        return self.latched or BACKLOG


@dataclass(frozen=True)
class Service:
    name: str
    type: str                    # package/srv/Name
    servers: tuple
    clients: tuple
    what: str = ""


WATCHERS = ("rerun_viz", "record")

TOPICS = {topic.name: topic for topic in (
    Topic("map", "nav_msgs/msg/OccupancyGrid", ("grid_sim",), WATCHERS, latched=1,
          what="the static map: 100 obstacle, 0 free"),
    Topic("range", "sensor_msgs/msg/Range", ("grid_sim",), ("learner", "random_walk", *WATCHERS),
          what="the forward reading of every step"),
    Topic("odom", "nav_msgs/msg/Odometry", ("grid_sim",), ("learner", *WATCHERS),
          what="the pose of every step"),
    Topic("collision", f"{INTERFACES}/msg/CollisionEvent", ("grid_sim",), ("learner", "random_walk", *WATCHERS),
          what="a forward move that hit an obstacle or the edge"),
    Topic("veto", f"{INTERFACES}/msg/SafetyVeto", ("learner",), ("random_walk", "rerun_viz", "record"),
          what="the learner's answer to each reading: may the UAV move forward?"),
    Topic("learner/status", f"{INTERFACES}/msg/LearnerStatus", ("learner",),
          ("random_walk", *WATCHERS, "stack"), latched=10,
          what="phase, counts and test-set metrics"),
    Topic("cmd_vel", "geometry_msgs/msg/Twist", ("random_walk",), ("grid_sim", "record"),
          what="one discrete action per message"),
)}

SERVICES = {service.name: service for service in (
    Service("reset", "std_srvs/srv/Trigger", ("grid_sim",), ("learner", "random_walk"),
            what="back to the start pose; the only way out of a collision"),
    Service("learner/retrain", "std_srvs/srv/Trigger", ("learner",), (),
            what="retrain on the whole memory now"),
    Service("learner/save", "std_srvs/srv/Trigger", ("learner",), ("stack",),
            what="write model.pt and memory.npz"),
)}

NODES = ("grid_sim", "learner", "random_walk", "rerun_viz", "record", "stack")
