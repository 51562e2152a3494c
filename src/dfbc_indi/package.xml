<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dfbc_indi</name>
  <version>0.1.0</version>
  <description>DFBC baseline: minimum-snap trajectories (pure) tracked by cascaded INDI (pure), and a thin rclpy node.</description>
  <maintainer email="dev@gcnet-flight.invalid">gcnet-flight developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>quad_model</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>flight_ros</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
