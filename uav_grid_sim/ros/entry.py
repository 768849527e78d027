"""The executables' entry points. Each catches Ctrl-C and SIGTERM before it imports anything heavy (rclpy,
torch), so a node stopped while it is still importing ends cleanly once it is up (``node_main.run_node`` sees
the request), instead of dying with a KeyboardInterrupt traceback."""

import importlib
import signal
import threading

STOP = threading.Event()


def catch_stop_signals() -> threading.Event:
    """An event that Ctrl-C (SIGINT) and SIGTERM set, and nothing else; the same one for the whole process."""
    for signal_number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signal_number, lambda *_: STOP.set())
    return STOP


def run(module: str) -> int:
    catch_stop_signals()
    return importlib.import_module(module).main()


def grid_sim() -> int:
    return run("uav_grid_sim.ros.sim_node")
