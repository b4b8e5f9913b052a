<?xml version="1.0"?>
<!-- A ROS package only so that roslaunch finds the launch file and the node; the code is the
     svae_lab Python package (src/svae_lab/ros), run in the project's venv. -->
<package format="2">
  <name>svae_lab</name>
  <version>0.1.0</version>
  <description>The svae_lab failure detector (an exported bundle) as a ROS 1 node.</description>
  <maintainer email="svae_lab@localhost">svae_lab</maintainer>
  <license>see the svae_lab repository</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
</package>
