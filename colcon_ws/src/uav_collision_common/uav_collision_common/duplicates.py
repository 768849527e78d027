"""A node whose full name is already taken on the domain: ROS lets both run, and the stack then goes wrong
quietly (two learners answering every reading stalled learning, with no warning). The one that comes second
refuses to start; the one that was there says so loudly while the other is on the domain."""

import os
import time

from uav_collision_common.endpoints import steady_timer

CHECK_SECONDS = 1.0
# A duplicate seen this soon after this node started means this node is the second one; discovery takes 2-3 s,
# longer under load (docs/design-notes.md).
NEWCOMER_SECONDS = 8.0
LOG_EVERY_SECONDS = 10.0


def refuse_duplicates(node, on_refused) -> None:
    """Checks the graph every CHECK_SECONDS; ``on_refused(message)`` stops this node when it is the duplicate."""
    started = time.monotonic()
    me = (node.get_name(), node.get_namespace())

    def check() -> None:
        count = sum(1 for entry in node.get_node_names_and_namespaces() if entry == me)
        if count < 2:
            return
        name = node.get_fully_qualified_name()
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        if time.monotonic() - started < NEWCOMER_SECONDS:
            on_refused(f"another node named {name} is already on ROS domain {domain}: not starting a second one "
                       f"(give this one another name, -r __node:=NAME, or another domain)")
        else:
            node.get_logger().error(f"a second node named {name} is on ROS domain {domain}: two nodes of one name "
                                    f"answer the same topics; stop one of them",
                                    throttle_duration_sec=LOG_EVERY_SECONDS)

    steady_timer(node, CHECK_SECONDS, check)
