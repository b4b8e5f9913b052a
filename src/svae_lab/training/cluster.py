"""What a job may use where a scheduler (SLURM) decides it; see hydra_plugins/svae_lab_slurm."""

from __future__ import annotations

import os
from typing import Any


def job_cpus(launcher: Any | None, multirun: bool) -> int | None:
    """CPUs this job may use where a scheduler decides it, else None (the caller shares the cores).

    In a SLURM job, `SLURM_CPUS_PER_TASK` (set when the job asked for `--cpus-per-task`), else the
    launcher's `cpus_per_task`; elsewhere the CPUs of this process's affinity mask when a launcher
    of submitit ran it. The machine's core count is wrong in a SLURM job: without a task plugin
    that pins CPUs, every job would see all of them.
    """
    if os.environ.get("SLURM_JOB_ID") and os.environ.get("SLURM_CPUS_PER_TASK"):
        return max(1, int(os.environ["SLURM_CPUS_PER_TASK"]))
    if multirun and launcher is not None and "cpus_per_task" in launcher:  # a submitit launcher
        if launcher.get("cpus_per_task"):
            return int(launcher["cpus_per_task"])
        return len(os.sched_getaffinity(0))
    return None
