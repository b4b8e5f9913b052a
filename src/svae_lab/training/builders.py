"""The objects of one run, built from its config: threads, dataset, data module, task, model,
trainer.

    datamodule = build_datamodule(cfg, robot); datamodule.setup()   # on dataset_path(cfg.data)
    model = build_model(cfg, build_task(robot, datamodule))
    logger = RunLogger(run_id=run.run_id, tracking_uri=run.client.tracking_uri)  # or False
    trainer, best = build_trainer(cfg, method, model, logger, root_dir=tmp)

Used by `svae_lab.train`, by the sweep's cost model (`svae_lab.training.sweep`) and by the
benchmarks, so all of them build a run the same way. `svae_lab.tracking.store` is MLflow alone:
Lightning's logger is here, so that what only reads the store (the report, export) does not import
Lightning.
"""

from __future__ import annotations

import logging
import os
import warnings
from pathlib import Path
from typing import Any

import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from lightning.pytorch.loggers import MLFlowLogger
from omegaconf import DictConfig, OmegaConf
from threadpoolctl import threadpool_limits

from svae_lab.core.robot import RobotConfig
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.models.base import FailureIdentifier
from svae_lab.models.task import TaskSpec
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.training.cluster import job_cpus
from svae_lab.training.progress_bar import ThrottledProgressBar
from svae_lab.training.selection import BestWeights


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
    """The data module on `dataset_path(cfg.data, robot)`."""
    data = OmegaConf.to_container(cfg.data, resolve=True)
    for key in ("path", "simulator", "cache_dir"):  # what dataset_path has resolved
        data.pop(key)
    return FieldDataModule(robot, dataset_path(cfg.data, robot), seed=cfg.seed, **data)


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


def progress_callbacks(trainer_args: dict[str, Any]) -> list[ThrottledProgressBar]:
    """The progress bar, throttled, where the trainer config enables one (Lightning's default)."""
    return [ThrottledProgressBar()] if trainer_args.get("enable_progress_bar", True) else []


def planned_epochs(cfg: DictConfig, method: str, model: FailureIdentifier) -> int:
    """Epochs the Trainer runs: the method's budget (`epochs_by_method`, else
    `trainer.max_epochs`) as the method plans it (vae_mlp runs two stages, pca_mlr one epoch)."""
    return model.planned_epochs(cfg.epochs_by_method.get(method, cfg.trainer.max_epochs))


class _LightningNotices(logging.Filter):
    """Drops Lightning's per-run notices that say nothing about this run: a run prints its own
    start and end lines (`sweep_progress`), and a sweep of 50 runs would repeat these 50 times.
    A GPU found, and every warning, still show."""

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


class RunLogger(MLFlowLogger):
    """Lightning's MLflow logger on an existing run, leaving the run's status to `train`.

    `MLFlowLogger.finalize` marks the run FINISHED at the end of `fit`, before the test metrics
    and the artefacts are written: a job killed in between would look finished, and a restarted
    sweep would skip it. `train` sets FINISHED (or FAILED) itself, as its last step
    (`tracking.RunRecord.running`). Here rather than in `tracking`, so that the commands that
    read the store without training (the report, export) do not import Lightning.
    """

    def finalize(self, status: str = "success") -> None:
        """Leave the run open (no checkpoints are logged as models here)."""


def build_trainer(
    cfg: DictConfig, method: str, model: FailureIdentifier, logger: Any, root_dir: Path
) -> tuple[L.Trainer, BestWeights | None]:
    """The Trainer of `cfg.trainer` with the selection of `cfg.select_metric`; without one
    (`select_metric: null`, the paper's protocol) no selection: the last epoch is tested."""
    quiet_lightning()
    trainer_args = OmegaConf.to_container(cfg.trainer, resolve=True)
    trainer_args.pop("max_epochs")
    best = BestWeights(cfg.select_metric) if cfg.select_metric is not None else None
    if not cfg.data.val_fraction and trainer_args.get("limit_val_batches") is None:
        trainer_args["limit_val_batches"] = 0  # no validation runs: no validation loop
    trainer = L.Trainer(
        max_epochs=planned_epochs(cfg, method, model),
        logger=logger,
        callbacks=[*([best] if best else []), *progress_callbacks(trainer_args)],
        enable_checkpointing=False,
        default_root_dir=root_dir,
        **trainer_args,
    )
    return trainer, best
