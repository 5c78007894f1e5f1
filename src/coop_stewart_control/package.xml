<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypenslocation="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>coop_stewart_control</name>
  <version>0.1.0</version>
  <description>Controllers of the cooperative Stewart platform system: adaptive object-level position control, internal-force control, coordinator (numeric core in core/, ROS wiring in nodes/).</description>
  <maintainer email="maintainers@coop-stewart.org">coop_stewart maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Exactly what the package's modules import (tests/unit/test_architecture.py checks it).
       Imports run one way: coop_stewart_control -> coop_stewart_sim -> coop_stewart_msgs. -->
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>coop_stewart_msgs</exec_depend>
  <exec_depend>coop_stewart_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
