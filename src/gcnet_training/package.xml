<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gcnet_training</name>
  <version>0.1.0</version>
  <description>Offline pipeline: energy-optimal OCP, datasets, G&amp;CNet training, ONNX export, evaluation (no rclpy).</description>
  <maintainer email="dev@gcnet-flight.invalid">gcnet-flight developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>quad_model</exec_depend>
  <exec_depend>gcnet_controller</exec_depend>
  <exec_depend>python3-casadi</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-onnx</exec_depend>
  <exec_depend>python3-onnxruntime</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
