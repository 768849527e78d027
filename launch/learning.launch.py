"""The stack's nodes with one parameters file, for `ros2 launch uav_collision_learning learning.launch.py`.

Arguments: ``namespace`` (the whole stack moves there, its /clock too), ``use_sim_time`` (default true: every
node follows grid_sim's /clock), ``params_file``, ``iterations`` (the learner stops resetting the world after
that many; 0: never), ``frame_prefix`` (of grid_sim's frames, e.g. uav1/), ``checkpoint_dir`` and ``record``
(a new folder to record every topic to; empty: no bag). rerun_viz records to rerun_run.rrd in the working
directory. ``uavs`` (default 1): a fleet, a grid_sim and a random_walk for each UAV in ``<namespace>/uav<i>``
(frames ``uav<i>/``; ``maps:=each`` gives each its own random map) and one learner for them all, following
uav0's clock, as ``stack --uavs``."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from collision_learner.ros.fleet_layout import uav_node
from uav_collision_common.interface import UAVS

PACKAGE = "uav_collision_learning"


def generate_launch_description():
    default_parameters = os.path.join(get_package_share_directory(PACKAGE), "config", "stack.yaml")
    arguments = {
        "namespace": ("", "ROS namespace of the whole stack, e.g. /uav1"),
        "use_sim_time": ("true", "follow grid_sim's /clock (simulated time) in every node"),
        "params_file": (default_parameters, "parameters of every node"),
        "iterations": ("0", "iterations after which the learner stops resetting the world (0: never)"),
        "frame_prefix": ("", "prefix of grid_sim's frames (odom, base_link, range_sensor), e.g. uav1/"),
        "checkpoint_dir": ("learner_checkpoint", "the learner's checkpoint folder"),
        "record": ("", "a new folder to record every topic to (rosbag2 MCAP); empty: no bag"),
        "uavs": ("1", f"UAVs learning together, 1 to {UAVS.high}: each in <namespace>/uav<i>, one learner for all"),
        "maps": ("same", "a fleet's maps: 'same' for all, or 'each' its own (grid_sim's seed plus the UAV's number)"),
    }
    config = {name: LaunchConfiguration(name) for name in arguments}
    sim_time = {"use_sim_time": ParameterValue(config["use_sim_time"], value_type=bool)}
    fleet_size = {"uavs": ParameterValue(config["uavs"], value_type=int)}
    extra = {
        "learner": {"iterations": ParameterValue(config["iterations"], value_type=int),
                    "checkpoint_dir": config["checkpoint_dir"], **fleet_size},
        "rerun_viz": fleet_size,
    }
    # a fleet's learner and watchers follow uav0's simulated clock
    clock = PythonExpression(["'uav0/clock' if int('", config["uavs"], "') > 1 else 'clock'"])

    def node(name, condition=None, **parameters):
        return Node(package=PACKAGE, executable=name, name=name, namespace=config["namespace"], output="screen",
                    parameters=[config["params_file"], sim_time, extra.get(name, {}), parameters],
                    remappings=[("/clock", clock)], condition=condition)

    def uav_nodes(context):
        """The simulators and controllers: how many there are depends on uavs, so it is read here."""
        given, maps = config["uavs"].perform(context), config["maps"].perform(context)
        if not given.isdigit() or not 1 <= int(given) <= UAVS.high or maps not in ("same", "each"):
            raise ValueError(f"uavs:={given} maps:={maps}: expected uavs from 1 to {UAVS.high}, maps same or each")
        uavs = int(given)
        params_file, namespace = config["params_file"].perform(context), config["namespace"].perform(context)
        if uavs == 1:
            return [Node(package=PACKAGE, executable="grid_sim", name="grid_sim", namespace=namespace,
                         output="screen", remappings=[("/clock", "clock")],
                         parameters=[params_file, sim_time, {"frame_prefix": config["frame_prefix"]}]),
                    node("random_walk")]
        nodes = []
        for index in range(uavs):
            for name in ("grid_sim", "random_walk"):
                uav, parameters, remappings = uav_node(name, namespace, index, uavs, params_file, maps)
                nodes.append(Node(package=PACKAGE, executable=name, name=name, namespace=uav, output="screen",
                                  parameters=[params_file, sim_time, parameters],
                                  remappings=[("/clock", "clock"), *remappings.items()]))
        return nodes

    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in arguments.items()],
        *[node(name) for name in ("learner", "rerun_viz")],
        OpaqueFunction(function=uav_nodes),
        node("record", condition=IfCondition(PythonExpression(["'", config["record"], "' != ''"])),
             path=config["record"], **fleet_size),
    ])
