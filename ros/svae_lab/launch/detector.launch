<!-- The svae_lab detector node (docs/how-to/ros-node.md):
       ROS_PACKAGE_PATH=$PWD/ros roslaunch svae_lab detector.launch bundle:=$PWD/bundles/svae
     Empty arguments keep the defaults: the robot of the bundle, and that robot's ros.* topics. -->
<launch>
  <arg name="bundle" doc="the bundle folder (absolute path)" />
  <arg name="robot" default="" doc="a conf/robot name or file; empty: the bundle's robot" />
  <arg name="scan_topic" default="" doc="empty: the robot config's ros.scan_topic" />
  <arg name="wheel_topic" default="" doc="empty: the robot config's ros.wheel_topic" />
  <arg name="reset_topic" default="" doc="empty: the robot config's ros.reset_topic" />
  <arg name="class_topic" default="/svae_lab/class" />
  <arg name="probabilities_topic" default="/svae_lab/probabilities" />
  <arg name="decision_topic" default="/svae_lab/decision" />
  <arg name="latency_log" default="" doc="a CSV of each scan's latency; empty: none" />
  <arg name="log_every" default="100" doc="a latency summary every this many scans" />
  <arg name="threads" default="1" doc="ONNX Runtime threads" />

  <node pkg="svae_lab" type="detector_node" name="svae_lab_detector" output="screen"
        required="true">
    <param name="bundle" value="$(arg bundle)" />
    <param name="robot" value="$(arg robot)" if="$(eval robot != '')" />
    <param name="scan_topic" value="$(arg scan_topic)" if="$(eval scan_topic != '')" />
    <param name="wheel_topic" value="$(arg wheel_topic)" if="$(eval wheel_topic != '')" />
    <param name="reset_topic" value="$(arg reset_topic)" if="$(eval reset_topic != '')" />
    <param name="class_topic" value="$(arg class_topic)" />
    <param name="probabilities_topic" value="$(arg probabilities_topic)" />
    <param name="decision_topic" value="$(arg decision_topic)" />
    <param name="latency_log" value="$(arg latency_log)" />
    <param name="log_every" value="$(arg log_every)" />
    <param name="threads" value="$(arg threads)" />
  </node>
</launch>
