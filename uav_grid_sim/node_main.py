"""The ``main()`` every node of this package shares: start, spin, and shut down cleanly on Ctrl-C."""

import sys

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException


def run_node(name: str, make_node, args=None) -> int:
    """Spin the node ``make_node()`` builds; a bad parameter or map is one line on stderr and exit code 2.

    Single-threaded on purpose: rclpy's multi-threaded executor answered readings 40x slower."""
    rclpy.init(args=args)
    try:
        node = make_node()
    except (ValueError, ParameterException) as error:   # MapError is a ValueError
        print(f"{name}: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
