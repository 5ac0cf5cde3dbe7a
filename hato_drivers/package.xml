<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hato_drivers</name>
  <version>0.1.0</version>
  <description>UR5e (ur_rtde), Psyonic Ability Hand (serial) and RealSense driver nodes for the HATO rig.</description>
  <maintainer email="maintainers@hato.dev">hato maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hato</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>hato_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-ur-rtde-pip</exec_depend>
  <exec_depend>python3-pyrealsense2-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
