# The default benchmark (docs/simulator.md): TerraSentia-like runs under a crop canopy, about 25 000
# steps at the robot's system rate, anomalies about 6–8 % of steps, untraversable rarest.
# Every key and its meaning: src/svae_lab/simulate/simulator_config.py.
name: default
seed: 0
n_runs: 80
run_steps: [200, 420]
events:
  # Normal slow-downs and brief stops: rarer and shorter than the code's defaults, so that, as in
  # the field data, a slow robot is more often an obstacle than normal driving (the calibration
  # protocol, docs/simulator.md#calibration-protocol: normal >= 96 % for the PCA + LR probe).
  slowdowns_per_minute: 0.3
  slowdown_s: [1.0, 3.0]
