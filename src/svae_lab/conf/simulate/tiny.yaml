# A few short runs for the test suite (built once per test session): with this seed every
# situation occurs in at least three runs (tests/unit/simulate/test_simulate.py checks it), and it generates
# in well under two seconds.
name: tiny
seed: 23
n_runs: 12
run_steps: [40, 60]
events:
  anomalies_per_minute: 20.0
  settle_s: 1.5
  hold_s: [1.0, 2.0]
  obstacle_distance_m: [0.8, 1.2]
  weights: {row_collision: 0.34, untraversable_obstacle: 0.33, traversable_obstacle: 0.33}
