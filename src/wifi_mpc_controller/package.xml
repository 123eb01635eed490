<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wifi_mpc_controller</name>
  <version>0.1.0</version>
  <description>NMPC, delay-compensated NMPC and Tube-MPC (CasADi) for a unicycle, with the feasibility analysis, plus a ROS 2 controller node.</description>
  <maintainer email="dev@wifi-nmpc.invalid">wifi-nmpc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>wifi_nmpc_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- casadi-pip: a pip key of rosdep (rosdep install runs pip); requirements-ros.txt pins it -->
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
