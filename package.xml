<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>smc_stewart</name>
  <version>0.1.0</version>
  <description>
    Discrete-time sliding-mode control with sliding-mode disturbance observers for a 6-dof
    Stewart platform with dual-stage (DC-motor ball-screw + piezo stack) limbs: trajectory,
    limb controller and hardware/simulation bridge nodes, rosbag2-compatible MCAP recording.
  </description>
  <maintainer email="smc-stewart@example.org">smc_stewart developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <!-- Not (yet) rosdep keys: install with pip from requirements/runtime.txt:
       mcap, mcap-ros2-support, canopen, control (python-control). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
