"""The stack's nodes as processes: started from the package's executables, watched for one that exits, and
stopped in order."""

import signal
import subprocess
import sys
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from collision_learner.ros.fleet_layout import namespace_arguments
from uav_collision_common.interface import WATCHERS

PACKAGE = "uav_collision_learning"
STOP_TIMEOUT_SECONDS = 10


def package_params_file() -> str:
    """The package's config/stack.yaml; PackageNotFoundError where the workspace is not sourced."""
    return str(Path(get_package_share_directory(PACKAGE)) / "config" / "stack.yaml")


def node_arguments(params_file: str, namespace: str, *parameters: str, clock: str = "clock") -> list:
    """The ROS arguments of one of the stack's nodes."""
    return ["--params-file", params_file, *namespace_arguments(namespace, clock), *parameters]


def start_node(name: str, params_file: str, namespace: str, *parameters: str, log=None, clock: str = "clock",
               composition=None):
    """A node's process, or with ``composition`` the node in this one (then None). ``log``: a file for the
    process's output (stdout and stderr); by default it shares the stack's."""
    arguments = node_arguments(params_file, namespace, *parameters, clock=clock)
    if composition is not None:
        composition.add(name, arguments)
        return None
    executable = Path(get_package_prefix(PACKAGE)) / "lib" / PACKAGE / name
    return subprocess.Popen([str(executable), "--ros-args", *arguments],
                            stdout=log, stderr=subprocess.STDOUT if log is not None else None)


def exited(groups: list) -> int:
    """0 while every node the run needs runs; else, once it has said so on stderr, the stack's exit code: 2 when
    a node refused its input (its own line above says which), 1 otherwise. A watcher (the viewer, the recorder)
    that exits is said once and taken out of ``groups``: the run goes on without it, as a launch's would."""
    for group in groups:
        for process in list(group):
            code = process.poll()
            if code is None:
                continue
            name = Path(process.args[0]).name
            if name in WATCHERS:
                print(f"stack: {name} exited with code {code}; the run goes on without it", file=sys.stderr)
                group.remove(process)
                continue
            print(f"stack: {name} exited with code {code}; stopping the others", file=sys.stderr)
            return 2 if code == 2 else 1
    return 0


def stop_nodes(groups: list) -> None:
    """Group by group: the controller first, so no step is in flight while the others shut down, and the
    viewer last, so it sees everything. SIGTERM, not SIGINT: a node still in Python's start-up, before its
    entry point catches the signal, then ends silently instead of with a KeyboardInterrupt traceback."""
    for group in groups:
        for process in group:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in group:
            try:
                process.wait(timeout=STOP_TIMEOUT_SECONDS)
            except subprocess.TimeoutExpired:
                print(f"stack: {Path(process.args[0]).name} did not stop within {STOP_TIMEOUT_SECONDS} s of SIGTERM; "
                      f"killed", file=sys.stderr)
                process.kill()
