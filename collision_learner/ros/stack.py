"""``stack``: grid_sim, learner and random_walk as three processes (and rerun_viz, the live view, and record,
the bag recorder), until N iterations or Ctrl-C. With ``--uavs N``, a fleet: a grid_sim and a random_walk for
each UAV in its namespace uav0, uav1, ..., and one learner for them all.

Prints the progress from ``learner/status``; at the end asks the learner to save its checkpoint (model
and memory) and prints the best metrics next to the paper's Table I.
"""

import argparse
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import rclpy
from ament_index_python.packages import PackageNotFoundError
from rclpy.exceptions import ParameterException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions

from collision_learner.core.run_settings import CHECKPOINT_DIR, FRESH, RUN_ITERATIONS
from collision_learner.ros.fleet_layout import fleet_clock, node_parameters, ros_arguments, uav_node
from collision_learner.ros.stack_monitor import StackMonitor
from collision_learner.ros.supervision import PACKAGE, exited, package_params_file, start_node, stop_nodes
from collision_learner.view.rerun_sink import RerunSink, add_sink_options, sink_of
from uav_collision_common.bring_up import ANSWER_TIMEOUT, BringUp
from uav_collision_common.delivery import use_prompt_heartbeats
from uav_collision_common.diagnostics import matched_in
from uav_collision_common.endpoints import subscription
from uav_collision_common.interface import TOPICS, UAVS, fleet_topics, table_name
from uav_collision_common.node_runner import stop_requests
from uav_grid_sim.motion import SPEEDS
from uav_grid_sim.settings import Setting, add_options
from uav_grid_sim.world import world_of_parameters

LISTEN_TIMEOUT_SECONDS = 60
LEARNER_GONE_SECONDS = 2.0     # a learner without its status publisher this long is gone; a dying one exits sooner
PROGRESS_EVERY = Setting("progress_every", 30.0, "with no collision learnt for this many seconds, a line says what "
                         "the learner is doing (training, exploring, or meeting nothing new)",
                         low=0.0, high=86_400.0, above_low=True)
NAMESPACE = re.compile(r"(/[A-Za-z][A-Za-z0-9_]*)+")


@dataclass(frozen=True)
class StackOptions:
    iterations: int
    params_file: str
    checkpoint_dir: str
    fresh: bool
    progress_every: float
    namespace: str
    uavs: int
    maps: str
    composed: bool
    record: str
    sink: RerunSink


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="stack", description=__doc__,
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    add_options(parser, (RUN_ITERATIONS,))
    parser.add_argument("--params-file", default="",
                        help="ROS parameters file for the three nodes (default: the package's config/stack.yaml)")
    add_options(parser, (CHECKPOINT_DIR, FRESH))
    add_sink_options(parser, "live view in Rerun (a fourth node, rerun_viz)", view_by_default=True)
    add_options(parser, (PROGRESS_EVERY,))
    parser.add_argument("--namespace", default="", help=(
        "run the whole stack in this ROS namespace, e.g. /uav1 (or uav1, from the root): its topics, services, "
        "/clock and frames (frame_prefix uav1/) move there, so stacks in different namespaces share a domain "
        "without meeting"))
    add_options(parser, (UAVS,))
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


def parse_options(argv=None) -> StackOptions:
    """The command line, checked: a bad value ends the program with one line naming it (argparse's error)."""
    parser = build_parser()
    arguments = parser.parse_args(argv)
    if arguments.composed and arguments.uavs > 1:
        parser.error(f"argument --composed: runs one UAV's nodes in this process, not a fleet's; drop --composed "
                     f"or --uavs {arguments.uavs}")
    try:
        params_file = arguments.params_file or package_params_file()
    except PackageNotFoundError:
        parser.error(f"the ROS package {PACKAGE} is not installed here: source colcon_ws/install/setup.bash")
    if not Path(params_file).is_file():
        parser.error(f"argument --params-file: no such file {params_file!r}")
    if arguments.record and Path(arguments.record).exists():
        parser.error(f"argument --record: {arguments.record!r} exists already; bags are never overwritten, "
                     f"give a new folder")
    # relative, as ROS takes it (-r __ns:=uav1): below the root, where the stack's own nodes start
    namespace = "/" + arguments.namespace if arguments.namespace and not arguments.namespace.startswith("/") \
        else arguments.namespace
    if namespace and not NAMESPACE.fullmatch(namespace):
        parser.error(f"argument --namespace: {arguments.namespace!r} is not a ROS namespace such as /uav1 or uav1")
    return StackOptions(arguments.iterations, params_file, arguments.checkpoint_dir, arguments.fresh,
                        arguments.progress_every, namespace, arguments.uavs, arguments.maps,
                        arguments.composed, arguments.record or "", sink_of(arguments))


class Stack:
    """The nodes of one run, started in order, watched until the target or a stop, and stopped in order:
    ``groups`` holds [controllers, simulators and learner, viewer and recorder], the order they stop in."""

    def __init__(self, options: StackOptions, executor, monitor: StackMonitor, interrupted):
        self.options, self.executor, self.monitor, self.interrupted = options, executor, monitor, interrupted
        self.composition = None
        if options.composed:      # it imports torch, which the stack's own process otherwise never needs
            from collision_learner.ros.composition import Composition
            self.composition = Composition(executor)
        self.groups = [[], [], []]
        self.learner_bring_up = BringUp(monitor.node, "learner", ANSWER_TIMEOUT.default)
        self.status_seen, self.status_gone_at = False, None

    def start(self, name: str, namespace: str, *parameters: str, clock: str = "clock", composed: bool = False):
        process = start_node(name, self.options.params_file, namespace, *parameters, clock=clock,
                             composition=self.composition if composed else None)
        return [] if process is None else [process]

    def start_learner(self) -> None:
        """The learner first, unconfigured (``bring_up_learner`` configures it). ValueError or ParameterException
        for a learner of this process that refuses its parameters: the stack then stops before any process."""
        options = self.options
        self.groups[1] += self.start("learner", options.namespace, "-p", f"checkpoint_dir:={options.checkpoint_dir}",
                                     "-p", f"iterations:={options.iterations}", "-p",
                                     f"fresh:={str(options.fresh).lower()}", "-p", "autostart:=false", "-p",
                                     f"uavs:={options.uavs}", clock=fleet_clock(options.uavs), composed=True)

    def start_world(self) -> None:
        """The simulators, the viewer and the recorder, once the learner is up: its subscriptions then exist
        before any simulator publishes, so DDS has matched them by the first run (made at the same moment as the
        controllers start, a UAV's first readings were lost in 1 of 2 CI runs and its fleet learnt otherwise).
        ValueError or ParameterException for a node of this process that refuses its parameters."""
        options, fleet = self.options, ["-p", f"uavs:={self.options.uavs}"]
        self.groups[1] += self.start_uav_nodes("grid_sim")
        if options.sink is not None:
            self.groups[2] += self.start("rerun_viz", options.namespace, *options.sink.parameters(), *fleet,
                                         clock=fleet_clock(options.uavs))
        if options.record:
            self.groups[2] += self.start("record", options.namespace, "-p", f"path:={Path(options.record).resolve()}",
                                         *fleet, clock=fleet_clock(options.uavs))

    def start_uav_nodes(self, name: str, **extra) -> list:
        """Each UAV's ``grid_sim`` or ``random_walk`` (``fleet_layout.uav_node``), with ``extra`` parameters."""
        started, options = [], self.options
        for index in range(options.uavs):
            uav, parameters, remappings = uav_node(name, options.namespace, index, options.uavs, options.params_file,
                                                   options.maps)
            started += self.start(name, uav, *ros_arguments({**parameters, **extra}, remappings), composed=True)
        return started

    def listeners_of(self, name: str) -> int:
        """How many of the nodes started before the controllers subscribe to topic ``name`` (a fleet's too)."""
        running = {"grid_sim", "learner", "stack", *(["rerun_viz"] if self.options.sink is not None else []),
                   *(["record"] if self.options.record else [])}
        return len(running.intersection(TOPICS[table_name(name)].subscribers))

    def failed(self) -> int:
        """A process that exited, or a node of this process that stopped itself for a fault."""
        if self.composition is not None and self.composition.exit_code():
            print("stack: a node of the stack's process stopped for a fault (its line above says which)",
                  file=sys.stderr)
            return self.composition.exit_code()
        if self.interrupted.is_set():
            return 0
        return exited(self.groups) or self.learner_gone()

    def learner_gone(self) -> int:
        """1, once said, where the learner that was up publishes its status no more: shut down (``ros2 lifecycle
        set /learner shutdown``) or cleaned up, it answers nothing, and the run would go on in silence."""
        publishing = self.monitor.node.count_publishers(self.monitor.status_topic)
        self.status_seen = self.status_seen or (self.learner_bring_up.done and publishing > 0)
        if not self.status_seen or publishing:         # its publisher discovered once (not at once after bring-up)
            self.status_gone_at = None
            return 0
        self.status_gone_at = self.status_gone_at or time.monotonic()
        if time.monotonic() - self.status_gone_at < LEARNER_GONE_SECONDS:     # a learner that exits: said as such
            return 0
        print("stack: the learner publishes no status any more (shut down or cleaned up); stopping", file=sys.stderr)
        return 1

    def spin_while(self, waiting, seconds: float) -> int:
        """Spins until ``waiting()`` is false or a stop is asked for; the exit code of a node that failed."""
        while not self.interrupted.is_set() and waiting():
            self.executor.spin_once(timeout_sec=seconds)
            self.monitor.say_what_the_learner_does()
            code = self.failed()
            if code:
                return code
        return self.failed()

    def bring_up_learner(self) -> int:
        """As Nav2's lifecycle manager does (``bring_up.BringUp``). A learner that refuses (a checkpoint it cannot
        read) has said why in its own line."""
        deadline = time.monotonic() + LISTEN_TIMEOUT_SECONDS
        bring_up = self.learner_bring_up
        code = self.spin_while(lambda: not bring_up.listening() and time.monotonic() <= deadline, 0.05)
        if code or self.interrupted.is_set():
            return code
        if not bring_up.listening():
            print(f"stack: the learner did not come up within {LISTEN_TIMEOUT_SECONDS} s; stopping", file=sys.stderr)
            return 1

        def bringing_up() -> bool:
            bring_up.step(time.monotonic())
            return not (bring_up.done or bring_up.refused)
        code = self.spin_while(bringing_up, 0.05)
        if not code and bring_up.refused:
            print(f"stack: the learner could not {bring_up.refused} (its line above says why); stopping",
                  file=sys.stderr)
            return 2
        return code

    def wait_for_listeners(self) -> int:
        """The controllers start once the learner, the viewer and the recorder listen on every topic they
        need: one discovered late would miss the first steps or phases. Listening is as the publishers see it
        (their diagnostics' matched subscriptions): the stack's own ROS graph can show a subscriber that
        grid_sim and the learner have not discovered yet (under load a viewer missed a run's first 122 steps)."""
        listeners = {name: self.listeners_of(name) for name in fleet_topics(self.options.uavs)}
        node = self.monitor.node
        publishers = {"grid_sim", "learner"}
        expected = {node.resolve_topic_name(name): count for name, count in listeners.items()
                    if count and publishers.intersection(TOPICS[table_name(name)].publishers)}
        matched, reporters = {}, set()

        def on_diagnostics(array) -> None:
            for status in array.status:
                if status.hardware_id in publishers:
                    reporters.add(status.name)
                    matched.update(matched_in(status))
        watch = subscription(node, "/diagnostics", on_diagnostics)

        def unmatched() -> bool:
            """Until every UAV's grid_sim and the learner have reported: then their topics (a world without movers
            has no movers topic) with fewer subscriptions matched than listen."""
            return len(reporters) < self.options.uavs + 1 or any(
                matched[topic] < count for topic, count in expected.items() if topic in matched)

        def waiting() -> bool:
            return time.monotonic() <= deadline and (
                any(node.count_subscribers(topic) < count for topic, count in listeners.items()) or unmatched())
        deadline = time.monotonic() + LISTEN_TIMEOUT_SECONDS
        code = self.spin_while(waiting, 0.05)
        node.destroy_subscription(watch)
        if not code and not self.interrupted.is_set() and time.monotonic() > deadline:
            print(f"stack: the learner, viewer or recorder did not come up within {LISTEN_TIMEOUT_SECONDS} s; "
                  f"stopping", file=sys.stderr)
            return 1
        return code

    def learn(self) -> int:
        """Controllers started, spins until the iterations are learnt; the exit code."""
        code = self.wait_for_listeners()
        if code or self.interrupted.is_set():
            return code
        # each UAV's commands wait for its simulator and the recorder, which it may discover a second after
        # they are up: a whole lockstep run can be over by then
        self.groups[0] += self.start_uav_nodes("random_walk", command_listeners=self.listeners_of("cmd_vel"))
        target = self.options.iterations * len(SPEEDS)
        code = self.spin_while(lambda: self.monitor.learnt < target, 0.1)
        records = self.monitor.records
        if not code and records and records[0]["collisions"] > target:     # a resumed learner past the target
            print(f"stack: the checkpoint in {self.options.checkpoint_dir} is at iteration {records[0]['iteration']} "
                  f"({records[0]['collisions']} collisions learnt), past --iterations {self.options.iterations}; "
                  f"give more iterations, or --fresh to start over", file=sys.stderr)
            return 2
        return code

    def stop(self) -> None:
        if self.composition is not None:
            self.composition.stop()
        stop_nodes(self.groups)


def run(options: StackOptions, executor, monitor: StackMonitor, interrupted) -> int:
    stack = Stack(options, executor, monitor, interrupted)
    try:
        stack.start_learner()
        code = stack.bring_up_learner()
        if not code and not interrupted.is_set():
            stack.start_world()
    except (ValueError, ParameterException) as error:      # a node of this process refused its parameters
        print(f"stack: {error}", file=sys.stderr)
        stack.stop()
        return 2
    try:
        code = code or stack.learn()
        if code:
            return code
        if interrupted.is_set():     # Ctrl-C in a terminal reaches the nodes too: they stop by themselves
            print("\nstack: interrupted", file=sys.stderr)
        else:
            monitor.save(executor)
    finally:
        stack.stop()
    return 0


def stack_world(params_file: str):
    """The world ``grid_sim`` simulates, to judge the learnt model by in the end; None where its parameters are bad
    (``grid_sim`` refuses them itself, saying which)."""
    try:
        return world_of_parameters(node_parameters(params_file, "grid_sim"))
    except (ValueError, TypeError):          # a MapError too
        return None


def main(argv=None) -> int:
    options = parse_options(argv)
    # One machine's stack keeps its DDS traffic on the machine unless told otherwise (its nodes inherit
    # this); nodes across hosts set SUBNET, or name each other in ROS_STATIC_PEERS.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_prompt_heartbeats()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)   # see node_runner.run_node: Ctrl-C only asks
    interrupted = stop_requests()
    node = rclpy.create_node("stack_monitor", namespace=options.namespace or None)
    monitor = StackMonitor(node, options.progress_every, stack_world(options.params_file))
    executor = EventsExecutor()
    executor.add_node(node)
    try:
        code = run(options, executor, monitor, interrupted)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if code:
        if code == 1:      # a fault mid-run: what it learnt until then (a refusal, 2, has said all there is)
            monitor.print_summary(options.iterations)
        return code
    monitor.print_summary(options.iterations, Path(options.checkpoint_dir) / "model.pt")
    if options.sink is not None and options.sink.save is not None and Path(options.sink.save).is_file():
        print(f"\nthe run in Rerun: {options.sink.save} (open it with: scripts/ros-env rerun {options.sink.save})")
    if options.record and Path(options.record).is_dir():
        print(f"every topic of the run: the rosbag2 MCAP bag {options.record}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
