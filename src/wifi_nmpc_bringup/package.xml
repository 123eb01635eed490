<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>wifi_nmpc_bringup</name>
  <version>0.1.0</version>
  <description>Scenarios, batch experiments, graph orchestration, MCAP recording, replay and analysis of wifi-nmpc.</description>
  <maintainer email="dev@wifi-nmpc.invalid">wifi-nmpc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>wifi_nmpc_common</exec_depend>
  <exec_depend>wifi6_link_emulator</exec_depend>
  <exec_depend>unicycle_sim</exec_depend>
  <exec_depend>wifi_mpc_controller</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- pip keys of rosdep (rosdep install runs pip; requirements-ros.txt pins them):
       python3-rosbags-pip, and mcap-ros2-support whose pip package depends on mcap -->
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <!-- scenario.launch.py (ros2 launch); not needed by orchestrate -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
