<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_collision_common</name>
  <version>0.1.0</version>
  <description>What every node of uav_collision_learning shares and neither the world nor the learning owns:
    the stack's interface table (topics, services, QoS), endpoints made from it, settings written once
    (each a ROS parameter and a command-line option), and the node runner.</description>
  <maintainer email="maintainers@uav-collision-learning.invalid">uav_collision_learning maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
