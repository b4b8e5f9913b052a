# TerraSentia (EarthSense), the robot of the paper: Hokuyo UST-10LX, 270° at 0.25°, 40 Hz;
# Hall-effect wheel encoders with 64 counts per revolution; labels at the 5 Hz system rate.
defaults:
  - base_robot   # the schema (svae_lab.core.config): keys and types checked when composed
  - _self_

name: terrasentia
lidar:
  n_beams: 1080
  angle_min_deg: -135.0
  angle_increment_deg: 0.25
  range_max_m: 30.0
  range_units: m
  rate_hz: 40.0
  range_noise_m: 0.01
  dropout_prob: 0.01
encoders:
  counts_per_rev: 64
  wheel_radius_m: 0.085
body:
  width_m: 0.31
  length_m: 0.52
  lidar_offset_m: 0.15
  cruise_speed_mps: 0.35
  max_speed_mps: 0.6
system_rate_hz: 5.0
clip_m: 1.8
# Paper §4.1: [π/3, 5π/12] … [7π/12, 2π/3] with π/2 straight ahead = these, from straight ahead.
sectors_deg: [[-30.0, -15.0], [-15.0, 0.0], [0.0, 15.0], [15.0, 30.0]]
# The paper's numbering: 0 normal, 1 row collision, 2 untraversable, 3 traversable obstacle.
class_names: [normal, row_collision, untraversable_obstacle, traversable_obstacle]
event_classes:
  normal: normal
  row_collision: row_collision
  untraversable_obstacle: untraversable_obstacle
  traversable_obstacle: traversable_obstacle
# Training-set balancing (paper §4.2; copies as in the authors' code).
balance:
  normal: {keep: 0.142857, copies: 1}
  row_collision: {keep: 1.0, copies: 2}
  untraversable_obstacle: {keep: 1.0, copies: 3}
  traversable_obstacle: {keep: 1.0, copies: 2}
# ROS topics of its bags and of the detector node (docs/how-to/ros-node.md); the scan topic is the one the
# authors' later detector (PAAD) subscribes to.
ros:
  scan_topic: /terrasentia/scan
  scan_first_beam: null
  wheel_topic: /terrasentia/wheel_states
  wheel_type: sensor_msgs/msg/JointState
  wheel_left_field: velocity[0]
  wheel_right_field: velocity[1]
  wheel_units: rad/s
  wheel_alignment: latest
  wheel_max_age_s: 0.5
  label_topic: /svae_lab/label
  reset_topic: /svae_lab/reset
  reset_gap_s: 0.6   # three system periods, as for the authors' logs
