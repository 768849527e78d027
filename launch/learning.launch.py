"""The stack's nodes with one parameters file, for `ros2 launch uav_collision_learning learning.launch.py`.

Arguments: ``namespace`` (the whole stack moves there, its /clock too), ``use_sim_time`` (true, the only value:
every node follows grid_sim's /clock, and false is refused with the reason), ``params_file``, ``iterations``
(the learner stops resetting the world after that many; 0: never), ``frame_prefix`` (of grid_sim's frames, e.g.
uav1/; by default the namespace's, so two launched UAVs never share a frame), ``checkpoint_dir`` and ``record``
(a new folder to record every topic to; empty: no bag). rerun_viz records to rerun_run.rrd in the working
directory. ``uavs`` (default 1): a fleet, a grid_sim and a random_walk for each UAV in ``<namespace>/uav<i>``
(frames ``uav<i>/``; ``maps:=each`` gives each its own random map) and one learner for them all, following uav0's
clock, as ``stack --uavs``.

Every argument is read as text and checked here (never evaluated): a bad one stops the launch with one line
before any node starts. The learner is a managed node: the launch starts it unconfigured, and a
``lifecycle_manager`` beside it brings it up, configure and then activate, as Nav2's does."""

import argparse
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch_ros.actions import Node

from collision_learner.core.run_settings import ITERATIONS
from collision_learner.ros.fleet_layout import fleet_clock, uav_node
from uav_collision_common.interface import UAVS
from uav_collision_common.simulated_time import WHY

PACKAGE = "uav_collision_learning"


def arguments() -> dict:
    return {
        "namespace": ("", "ROS namespace of the whole stack, e.g. /uav1"),
        "use_sim_time": ("true", "every node follows grid_sim's /clock (simulated time); true is the only value"),
        "params_file": (os.path.join(get_package_share_directory(PACKAGE), "config", "stack.yaml"),
                        "parameters of every node"),
        "iterations": ("0", "iterations after which the learner stops resetting the world (0: never)"),
        "frame_prefix": ("", "prefix of grid_sim's frames (odom, base_link, range_sensor), e.g. uav1/; empty: the "
                             "namespace's"),
        "checkpoint_dir": ("learner_checkpoint", "the learner's checkpoint folder"),
        "record": ("", "a new folder to record every topic to (rosbag2 MCAP); empty: no bag"),
        "uavs": ("1", f"UAVs learning together, 1 to {UAVS.high}: each in <namespace>/uav<i>, one learner for all"),
        "maps": ("same", "a fleet's maps: 'same' for all, or 'each' its own (grid_sim's seed plus the UAV's number)"),
    }


def checked(context) -> dict:
    """The launch arguments' text, the numbers and flags among them checked; ValueError names a bad one."""
    given = {name: context.launch_configurations[name] for name in arguments()}
    for setting in (UAVS, ITERATIONS):         # as strictly as the nodes check them, so no node refuses it later
        try:
            setting.parse(given[setting.name])
        except argparse.ArgumentTypeError as error:
            raise ValueError(f"{setting.name}:={given[setting.name]!r}: {error}") from None
    if given["use_sim_time"] != "true":
        raise ValueError(f"use_sim_time:={given['use_sim_time']!r}: {WHY}")
    if given["maps"] not in ("same", "each"):
        raise ValueError(f"maps:={given['maps']!r}: expected same or each")
    return given


WATCHERS = ("rerun_viz", "record")     # they only listen: the run goes on without them


def ends_the_run(node: Node) -> RegisterEventHandler:
    """A node the run needs that exits with an error ends the launch, non-zero, in one line naming it; without it
    the launch waited for ever (the lifecycle manager for a learner that was gone)."""
    def on_exit(event, context):
        if event.returncode and not context.is_shutdown:
            raise RuntimeError(f"{node.node_name} exited with code {event.returncode}, and the run cannot go on "
                               f"without it (its own line above says why)")
    return RegisterEventHandler(OnProcessExit(target_action=node, on_exit=on_exit))


def stack_nodes(context) -> list:
    """Every node: how many there are, and what each is told, depends on the arguments, so they are read here."""
    nodes = launched_nodes(checked(context))
    return [node for _, node in nodes] + [ends_the_run(node) for name, node in nodes if name not in WATCHERS]


def launched_nodes(given: dict) -> list:
    """(name, Node) of every node the arguments ask for."""
    uavs, namespace, params_file = int(given["uavs"]), given["namespace"], given["params_file"]
    clock = [("/clock", fleet_clock(uavs))]

    def node(name, *parameters, node_namespace=namespace, remappings=clock):
        return name, Node(package=PACKAGE, executable=name, name=name, namespace=node_namespace, output="screen",
                          parameters=[params_file, *parameters], remappings=remappings)

    fleet = {"uavs": uavs}
    nodes = [node("learner", {"iterations": int(given["iterations"]), "checkpoint_dir": given["checkpoint_dir"],
                              "autostart": False, **fleet}),
             node("lifecycle_manager", {"node_names": "learner"}),
             node("rerun_viz", fleet)]
    if given["record"]:
        nodes.append(node("record", {"path": given["record"], **fleet}))
    if uavs == 1:
        prefix = given["frame_prefix"] or (f"{namespace.strip('/')}/" if namespace.strip("/") else "")
        return nodes + [node("grid_sim", {"frame_prefix": prefix}, remappings=[("/clock", "clock")]),
                        node("random_walk")]
    for index in range(uavs):
        for name in ("grid_sim", "random_walk"):
            uav, parameters, remappings = uav_node(name, namespace, index, uavs, params_file, given["maps"])
            nodes.append(node(name, parameters, node_namespace=uav,
                              remappings=[("/clock", "clock"), *remappings.items()]))
    return nodes


def generate_launch_description():
    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in arguments().items()],
        OpaqueFunction(function=stack_nodes),
    ])
