# The default benchmark (DESIGN.md §3): TerraSentia-like runs under a crop canopy, about 25 000
# steps at the robot's system rate, anomalies about 6–8 % of steps, untraversable rarest.
# Every key and its meaning: src/svae_lab/simulate/config.py.
name: default
seed: 0
n_runs: 80
run_steps: [200, 420]
