"""The nodes of the stack with one parameters file (for a full ROS 2 install: ros2 launch); rerun_viz records
to rerun_run.rrd in the working directory, and ``record:=BAG`` also records every topic to the new bag BAG."""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

PACKAGE = "uav_collision_learning"


def generate_launch_description():
    default_parameters = os.path.join(get_package_share_directory(PACKAGE), "config", "stack.yaml")
    parameters = LaunchConfiguration("params_file")
    bag = LaunchConfiguration("record")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_parameters,
                              description="parameters of grid_sim, learner, random_walk and rerun_viz"),
        DeclareLaunchArgument("record", default_value="",
                              description="a new folder to record every topic to (rosbag2 MCAP); empty: no bag"),
        *[Node(package=PACKAGE, executable=name, name=name, parameters=[parameters], output="screen")
          for name in ("grid_sim", "learner", "rerun_viz", "random_walk")],
        Node(package=PACKAGE, executable="record", name="record", parameters=[{"path": bag}], output="screen",
             condition=IfCondition(PythonExpression(["'", bag, "' != ''"]))),
    ])
