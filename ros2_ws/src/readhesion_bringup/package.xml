<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>readhesion_bringup</name>
  <version>0.1.0</version>
  <description>Scenarios, the graph planner and runner (in-process or one process per node), the driver stage and the readhesion command line.</description>
  <maintainer email="maintainers@readhesion-hil.org">readhesion-hil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>readhesion_msgs</exec_depend>
  <exec_depend>readhesion_common</exec_depend>
  <exec_depend>readhesion_recording</exec_depend>
  <exec_depend>readhesion_analysis</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>traction_plant</exec_depend>
  <exec_depend>encoder_emulator</exec_depend>
  <exec_depend>readhesion_controller</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- foxglove-sdk (the layout's types) has no rosdep key: pinned in
       scripts/requirements.lock -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
