"""A node whose full name is already taken on the domain: ROS lets both run, and the stack then goes wrong
quietly (two learners answering every reading stalled learning, with no warning). The one that comes second
refuses to start; the one that was there says so loudly while the other is on the domain.

On one host the name is claimed before the node does anything (``claim_name``: a lock only one process holds, so
the second knows at once, before it steps a world or writes a checkpoint; the graph took 2-3 s to show it, in
which a second learner learnt 3-10 collisions). Across hosts only the graph can tell (``refuse_duplicates``)."""

import fcntl
import os
import tempfile
import time
import weakref
from pathlib import Path

from uav_collision_common.endpoints import steady_timer

CHECK_SECONDS = 1.0
# A duplicate seen this soon after this node started means this node is the second one; discovery takes 2-3 s,
# longer under load (docs/design-notes.md).
NEWCOMER_SECONDS = 8.0
# A second one on this host that its claim refused is in the graph for well under a second as it exits: one seen
# that briefly is not a duplicate, or a young first node would refuse itself because of it.
PERSIST_SECONDS = 2.0
LOG_EVERY_SECONDS = 10.0


def _claim_file(node) -> Path:
    """One file per user, ROS domain, network namespace (a host, to DDS) and full node name."""
    try:
        network = os.stat("/proc/self/ns/net").st_ino
    except OSError:
        network = "host"
    name = node.get_fully_qualified_name().strip("/").replace("/", "%")
    folder = Path(tempfile.gettempdir()) / f"uav_collision_learning-{os.getuid()}" / "nodes"
    return folder / f"domain{os.environ.get('ROS_DOMAIN_ID', '0')}-net{network}-{name}.lock"


def claim_name(node) -> None:
    """A ValueError when another process of this host already runs a node of this full name on this domain; else
    the name is this process's until the node is gone (the lock goes with the process, however it ends)."""
    path = _claim_file(node)
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(descriptor)
        raise ValueError(f"another node named {node.get_fully_qualified_name()} is already on ROS domain "
                         f"{os.environ.get('ROS_DOMAIN_ID', '0')} (on this host): not starting a second one (give "
                         f"this one another name, -r __node:=NAME, or another domain)") from None
    weakref.finalize(node, os.close, descriptor)


def refuse_duplicates(node, on_refused) -> None:
    """Checks the graph every CHECK_SECONDS; ``on_refused(message)`` stops this node when it is the duplicate."""
    started = time.monotonic()
    me = (node.get_name(), node.get_namespace())
    seen_since = None       # when the duplicate seen at every check since was first seen

    def check() -> None:
        nonlocal seen_since
        if sum(1 for entry in node.get_node_names_and_namespaces() if entry == me) < 2:
            seen_since = None
            return
        now = time.monotonic()
        seen_since = now if seen_since is None else seen_since
        if now - seen_since < PERSIST_SECONDS:
            return
        name = node.get_fully_qualified_name()
        domain = os.environ.get("ROS_DOMAIN_ID", "0")
        if seen_since - started < NEWCOMER_SECONDS:
            on_refused(f"another node named {name} is already on ROS domain {domain}: not starting a second one "
                       f"(give this one another name, -r __node:=NAME, or another domain)")
        else:
            node.get_logger().error(f"a second node named {name} is on ROS domain {domain}: two nodes of one name "
                                    f"answer the same topics; stop one of them",
                                    throttle_duration_sec=LOG_EVERY_SECONDS)

    steady_timer(node, CHECK_SECONDS, check)
