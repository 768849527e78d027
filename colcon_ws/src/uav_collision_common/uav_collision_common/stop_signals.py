"""Ctrl-C and SIGTERM caught before anything heavy (rclpy, numpy, torch) is imported: every executable's entry
point catches them first, so a node stopped while it still imports ends cleanly once it is up
(``node_runner.run_node`` sees the request) instead of dying with a KeyboardInterrupt traceback. No imports
but the standard library's."""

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
    """An entry point: the signals caught, then ``module`` imported and its ``main`` run. Once it returns the
    signals are ignored: Python's finalization puts back the default handler of a caught one (not of an ignored
    one), and a second SIGINT then, such as ros2 launch sends each node after a terminal's Ctrl-C reached the
    whole group, would kill the ending process with -2."""
    catch_stop_signals()
    try:
        return importlib.import_module(module).main()
    finally:
        for signal_number in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signal_number, signal.SIG_IGN)
