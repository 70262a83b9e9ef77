<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dfps_nav</name>
  <version>0.1.0</version>
  <description>
    DFPS-Nav local planner: a failure-aversion-learned navigation policy served as a ROS 2 node
    (drop-in for Nav2's controller_server: subscribes scan/odom/plan/tf, serves follow_path, publishes cmd_vel).
  </description>
  <maintainer email="dfps-nav@example.invalid">dfps-nav maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <!-- Built by colcon with colcon-ros-cargo and cargo-ament-build (the command is the first one in
       launch_docs/README.md), or without colcon by launch_docs/install.sh. No buildtool_depend: both are
       installed with pip and cargo, not from a ROS distribution, so rosdep has no key for them.
       XML comments must not contain two hyphens in a row: write no command-line options in here. -->

  <!-- Runtime: the message packages whose types the node speaks on the wire (no C++ linkage: the node
       serialises them itself), and the launch system for launch/local_planner.launch.py. -->
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>nav2_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
