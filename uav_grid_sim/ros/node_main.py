"""What the nodes of this package share: ``run_node`` (start, spin, stop cleanly on Ctrl-C and SIGTERM),
endpoints made from the interface table, QoS profiles and declared parameters with descriptors."""

import importlib
import importlib.util
import sys
import threading

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from uav_grid_sim.ros.entry import STOP, catch_stop_signals
from uav_grid_sim.ros.interface import OPTIONAL_PACKAGES, SERVICES, TOPICS, own_name

WAIT_SLICE_SECONDS = 1.0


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


def publisher(node, name: str, uav: str = ""):
    """The publisher of topic ``name`` with the table's type and QoS; a private topic under the node's name.
    ``uav``: the prefix of one UAV's topics in a fleet, e.g. ``uav1/`` (``interface.uav_prefix``)."""
    topic = TOPICS[name]
    qos = latched_qos(topic.latched) if topic.latched else topic.depth
    return node.create_publisher(interface_class(topic.type), own_name(name) if topic.private else uav + name, qos)


def subscription(node, name: str, callback, *, best_effort: bool = False, catch_up: bool = False, raw: bool = False,
                 uav: str = ""):
    """A subscription to topic ``name`` (of the UAV with prefix ``uav``): reliable at the table's depth;
    ``catch_up`` also takes what a latched topic published before it matched (only from a latched publisher),
    ``best_effort`` takes best-effort publishers too. ``raw``: the callback gets the serialized bytes."""
    topic = TOPICS[name]
    if best_effort:
        qos = sensor_qos(10)
    elif catch_up and topic.latched:
        qos = latched_qos(topic.latched)
    else:
        qos = topic.depth
    return node.create_subscription(interface_class(topic.type), uav + name, callback, qos, raw=raw)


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


def declare(node, name: str, default, description: str, *, low=None, high=None, read_only: bool = True):
    """Declares a parameter with its descriptor and returns its value. Read-only unless the node applies a
    change at run time (then ``read_only=False`` and the node's set-parameters callback does it); ``low`` and
    ``high`` bound a number (inclusive)."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None:
        if isinstance(default, float):
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high),
                                                                  step=0.0)]
        else:
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=1)]
    return node.declare_parameter(name, default, descriptor).value


def stop_requests() -> threading.Event:
    """The event that Ctrl-C (SIGINT) and SIGTERM set, and nothing else (set already if one came while the
    process imported): for a process that called ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``
    and stops by itself when it sees it."""
    return catch_stop_signals()


def request_stop() -> None:
    """Ends ``run_node``'s loop as a Ctrl-C would; from any thread."""
    STOP.set()


def run_node(name: str, make_node, args=None) -> int:
    """Spin the node ``make_node()`` builds; a bad parameter or map is one line on stderr and exit code 2, and a
    node that stops itself for a fault sets ``exit_code``.

    It spins rclpy's events executor in bounded slices (its unbounded spin never ran a timer; see
    docs/design-notes.md). Ctrl-C and SIGTERM only ask the loop to stop; the node is destroyed, then rclpy
    shut down, after the slice: rclpy's own handlers would raise inside the executor and shut the context
    down under a training phase still to publish."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = stop_requests()       # before the node exists: a Ctrl-C while it starts ends it once it is whole
    try:
        node = make_node()
    except (ValueError, ParameterException) as error:   # MapError and CheckpointError are ValueErrors
        print(f"{name}: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=WAIT_SLICE_SECONDS)
    except ExternalShutdownException:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return getattr(node, "exit_code", 0)
