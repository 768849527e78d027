"""What the nodes of this package share: ``main()`` (start, spin, shut down cleanly on Ctrl-C) and QoS profiles."""

import signal
import sys
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

WAIT_SLICE_SECONDS = 1.0
# Messages a watcher (viewer, recorder) may lag behind on a topic; the walk never waits for it. Both ends need
# it: a reliable keep-last publisher overwrites what a lagging reader has not yet acknowledged.
BACKLOG = 1000


def sensor_qos(depth: int) -> QoSProfile:
    """Best effort: a subscription with it takes a sensor driver's best-effort stream as well as grid_sim's
    reliable one. A lost reading is then a gap in the steps, which the learner never glues across."""
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.BEST_EFFORT)


def latched_qos(depth: int) -> QoSProfile:
    """Reliable and transient local: a subscriber matched late still gets the last ``depth`` messages.
    Both ends must use it (a volatile publisher does not serve a transient-local subscriber)."""
    return QoSProfile(depth=depth, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stop_requests() -> threading.Event:
    """An event that Ctrl-C (SIGINT) and SIGTERM set, and nothing else: for a process that called
    ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)`` and stops by itself when it sees it."""
    stop = threading.Event()
    for signal_number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signal_number, lambda *_: stop.set())
    return stop


def run_node(name: str, make_node, args=None) -> int:
    """Spin the node ``make_node()`` builds; a bad parameter or map is one line on stderr and exit code 2.

    rclpy's C++ events executor: the lockstep stack walks 2.5x faster than with the single-threaded executor
    (1,099 against 440 steps/s, bench/ros_stack.py), and the multi-threaded one was slower still. Its ``spin()``
    and an unbounded ``spin_once()`` never ran a timer here (rclpy 7.1.6), so it spins in bounded slices.

    Ctrl-C and SIGTERM only ask the loop to stop; the node is destroyed, then rclpy shut down, after the slice.
    rclpy's own handlers shut the context down at once and raise KeyboardInterrupt wherever the main thread
    is: inside the events executor that surfaced as "RuntimeError: Unable to convert call argument", and a
    training phase finishing after it could no longer publish. ``ros2 launch`` signals every node at once."""
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = make_node()
    except (ValueError, ParameterException) as error:   # MapError and CheckpointError are ValueErrors
        print(f"{name}: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except KeyboardInterrupt:   # Ctrl-C while the node was still starting
        rclpy.try_shutdown()
        return 0
    stop = stop_requests()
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
    return 0
