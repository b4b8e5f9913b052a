"""The objects of one run, built from its config: threads, dataset, data module, task, model,
the trainer's arguments.

    datamodule = build_datamodule(cfg, robot); datamodule.setup()   # on dataset_path(cfg.data)
    model = build_model(cfg, build_task(robot, datamodule))
    trainer = instantiate(cfg.trainer, callbacks=..., logger=..., **trainer_args(cfg, model, tmp))

Used by `svae_lab.train`, by the sweep's cost model (`svae_lab.training.sweep`) and by the
benchmarks, so all of them build a run the same way; its callbacks and MLflow logger are in
`svae_lab.training.callbacks`.
"""

from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path
from typing import Any

import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from threadpoolctl import threadpool_limits

from svae_lab.core.robot import RobotConfig
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.models.base import FailureIdentifier
from svae_lab.models.task import TaskSpec
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.training.cluster import job_cpus


def hydra_config() -> Any | None:
    """Hydra's runtime config inside a Hydra app, else None (a test calling `train`)."""
    return HydraConfig.get() if HydraConfig.initialized() else None


def parallel_jobs(n_jobs: int | None, cores: int) -> int:
    """Jobs the joblib launcher runs at once for `hydra.launcher.n_jobs` (-1: one per core)."""
    n_jobs = int(n_jobs or 1)
    return cores if n_jobs < 0 else min(n_jobs, cores)


def thread_count(cfg: DictConfig) -> int:
    """Intra-op threads for this job: `threads`, else the CPUs SLURM gave it
    (`svae_lab.training.cluster.job_cpus`), else the cores shared among parallel local jobs."""
    if cfg.get("threads"):
        return int(cfg.threads)
    cores = os.cpu_count() or 1
    hydra_cfg = hydra_config()
    multirun = hydra_cfg is not None and hydra_cfg.mode.name == "MULTIRUN"
    if (granted := job_cpus(hydra_cfg.launcher if multirun else None, multirun)) is not None:
        return granted
    n_jobs = 1
    if multirun:
        n_jobs = parallel_jobs(hydra_cfg.launcher.get("n_jobs", 1), cores)
    return max(1, cores // n_jobs)


def limit_threads(threads: int) -> threadpool_limits:
    """Run this process's math on `threads` threads: torch's intra-op pool and the BLAS and
    OpenMP pools of numpy, SciPy and scikit-learn (threadpoolctl), which otherwise start one
    thread per core in every parallel job, and OpenBLAS threads spin while they wait: parallel
    jobs oversubscribed the cores (docs/results/benchmarks.md#training-throughput). Returns
    threadpoolctl's limiter, whose `restore_original_limits()` gives the BLAS and OpenMP pools
    back their sizes."""
    torch.set_num_threads(threads)
    return threadpool_limits(threads)


def method_name(cfg: DictConfig) -> str:
    """The model config's name (`model=…`), or its package's name outside a Hydra app."""
    hydra_cfg = hydra_config()
    if hydra_cfg is not None:
        return hydra_cfg.runtime.choices.get("model", "model")
    return cfg.model._target_.split(".")[2]  # svae_lab.models.<method>.lightning_model.<Class>


def dataset_path(data: DictConfig, robot: RobotConfig) -> Path:
    """The run-log directory `data.path`, else the simulated benchmark `data.simulator` of the
    robot, generated into `data.cache_dir` on first use and then reused."""
    if data.path is not None:
        return Path(data.path)
    return ensure_benchmark(robot, data.simulator, cache_dir=data.cache_dir, progress=True)


def build_datamodule(cfg: DictConfig, robot: RobotConfig) -> FieldDataModule:
    """The data module of `cfg.data` (its `_target_`) on `dataset_path(cfg.data, robot)`; a
    run's config recorded before `data` named its class builds a `FieldDataModule`."""
    data = OmegaConf.to_container(cfg.data, resolve=True)
    for key in ("path", "simulator", "cache_dir"):  # what dataset_path has resolved
        data.pop(key)
    data.setdefault("_target_", f"{FieldDataModule.__module__}.{FieldDataModule.__name__}")
    # A partial, called with the robot: a dataclass given to `instantiate` would become a config.
    build = instantiate(data, _partial_=True, _convert_="all")
    return build(robot, dataset_path(cfg.data, robot), seed=cfg.seed)


def build_task(robot: RobotConfig, datamodule: FieldDataModule) -> TaskSpec:
    return TaskSpec.for_robot(
        robot, datamodule.n_train, datamodule.n_train_batches, x_l_stats=datamodule.stats
    )


def build_model(cfg: DictConfig, task: TaskSpec) -> FailureIdentifier:
    """The method of `cfg.model` for `task`, its optimiser a factory (`_partial_`).

    `model.calibrate` is not the method's: the training code fits the temperature after the test.
    """
    model = OmegaConf.to_container(cfg.model, resolve=True)
    model.pop("calibrate", None)
    return instantiate(model, task=task, _convert_="object")


def planned_epochs(cfg: DictConfig, method: str, model: FailureIdentifier) -> int:
    """Epochs the Trainer runs: the method's budget (`epochs_by_method`, else
    `trainer.max_epochs`) as the method plans it (vae_mlp runs two stages, pca_mlr one epoch)."""
    return model.planned_epochs(cfg.epochs_by_method.get(method, cfg.trainer.max_epochs))


class _LightningNotices(logging.Filter):
    """Drops Lightning's per-run notices that say nothing about this run: a run prints its own
    start and end lines (`callbacks.ProgressLines`), and a sweep of 50 runs would repeat these
    50 times. A GPU found, and every warning, still show."""

    DROPPED = ("💡 Tip:", "GPU available: False", "TPU available: False", "`Trainer.fit` stopped:")

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith(self.DROPPED)


_NOTICES = _LightningNotices()
# Lightning's warnings that never apply to a run here, each seen on every job of a sweep.
_NOT_APPLICABLE = (
    # A job is one process on its CPUs; the SLURM launcher starts it, not `srun python …`.
    r"The `srun` command is available on your system but is not used",
    # pca_mlr fits in closed form (models/pca_mlr/lightning_model.py); every other method's
    # `configure_optimizers` returns its optimiser (models/base.py), so only pca_mlr meets this.
    r"`LightningModule.configure_optimizers` returned `None`",
    # Lightning 2.6's own call into torch's pytree, not the project's code.
    r"`isinstance\(treespec, LeafSpec\)` is deprecated",
)


def quiet_lightning() -> None:
    """Leave out Lightning's notices and warnings that repeat on every run and do not apply
    (above); idempotent."""
    for name in ("lightning.pytorch.utilities.rank_zero", "lightning.fabric.utilities.rank_zero"):
        logger = logging.getLogger(name)
        if _NOTICES not in logger.filters:
            logger.addFilter(_NOTICES)
    for message in _NOT_APPLICABLE:
        warnings.filterwarnings("ignore", message=f".*{message}")


def trainer_args(cfg: DictConfig, model: FailureIdentifier, root_dir: str | Path) -> dict[str, Any]:
    """What `instantiate(cfg.trainer, ...)` takes beyond the config: the epochs the method plans
    (`planned_epochs`), the run's folder `root_dir` (`default_root_dir`: where its callbacks
    write its files) and, without validation runs, no validation loop. Lightning's notices that
    do not apply are left out from here on (`quiet_lightning`)."""
    quiet_lightning()
    args = {
        "max_epochs": planned_epochs(cfg, method_name(cfg), model),
        "default_root_dir": root_dir,
    }
    if not cfg.data.val_fraction and cfg.trainer.get("limit_val_batches") is None:
        args["limit_val_batches"] = 0  # no validation runs: no validation loop
    return args
