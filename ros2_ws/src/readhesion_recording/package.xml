<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>readhesion_recording</name>
  <version>0.1.0</version>
  <description>MCAP recording of the graph: the rosbag2/MCAP writer, the recorder node, recovery of truncated bags, replay.</description>
  <maintainer email="maintainers@readhesion-hil.org">readhesion-hil maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>readhesion_msgs</exec_depend>
  <exec_depend>readhesion_common</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-websockets</exec_depend>
  <!-- mcap (recovery) and foxglove-sdk (the live view) have no rosdep key: pinned in
       scripts/requirements.lock -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
