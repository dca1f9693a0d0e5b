<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>highway_sim</name>
  <version>0.1.0</version>
  <description>2-D highway simulator for lane following at 15-45 m/s: tracks, simple and complex vehicle dynamics, lane geometry, reward and trials, a hand-coded baseline controller and a Gymnasium environment, with ROS 2 nodes around a ROS-free core.</description>
  <maintainer email="ibrl@example.com">IBRL maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ibrl_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
