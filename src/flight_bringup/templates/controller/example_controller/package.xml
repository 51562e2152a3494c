<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>example_controller</name>
  <version>0.1.0</version>
  <description>A controller plug-in of the flight stack (made from its template)</description>
  <maintainer email="you@your.domain.invalid">you</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>flight_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>quad_model</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>quad_sim</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
