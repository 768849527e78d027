<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_collision_learning</name>
  <version>0.1.0</version>
  <description>A simulated UAV in a grid world that learns to avoid collisions online from its own
    collisions: range-window events, a dynamic dataset and an LSTM classifier that vetoes forward moves.</description>
  <maintainer email="maintainers@uav-collision-learning.invalid">uav_collision_learning maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every ROS package the code imports (test/test_layout.py checks it), so rosdep and colcon's build
       order work. The Python packages that have no rosdep key come from requirements.txt. -->
  <depend>uav_collision_msgs</depend>
  <depend>uav_collision_common</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-torch</exec_depend>

  <test_depend>ros2cli</test_depend>
  <test_depend>ros2launch</test_depend>
  <test_depend>ros2lifecycle</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
