<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ibrl_controller</name>
  <version>0.1.0</version>
  <description>Instance-based reinforcement learning controller (Forbes &amp; Andre): a ROS-free learner (kernel-regression Q over stored instances, learned metric, instance averaging, beam-search argsup), a DBN model with prioritized sweeping, the controller and planner nodes, bag recording and replay, Rerun visualisation and the ibrl command line.</description>
  <maintainer email="ibrl@example.com">IBRL maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ibrl_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>highway_sim</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
