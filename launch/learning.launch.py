"""The stack's nodes with one parameters file, for `ros2 launch uav_collision_learning learning.launch.py`.

Arguments: ``namespace`` (the whole stack moves there, its /clock too), ``use_sim_time`` (default true: every
node follows grid_sim's /clock), ``params_file``, ``iterations`` (the learner stops resetting the world after
that many; 0: never), ``frame_prefix`` (of grid_sim's frames, e.g. uav1/), ``checkpoint_dir`` and ``record``
(a new folder to record every topic to; empty: no bag). rerun_viz records to rerun_run.rrd in the working
directory."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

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
    }
    config = {name: LaunchConfiguration(name) for name in arguments}
    sim_time = {"use_sim_time": ParameterValue(config["use_sim_time"], value_type=bool)}
    extra = {
        "grid_sim": {"frame_prefix": config["frame_prefix"]},
        "learner": {"iterations": ParameterValue(config["iterations"], value_type=int),
                    "checkpoint_dir": config["checkpoint_dir"]},
    }

    def node(name, condition=None, **parameters):
        return Node(package=PACKAGE, executable=name, name=name, namespace=config["namespace"], output="screen",
                    parameters=[config["params_file"], sim_time, extra.get(name, {}), parameters],
                    remappings=[("/clock", "clock")], condition=condition)

    return LaunchDescription([
        *[DeclareLaunchArgument(name, default_value=default, description=description)
          for name, (default, description) in arguments.items()],
        *[node(name) for name in ("grid_sim", "learner", "rerun_viz", "random_walk")],
        node("record", condition=IfCondition(PythonExpression(["'", config["record"], "' != ''"])),
             path=config["record"]),
    ])
