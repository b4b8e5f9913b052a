# A second, hypothetical robot: a wider platform with a 360° scanner (720 beams at 0.5°), larger
# wheels and three classes. It exists so that nothing downstream hard-codes TerraSentia.
defaults:
  - base_robot   # the schema (svae_lab.core.config): keys and types checked when composed
  - _self_

name: orchard_scout
lidar:
  n_beams: 720
  angle_min_deg: -180.0
  angle_increment_deg: 0.5
  range_max_m: 25.0
  range_units: m
  rate_hz: 20.0
  range_noise_m: 0.015
  dropout_prob: 0.02
encoders:
  counts_per_rev: 128
  wheel_radius_m: 0.12
body:
  width_m: 0.45
  length_m: 0.7
  lidar_offset_m: 0.2
  cruise_speed_mps: 0.5
  max_speed_mps: 0.9
system_rate_hz: 4.0
clip_m: 2.5
sectors_deg: [[-45.0, -15.0], [-15.0, 15.0], [15.0, 45.0]]
class_names: [normal, collision, obstacle]
# Both obstacle kinds are one class on this robot.
event_classes:
  normal: normal
  row_collision: collision
  untraversable_obstacle: obstacle
  traversable_obstacle: obstacle
balance:
  normal: {keep: 0.2, copies: 1}
  collision: {keep: 1.0, copies: 2}
  obstacle: {keep: 1.0, copies: 2}
ros:
  scan_topic: /scan
  wheel_topic: /wheel_speeds
  wheel_type: std_msgs/msg/Float32MultiArray
  wheel_left_field: data[0]
  wheel_right_field: data[1]
  wheel_units: m/s
  wheel_alignment: interpolate
  reset_gap_s: 0.75   # three system periods
