# SLURM through Hydra's submitit launcher: `python -m svae_lab.train -m hydra/launcher=slurm …`.
# The jobs of a multirun go out as one job array; each trains with the CPUs SLURM gives it
# (SLURM_CPUS_PER_TASK threads). The launching process creates the sweep's MLflow parent run,
# relays the jobs' progress lines and waits for the array (hydra_plugins/svae_lab_slurm). Jobs must reach the
# tracking store: on more than one node, a tracking server (make server, MLFLOW_TRACKING_URI) and
# a sweep directory on a shared filesystem.
defaults:
  - submitit_slurm
  - _self_

_target_: hydra_plugins.svae_lab_slurm.launcher.SlurmLauncher
partition: null            # null: the cluster's default partition
timeout_min: 60            # per job: room for the longest, svae_uni's (docs/how-to/slurm.md)
cpus_per_task: 2
mem_gb: 4                  # room for the paper sweep's largest job, svae_uni (docs/how-to/slurm.md)
array_parallelism: 64      # jobs of the array running at once
gpus_per_node: null
name: svae_lab
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
