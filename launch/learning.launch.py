"""The nodes of the stack with one parameters file (for a full ROS 2 install: ros2 launch); rerun_viz records
to rerun_run.rrd in the working directory."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default_parameters = os.path.join(get_package_share_directory("uav_collision_learning"), "config", "stack.yaml")
    parameters = LaunchConfiguration("params_file")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_parameters,
                              description="parameters of grid_sim, learner, random_walk and rerun_viz"),
        *[Node(package="uav_collision_learning", executable=name, name=name, parameters=[parameters], output="screen")
          for name in ("grid_sim", "learner", "rerun_viz", "random_walk")],
    ])
