"""Who publishes on the topics a node obeys: a node that takes vetoes (the controller, the safety filter)
obeys them only while the learner it was given is their one publisher, and names any other publisher.

Without DDS security the node names in the ROS graph are all there is to go by; docs/faults.md says what this
stops and what it does not.
"""

import time

from uav_collision_common.endpoints import steady_timer
from uav_collision_common.interface import TOPICS
from uav_collision_common.parameters import declare
from uav_grid_sim.settings import Setting

CHECK_SECONDS = 1.0
# The graph knows a publisher a moment before it knows its node's name (rmw's placeholder until then).
UNKNOWN_NAME = "_NODE_NAME_UNKNOWN_"
UNNAMED_PATIENCE_SECONDS = 5.0
LEARNER_NODE = Setting("learner_node", "learner", "the node whose vetoes are obeyed, relative to this node's namespace "
                       "or absolute; forward is forbidden while any other node publishes on veto")


def publishers_of(node, topic: str) -> set:
    """The full names of the nodes publishing on ``topic`` (relative to ``node``) as the graph shows them now."""
    return {f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            for info in node.get_publishers_info_by_topic(node.resolve_topic_name(topic))}


def strangers_among(found: set, expected: set, unnamed_for: float) -> list:
    """The publishers to warn of: those not expected, and one whose name the graph does not know yet only once it
    has stayed so for ``UNNAMED_PATIENCE_SECONDS`` (a fresh stack's own learner, at first, in 2 of 4 starts)."""
    unnamed = {name for name in found if name.rsplit("/", 1)[-1] == UNKNOWN_NAME}
    strangers = found - expected - unnamed
    return sorted(strangers | (unnamed if unnamed_for >= UNNAMED_PATIENCE_SECONDS else set()))


def full_name(node, name: str) -> str:
    """A node name relative to ``node``'s namespace (or absolute) as the graph shows it: ``/ns/name``."""
    return name if name.startswith("/") else f"{node.get_namespace().rstrip('/')}/{name}"


class PublisherWatch:
    """Looks up who publishes now and every CHECK_SECONDS, and warns once when a publisher other than the
    expected ones comes (and says when they are gone): on ``veto`` the node ``learner_node`` (a parameter it
    declares on ``node``), on ``cmd_vel`` ``node`` itself, on each topic of ``also`` the publishers the
    interface table names."""

    def __init__(self, node, also: tuple = ()):
        self.node = node
        self.learner = full_name(node, declare(node, LEARNER_NODE))
        self.expected = {"veto": {self.learner}, "cmd_vel": {node.get_fully_qualified_name()},
                         **{topic: {full_name(node, name) for name in TOPICS[topic].publishers} for topic in also}}
        self.strangers = {topic: [] for topic in self.expected}
        self.unnamed_since = {}           # topic: since when a publisher of unknown name is on it
        self.as_expected = {topic: False for topic in self.expected}
        self.check()
        steady_timer(node, CHECK_SECONDS, self.check)

    def check(self) -> None:
        now = time.monotonic()
        for topic, expected in self.expected.items():
            found = publishers_of(self.node, topic)
            self.as_expected[topic] = found == expected          # an unnamed one is not obeyed, nor warned of yet
            if any(name.endswith(UNKNOWN_NAME) for name in found):
                self.unnamed_since.setdefault(topic, now)
            else:
                self.unnamed_since.pop(topic, None)
            strangers = strangers_among(found, expected, now - self.unnamed_since.get(topic, now))
            if strangers == self.strangers[topic]:
                continue
            self.strangers[topic] = strangers
            if not strangers:
                self.node.get_logger().info(f"only the expected nodes publish on {topic} again")
                continue
            consequence = f": forward is forbidden while a node other than {self.learner} publishes vetoes" \
                if topic == "veto" else ""
            self.node.get_logger().warning(f"{', '.join(strangers)} now publishing on {topic}{consequence}")

    def obeyed(self, topic: str) -> bool:
        """The last check found exactly the expected publishers, and their count is still right now: one that
        came since is not obeyed either (a count is cheap enough for every forward move, the names are not)."""
        return self.as_expected[topic] and self.node.count_publishers(topic) == len(self.expected[topic])
