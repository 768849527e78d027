"""``stack``: grid_sim, learner and random_walk as three processes (and rerun_viz, the live view, and record,
the bag recorder), until N iterations or Ctrl-C. With ``--uavs N``, a fleet: a grid_sim and a random_walk for
each UAV in its namespace uav0, uav1, ..., and one learner for them all.

Prints the progress from ``learner/status``; at the end asks the learner to save its checkpoint (model
and memory) and prints the best metrics next to the paper's Table I.
"""

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import rclpy
import yaml
from ament_index_python.packages import PackageNotFoundError, get_package_prefix, get_package_share_directory
from rclpy.exceptions import ParameterException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger
from uav_collision_msgs.msg import LearnerStatus

from collision_learner.report import table_one, table_one_markdown
from collision_learner.rerun_sink import add_sink_options, sink_of
from uav_grid_sim.motion import SPEEDS
from uav_grid_sim.ros.interface import TOPICS, fleet_topics, table_name, uav_prefix
from uav_grid_sim.ros.node_main import client, stop_requests, subscription

PACKAGE = "uav_collision_learning"
LISTEN_TIMEOUT_SECONDS = 60
# Longer than the learner's uav_timeout (10 s): a fleet's learner holds a UAV's veto while its round waits
FLEET_VETO_TIMEOUT = 30.0
MAX_UAVS = 64              # the learner's uavs parameter's range


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stack", description=__doc__,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--iterations", type=int, default=50,
                        help="stop after this many iterations (one collision learnt at each speed)")
    parser.add_argument("--params-file", default="",
                        help="ROS parameters file for the three nodes (default: the package's config/stack.yaml)")
    parser.add_argument("--checkpoint-dir", default="learner_checkpoint",
                        help="the learner's folder: checkpoint.pt after every training phase (a run resumes from "
                             "it), model.pt and memory.npz at the end")
    parser.add_argument("--fresh", action="store_true",
                        help="start over; an existing checkpoint.pt is moved aside, never deleted")
    add_sink_options(parser, "live view in Rerun (a fourth node, rerun_viz)", default_save="rerun_run.rrd")
    parser.add_argument("--progress-every", type=float, default=30.0, metavar="SECONDS", help=(
        "with no collision learnt for this long, a line says what the learner is doing (training, exploring, or "
        "meeting nothing new)"))
    parser.add_argument("--namespace", default="", help=(
        "run the whole stack in this ROS namespace, e.g. /uav1: its topics, services, /clock and frames "
        "(frame_prefix uav1/) move there, so stacks in different namespaces share a domain without meeting"))
    parser.add_argument("--uavs", type=int, default=1, help=(
        "UAVs learning together: each flies in its own namespace (uav0, uav1, ... below --namespace, frames "
        "prefixed likewise) and one learner serves them all, one memory and one model"))
    parser.add_argument("--maps", choices=("same", "each"), default="same", help=(
        "a fleet's maps: all on the same map, or each on its own random map (grid_sim's seed plus the UAV's "
        "number)"))
    parser.add_argument("--composed", action="store_true", help=(
        "run grid_sim, learner and random_walk as nodes of this process (ROS 2 composition): each step's "
        "messages stay in one process, about twice as fast in lockstep; one node's crash ends the others"))
    parser.add_argument("--record", metavar="PATH", help=(
        "record every topic to a rosbag2 MCAP bag in this new folder (a fifth node, record); read it with "
        "rosbags, or open it in Rerun: rerun mcap convert PATH/PATH.mcap -o run.rrd"))
    return parser


def namespace_arguments(namespace: str, clock: str = "clock") -> list:
    """ROS arguments that move a node into ``namespace``, with its simulated clock (``/clock`` -> ``clock``,
    relative to the namespace: a fleet's learner and watchers follow ``uav0/clock``)."""
    moved = ["-r", f"__ns:={namespace}"] if namespace else []
    return [*moved, "-r", f"/clock:={clock}"] if namespace or clock != "clock" else moved


def uav_namespace(namespace: str, index: int, uavs: int) -> str:
    """Where UAV ``index`` of the stack in ``namespace`` flies (``interface.uav_prefix``)."""
    return f"{namespace}/{uav_prefix(index, uavs)}".rstrip("/") if uavs > 1 else namespace


def uav_node(name: str, namespace: str, index: int, uavs: int, params_file: str, maps: str = "same") -> tuple:
    """(namespace, parameters, remappings) of UAV ``index``'s ``grid_sim`` or ``random_walk`` in a stack in
    ``namespace``: its frames prefixed, its map's and walk's seeds counted on from the file's, and in a fleet the
    learner above it obeyed, waited for longer than it waits for a UAV."""
    uav, parameters, remappings = uav_namespace(namespace, index, uavs), {}, {}
    if name == "grid_sim":
        if uav:
            parameters["frame_prefix"] = f"{uav.strip('/')}/"
        if maps == "each":
            parameters["seed"] = node_seed(params_file, "grid_sim") + index
    elif uavs > 1:
        learner = f"{namespace}/learner"
        parameters = {"seed": node_seed(params_file, "random_walk") + index, "learner_node": learner,
                      "veto_timeout": FLEET_VETO_TIMEOUT}
        remappings["learner/status"] = f"{learner}/status"
    return uav, parameters, remappings


def ros_arguments(parameters: dict, remappings: dict = None) -> list:
    return [*(argument for name, value in parameters.items() for argument in ("-p", f"{name}:={value}")),
            *(argument for name, value in (remappings or {}).items() for argument in ("-r", f"{name}:={value}"))]


def node_seed(params_file: str, node: str) -> int:
    """The ``seed`` the parameters file gives ``node`` (0 if none): a fleet's UAVs count on from it."""
    with open(params_file) as file:
        sections = yaml.safe_load(file) or {}
    for key, section in sections.items():
        if isinstance(section, dict) and str(key).rsplit("/", 1)[-1] == node:
            return int((section.get("ros__parameters") or {}).get("seed", 0))
    return 0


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


def start_world(arguments, params_file: str, sink, composition=None) -> list:
    """[controllers (started later), simulators and learner, viewer and recorder]: the groups of processes
    in the order they stop; with ``composition`` the simulator and learner are nodes of this process."""
    namespace, uavs = arguments.namespace, arguments.uavs
    fleet = ["-p", f"uavs:={uavs}"]
    clock = f"{uav_prefix(0, uavs)}clock"       # a fleet's learner and watchers follow uav0's simulated time
    # the learner and simulators first: a node of this process that refuses its parameters then stops the
    # stack before any process has started
    learner = start_node("learner", params_file, namespace, "-p", f"checkpoint_dir:={arguments.checkpoint_dir}",
                         "-p", f"iterations:={arguments.iterations}", "-p", f"fresh:={str(arguments.fresh).lower()}",
                         *fleet, clock=clock, composition=composition)
    simulators = start_uav_nodes("grid_sim", arguments, params_file, composition)
    watchers = [start_node("rerun_viz", params_file, namespace, *sink.parameters(), *fleet, clock=clock)] \
        if sink is not None else []
    if arguments.record:
        watchers.append(start_node("record", params_file, namespace, "-p",
                                   f"path:={Path(arguments.record).resolve()}", *fleet, clock=clock))
    return [[], [process for process in (*simulators, learner) if process is not None], watchers]


def start_uav_nodes(name: str, arguments, params_file: str, composition=None) -> list:
    """Each UAV's ``grid_sim`` or ``random_walk`` (``uav_node``): their processes (none with ``composition``)."""
    started = []
    for index in range(arguments.uavs):
        uav, parameters, remappings = uav_node(name, arguments.namespace, index, arguments.uavs, params_file,
                                               arguments.maps)
        started.append(start_node(name, params_file, uav, *ros_arguments(parameters, remappings),
                                  composition=composition))
    return [process for process in started if process is not None]


def exited(processes: list) -> int:
    """0 while every node runs; else, once it has said so on stderr, the stack's exit code: 2 when a node
    refused its input (its own line above says which), 1 otherwise."""
    for process in processes:
        code = process.poll()
        if code is not None:
            name = Path(process.args[0]).name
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
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                process.kill()


def main(argv=None) -> int:
    parser = build_parser()
    arguments = parser.parse_args(argv)
    if arguments.iterations < 1:
        parser.error(f"argument --iterations: expected a positive integer, got {arguments.iterations}")
    if not 1 <= arguments.uavs <= MAX_UAVS:
        parser.error(f"argument --uavs: expected a number of UAVs from 1 to {MAX_UAVS}, got {arguments.uavs}")
    if arguments.composed and arguments.uavs > 1:
        parser.error(f"argument --composed: runs one UAV's nodes in this process, not a fleet's; drop --composed "
                     f"or --uavs {arguments.uavs}")
    if not arguments.progress_every > 0:      # also NaN
        parser.error(f"argument --progress-every: expected a positive number of seconds, got "
                     f"{arguments.progress_every}")
    try:
        params_file = arguments.params_file or package_params_file()
    except PackageNotFoundError:
        parser.error(f"the ROS package {PACKAGE} is not installed here: source colcon_ws/install/setup.bash")
    if not Path(params_file).is_file():
        parser.error(f"argument --params-file: no such file {params_file!r}")
    if arguments.record and Path(arguments.record).exists():
        parser.error(f"argument --record: {arguments.record!r} exists already; bags are never overwritten, "
                     f"give a new folder")
    if arguments.namespace and not re.fullmatch(r"(/[A-Za-z][A-Za-z0-9_]*)+", arguments.namespace):
        parser.error(f"argument --namespace: {arguments.namespace!r} is not an absolute ROS namespace such as /uav1")
    # One machine's stack keeps its DDS traffic on the machine unless told otherwise (its nodes inherit
    # this); nodes across hosts set SUBNET, or name each other in ROS_STATIC_PEERS.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)   # see node_main.run_node: Ctrl-C only asks
    interrupted = stop_requests()
    node = rclpy.create_node("stack_monitor", namespace=arguments.namespace or None)
    started, records, learnt = time.monotonic(), [], 0
    latest = {"status": None, "line_at": started, "safe_events": 0}

    def on_status(status: LearnerStatus) -> None:
        """Each training phase ends with a gathering status for its collision count: one record each (a
        resumed learner's first status stands for the phases before the restart)."""
        nonlocal learnt
        latest["status"] = status
        if status.collisions <= learnt or status.phase != LearnerStatus.PHASE_GATHERING:
            return
        learnt = status.collisions
        records.append({"iteration": status.iteration, "collisions": status.collisions, "metrics": {
            "precision": status.precision, "recall": status.recall, "accuracy": status.accuracy,
            "misclassified": status.misclassified}})
        print(f"iteration {status.iteration:3d}  collisions {status.collisions:4d}  memory "
              f"{status.safe_events} safe / {status.collision_events} collision  accuracy "
              f"{100 * status.accuracy:.2f}%  misclassified {status.misclassified}  "
              f"({time.monotonic() - started:.0f} s)", flush=True)
        latest["line_at"], latest["safe_events"] = time.monotonic(), status.safe_events

    def say_what_the_learner_does() -> None:
        status, now = latest["status"], time.monotonic()
        if status is None or now - latest["line_at"] < arguments.progress_every:
            return
        if status.phase == LearnerStatus.PHASE_TRAINING:
            doing = "training"
        elif status.safe_events > latest["safe_events"]:
            doing = f"exploring: {status.safe_events - latest['safe_events']} new safe events"
        else:
            doing = ("no new event met: the UAV may be turning in place; watch it in Rerun or with "
                     "ros2 topic echo veto")
        print(f"no collision learnt in {now - latest['line_at']:.0f} s; {doing} ({now - started:.0f} s)", flush=True)
        latest["line_at"], latest["safe_events"] = now, status.safe_events

    subscription(node, "learner/status", on_status)
    save_client = client(node, "learner/save")
    sink = sink_of(arguments)
    executor = EventsExecutor()
    executor.add_node(node)
    composition = None
    if arguments.composed:      # it imports torch, which the stack's own process otherwise never needs
        from collision_learner.ros.composition import Composition
        composition = Composition(executor)
    try:
        groups = start_world(arguments, params_file, sink, composition)
    except (ValueError, ParameterException) as error:      # a node of this process refused its parameters
        print(f"stack: {error}", file=sys.stderr)
        composition.stop()
        node.destroy_node()
        rclpy.try_shutdown()
        return 2
    processes = [process for group in groups for process in group]
    target = arguments.iterations * len(SPEEDS)

    def failed() -> int:
        """A process that exited, or a node of this process that stopped itself for a fault."""
        if composition is not None and composition.exit_code():
            print("stack: a node of the stack's process stopped for a fault (its line above says which)",
                  file=sys.stderr)
            return composition.exit_code()
        return 0 if interrupted.is_set() else exited(processes)

    try:
        # The controller starts once the learner, the viewer and the recorder listen on every topic they
        # need: one discovered late would miss the first steps or phases.
        running = {"grid_sim", "learner", "stack", *(["rerun_viz"] if sink is not None else []),
                   *(["record"] if arguments.record else [])}
        listeners = {name: len(running.intersection(TOPICS[table_name(name)].subscribers))
                     for name in fleet_topics(arguments.uavs)}
        deadline = time.monotonic() + LISTEN_TIMEOUT_SECONDS
        while not interrupted.is_set() and any(node.count_subscribers(topic) < count
                                               for topic, count in listeners.items()):
            executor.spin_once(timeout_sec=0.05)
            code = failed()
            if code:
                return code
            if not interrupted.is_set() and time.monotonic() > deadline:
                print(f"stack: the learner, viewer or recorder did not come up within {LISTEN_TIMEOUT_SECONDS} s; "
                      f"stopping", file=sys.stderr)
                return 1
        if not interrupted.is_set():
            groups[0].extend(start_uav_nodes("random_walk", arguments, params_file, composition))
            processes.extend(groups[0])
        while not interrupted.is_set() and learnt < target:
            executor.spin_once(timeout_sec=0.1)
            say_what_the_learner_does()
            code = failed()
            if code:
                return code
        code = failed()
        if code:
            return code
        if records and records[0]["collisions"] > target:        # a resumed learner that is past the target
            print(f"stack: the checkpoint in {arguments.checkpoint_dir} is at iteration {records[0]['iteration']} "
                  f"({records[0]['collisions']} collisions learnt), past --iterations {arguments.iterations}; "
                  f"give more iterations, or --fresh to start over", file=sys.stderr)
            return 2
        if interrupted.is_set():     # Ctrl-C in a terminal reaches the nodes too: they stop by themselves
            print("\nstack: interrupted", file=sys.stderr)
        elif save_client.wait_for_service(timeout_sec=5):
            future = save_client.call_async(Trigger.Request())
            executor.spin_until_future_complete(future, timeout_sec=30)
            if future.result() is not None:
                print(future.result().message)
    finally:
        if composition is not None:
            composition.stop()
        stop_nodes(groups)
        node.destroy_node()
        rclpy.try_shutdown()
    if records:
        final = records[-1]["metrics"]
        print(f"\nafter iteration {records[-1]['iteration']}: precision {100 * final['precision']:.2f}%, recall "
              f"{100 * final['recall']:.2f}%, accuracy {100 * final['accuracy']:.2f}%, "
              f"{final['misclassified']} events of the all-events test set misclassified\n")
        iterations = min(arguments.iterations, 50)
        print(table_one_markdown(table_one([{"collisions": records}], iterations), iterations))
    if sink is not None and sink.save is not None:
        print(f"\nthe run in Rerun: {arguments.rerun_save} "
              f"(open it with: scripts/ros-env rerun {arguments.rerun_save})")
    if arguments.record:
        print(f"every topic of the run: the rosbag2 MCAP bag {arguments.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
