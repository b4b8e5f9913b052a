# python -m svae_lab.train [group=option …] [key=value …]; see docs/getting-started.md#training.
# _self_ first: the groups below, and experiment=… last of all, override this file's values.
defaults:
  - _self_
  - robot: terrasentia
  - data: default
  - model: svae
  - trainer: default
  - callbacks: default
  - tracking: mlflow
  - experiment: null
  # Parallel local jobs (joblib; hydra.launcher.n_jobs, default -1: one job per core, each with
  # cores / n_jobs threads). hydra/launcher=slurm: a SLURM job array (conf/hydra/launcher/slurm.yaml).
  - override hydra/launcher: joblib

# Seeds the weights, the batch order and the augmentation noise; the run split and the
# under-sampling use data.split_seed, fixed by default, so seeds vary only the weights (paper §4.3).
seed: 0
# Intra-op threads per job; null shares the machine's cores among the parallel jobs of a sweep.
threads: null
# Keep freed memory in the process (glibc) instead of page-faulting svae_uni's 62 MB gradients
# afresh every step; same results, faster svae_uni steps, more peak memory (svae_lab/training/allocator.py).
reuse_freed_memory: true
# Training budget per method, in epochs, overriding trainer.max_epochs (e.g. {svae_uni: 10}).
epochs_by_method: {}
# Reproduce profiles: a restarted sweep with the same key reuses its MLflow parent run, and with
# skip_finished a run whose config (and data) already FINISHED there is not trained again.
sweep_key: null
skip_finished: false
profile: null             # a note shown first in the sweep's report (e.g. what a quick profile cuts)
# Model selection. null (default): the last epoch is tested, as in the paper (a training and a
# test set, no validation, §4.2) and the authors' code; selecting the best epoch on a small
# validation split picked early epochs whose untraversable recall had collapsed (docs/results/
# parity.md). val/avg_acc or val/kappa: the epoch with the best value on the validation runs
# (needs data.val_fraction > 0), returned to sweepers.
select_metric: null

# Scores beyond the paper (svae_lab/evaluation; docs/how-to/evaluation.md).
evaluation:
  tolerance_s: 1.0        # a detection counts up to this long after an episode's onset
  decision:               # the held decision (svae_lab/deploy/decision.py): a k-of-n debounce,
    hold_s: 0.0           # then the appendix-B reset hold (0: the reset step only, as the paper)
    max_gap_s: null
    debounce_k: 2
    debounce_n: 3

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${hydra:runtime.choices.model}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}-${hydra:runtime.choices.model}-seed${seed}
  callbacks:
    mlflow_sweep:
      _target_: svae_lab.training.sweep.SweepCallback
