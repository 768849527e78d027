<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>uav_collision_learning</name>
  <version>0.1.0</version>
  <description>A simulated UAV in a grid world that learns to avoid collisions online from its own
    collisions: range-window events, a dynamic dataset and an LSTM classifier that vetoes forward moves.</description>
  <maintainer email="maintainers@uav-collision-learning.invalid">uav_collision_learning maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-torch</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
