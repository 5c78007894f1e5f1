<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>coop_stewart_sim</name>
  <version>0.1.0</version>
  <description>Plants of the cooperative Stewart platform system: platform, object and grasp physics (physics in model/, faults, monitors and the step gate in runtime/, scenario -> plant objects in build.py, ROS wiring in nodes/).</description>
  <maintainer email="maintainers@coop-stewart.org">coop_stewart maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Exactly what the package's modules import (tests/unit/test_architecture.py checks it).
       Imports run one way: coop_stewart_control -> coop_stewart_sim -> coop_stewart_msgs. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>coop_stewart_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
