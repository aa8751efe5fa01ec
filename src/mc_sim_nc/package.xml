<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mc_sim_nc</name>
  <version>0.1.0</version>
  <description>mc-sim NC core: G-code tokenizer, dialect tables, interpreter and interpolator (pure Python, no rclpy).</description>
  <maintainer email="mc-sim@example.org">mc-sim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>mc_sim_core</exec_depend>
  <exec_depend>mc_sim_process</exec_depend>  <!-- five_axis_path: the frames of the TCP kinematics -->

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
