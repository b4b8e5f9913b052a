# python -m svae_lab.evaluate --sweep KEY corruption=NAME severity=S1,S2,…  (always a multirun:
# one job per corruption × severity, each scoring every counted run of the sweep); see docs/how-to/evaluation.md.
defaults:
  - _self_
  - override hydra/launcher: joblib

sweep: ???                # the trained sweep's id (its parent run's svae_lab.sweep_id, = sweep_key)
experiment: svae_lab      # MLflow experiment of the sweep
tracking_uri: null        # null: $MLFLOW_TRACKING_URI, else the project's SQLite store
corruption: ???           # beam_dropout | blocked_sector | range_noise | encoder_bias |
                          # frozen_encoder | scan_delay (svae_lab/evaluation/corruptions.py)
severity: ???             # in the fault's unit (share, m, m/s or steps); 0 is the clean test
fault_seed: 0             # seed of the random faults (beam dropout, range noise)
threads: null             # intra-op threads per job; null shares the cores among the jobs
# A trained run already evaluated with the same fault, severity and seed (FINISHED) is skipped.
skip_finished: true

hydra:
  mode: MULTIRUN
  job:
    chdir: false
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}-${corruption}-${severity}
  launcher:
    n_jobs: -1
