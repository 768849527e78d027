"""``run_node``: start a node, spin it, stop it cleanly on Ctrl-C and SIGTERM, and turn a bad parameter or
input into one line and exit code 2."""

import sys
import threading

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from uav_collision_common.delivery import deliver_what_was_sent, use_prompt_heartbeats
from uav_collision_common.duplicates import refuse_duplicates
from uav_collision_common.managed import ManagedNode
from uav_collision_common.simulated_time import keep_simulated_time
from uav_collision_common.sink import SinkNode
from uav_collision_common.stop_signals import STOP, catch_stop_signals

WAIT_SLICE_SECONDS = 1.0


def stop_requests() -> threading.Event:
    """The event that Ctrl-C (SIGINT) and SIGTERM set, and nothing else (set already if one came while the
    process imported): for a process that called ``rclpy.init(signal_handler_options=SignalHandlerOptions.NO)``
    and stops by itself when it sees it."""
    return catch_stop_signals()


def request_stop() -> None:
    """Ends ``run_node``'s loop as a Ctrl-C would; from any thread."""
    STOP.set()


def rcl_reason(error: RCLError) -> str:
    """rcl's message without the C source locations it appends (", at /project/src/parse.c:782")."""
    return str(error).split(", at /")[0]


def refuse(node, name: str, message: str) -> None:
    """Stops the node as a bad parameter would: one line, exit code 2."""
    print(f"{name}: {message}", file=sys.stderr)
    node.exit_code = 2
    request_stop()


def bring_up(node) -> None:
    """What every node does once made: simulated time kept, and a managed node brought up if it autostarts
    (a ValueError says why not)."""
    keep_simulated_time(node)
    if isinstance(node, ManagedNode):
        node.start()


def run_node(name: str, make_node, args=None) -> int:
    """Spin the node ``make_node()`` builds; a bad parameter or map is one line on stderr and exit code 2, and a
    node that stops itself for a fault sets ``exit_code``.

    It spins rclpy's events executor in bounded slices (its unbounded spin never ran a timer; see
    docs/design-notes.md). Ctrl-C and SIGTERM only ask the loop to stop; the node is destroyed, then rclpy
    shut down, after the slice (a sink's once it has taken in what had arrived, any node's once its subscribers
    have what it sent: ``delivery``): rclpy's own handlers would raise inside the executor and shut the context
    down under a training phase still to publish."""
    use_prompt_heartbeats()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except RCLError as error:      # a parameters file that is not YAML, a bad remapping
        print(f"{name}: {rcl_reason(error)}", file=sys.stderr)
        return 2
    stop = stop_requests()       # before the node exists: a Ctrl-C while it starts ends it once it is whole
    node = None
    try:
        node = make_node()
        bring_up(node)
    except (ValueError, ParameterException, RCLError) as error:   # MapError, CheckpointError are ValueErrors
        print(f"{name}: {rcl_reason(error) if isinstance(error, RCLError) else error}", file=sys.stderr)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        return 2
    refuse_duplicates(node, lambda message: refuse(node, name, message))
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=WAIT_SLICE_SECONDS)
        if isinstance(node, SinkNode):
            node.drain(executor)
    except ExternalShutdownException:
        pass
    finally:
        if rclpy.ok():
            deliver_what_was_sent(node)
        node.destroy_node()
        rclpy.try_shutdown()
    return getattr(node, "exit_code", 0)
