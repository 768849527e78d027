"""The nodes' endpoints, made from the interface table (``interface``): each topic's type and QoS written once,
and timers on the steady clock."""

import importlib
import importlib.util

from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from uav_collision_common.interface import OPTIONAL_PACKAGES, SERVICES, TOPICS, own_name


def sensor_qos(depth: int) -> QoSProfile:
    """Best effort: a subscription with it takes a sensor driver's best-effort stream as well as grid_sim's
    reliable one. A lost reading is then a gap in the steps, which the learner never glues across."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT)


def latched_qos(depth: int) -> QoSProfile:
    """Reliable and transient local: a subscriber matched late still gets the last ``depth`` messages.
    Both ends must use it (a volatile publisher does not serve a transient-local subscriber)."""
    return QoSProfile(depth=depth, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def interface_class(type_name: str):
    """``sensor_msgs/msg/Range`` -> sensor_msgs.msg.Range (and likewise for srv)."""
    package, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def available(name: str) -> bool:
    """Whether topic ``name``'s message package is installed (tf2_msgs is not on PyPI)."""
    package = TOPICS[name].type.split("/")[0]
    return package not in OPTIONAL_PACKAGES or importlib.util.find_spec(package) is not None


def publisher(node, name: str, uav: str = "", stamped: bool = False, suffix: str = ""):
    """The publisher of topic ``name`` with the table's type (its stamped one with ``stamped``) and QoS; a private
    topic under the node's name. ``uav``: the prefix of one UAV's topics in a fleet, e.g. ``uav1/``
    (``interface.uav_prefix``). ``suffix``: a topic of the same kind beside it (``range_left_45``, a further
    sensor's). A managed node's is a lifecycle publisher: silent unless the node is active."""
    topic = TOPICS[name]
    qos = latched_qos(topic.latched) if topic.latched else topic.depth
    where = own_name(name) if topic.private else uav + name + suffix
    create = node.create_lifecycle_publisher if isinstance(node, LifecycleNode) else node.create_publisher
    return create(interface_class(topic.type_for(stamped)), where, qos)


def subscription(node, name: str, callback, *, best_effort: bool = False, catch_up: bool = False, raw: bool = False,
                 uav: str = "", stamped: bool = False, suffix: str = ""):
    """A subscription to topic ``name`` (of the UAV with prefix ``uav``; ``suffix`` as ``publisher``'s): reliable at
    the table's depth; ``catch_up`` also takes what a latched topic published before it matched (only from a
    latched publisher), ``best_effort`` takes best-effort publishers too. ``raw``: the callback gets the serialized
    bytes."""
    topic = TOPICS[name]
    if best_effort:
        qos = sensor_qos(10)
    elif catch_up and topic.latched:
        qos = latched_qos(topic.latched)
    else:
        qos = topic.depth
    return node.create_subscription(interface_class(topic.type_for(stamped)), uav + name + suffix, callback, qos,
                                    raw=raw)


def service(node, name: str, callback):
    """The server of service ``name``; a private one under the node's name."""
    entry = SERVICES[name]
    return node.create_service(interface_class(entry.type), own_name(name) if entry.private else name, callback)


def client(node, name: str, uav: str = ""):
    return node.create_client(interface_class(SERVICES[name].type), uav + name)


def steady_timer(node, seconds: float, callback, autostart: bool = True):
    """A timer on the steady clock: watchdogs and retries must run while simulated time stands still (the
    world waits after a collision, and nothing steps it)."""
    return node.create_timer(seconds, callback, clock=Clock(clock_type=ClockType.STEADY_TIME), autostart=autostart)
