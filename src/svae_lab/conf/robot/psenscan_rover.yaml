# A hypothetical LiDAR-only robot: a Pilz PSENscan safety laser scanner (275° at 0.1°, one
# 30 ms revolution published as 6 LaserScan fragments) and no wheel encoders. x_l is the four
# sector means alone (svae_lab.data.features); docs/how-to/lidar-only-and-fragmented-scans.md.
defaults:
  - base_robot   # the schema (svae_lab.core.config): keys and types checked when composed
  - _self_

name: psenscan_rover
lidar:
  n_beams: 2750
  angle_min_deg: -137.5
  angle_increment_deg: 0.1
  range_max_m: 5.5
  range_units: m
  rate_hz: 33.333333   # one revolution per 30 ms
  range_noise_m: 0.02
  dropout_prob: 0.01
encoders: null   # no wheel encoders
body:
  width_m: 0.4
  length_m: 0.6
  lidar_offset_m: 0.2
  cruise_speed_mps: 0.4
  max_speed_mps: 0.8
system_rate_hz: 5.0
clip_m: 1.8
sectors_deg: [[-30.0, -15.0], [-15.0, 0.0], [0.0, 15.0], [15.0, 30.0]]
class_names: [normal, row_collision, untraversable_obstacle, traversable_obstacle]
ros:
  scan_topic: /laser_1/scan
  scan_fragments: assemble
  wheel_topic: null
  label_topic: /svae_lab/label
  reset_topic: /svae_lab/reset
  reset_gap_s: 0.6
