<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>flight_campaigns</name>
  <version>0.1.0</version>
  <description>Campaigns over the flight graph: the paper's experiments, reliability, robustness maps, verdict rules.</description>
  <maintainer email="dev@gcnet-flight.invalid">gcnet-flight developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>quad_model</exec_depend>
  <exec_depend>quad_sim</exec_depend>
  <exec_depend>state_estimator</exec_depend>
  <exec_depend>gcnet_controller</exec_depend>
  <exec_depend>gcnet_training</exec_depend>
  <exec_depend>dfbc_indi</exec_depend>
  <exec_depend>flight_analysis</exec_depend>
  <exec_depend>flight_bringup</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
