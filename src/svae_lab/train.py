"""Train, select and test one method; every run is tracked in MLflow.

    python -m svae_lab.train model=svae seed=0
    python -m svae_lab.train -m 'seed=range(10)' model=svae,vae_mlp      # a sweep, jobs in parallel
    python -m svae_lab.train robot=orchard_scout data.path=logs/my_runs  # another robot's logs

`train(cfg)` builds each object from its config group's `_target_` and returns the test metrics;
`main` returns the selection metric to sweepers. A bad config or dataset ends a single run with one
line naming it (exit status 2), a failed write with one naming the path (1, the run FAILED).
"""

from __future__ import annotations

import sys
import tempfile
from collections.abc import Sequence

import hydra
import lightning as L
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from omegaconf import DictConfig

from svae_lab.core.config import ConfigError
from svae_lab.core.outputs import OutputError, WriteError
from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import load_robot
from svae_lab.data.runlog import RunLogError
from svae_lab.training import builders
from svae_lab.training.allocator import released_after, reuse_freed_memory
from svae_lab.training.callbacks import current_sweep, instantiate_callbacks, run_record, skipped
from svae_lab.training.config_checks import check_config


@released_after  # the job's memory back to the system before a reused worker's next job
def train(cfg: DictConfig) -> dict[str, float]:
    """Train one method as `cfg` says, select on validation, test once; return the metrics."""
    check_config(cfg)  # before any data, model or MLflow run: a bad value fails naming its key
    callbacks = instantiate_callbacks(cfg)  # first: the run's time counts from here
    builders.limit_threads(builders.thread_count(cfg))
    L.seed_everything(cfg.seed, workers=False, verbose=False)
    datamodule = builders.build_datamodule(cfg, load_robot(cfg.robot))
    datamodule.setup()
    record = run_record(cfg, datamodule)  # the run's identity in MLflow; nothing written yet
    if cfg.skip_finished and (done := record.finished()):
        return skipped(callbacks, record, done)
    if cfg.reuse_freed_memory:  # after the data's setup, whose raw scans go back to the system
        reuse_freed_memory()
    # Built after the skip check: a restarted sweep need not allocate svae_uni's 35 M weights.
    model = builders.build_model(cfg, builders.build_task(datamodule.robot, datamodule))
    with record.running(), tempfile.TemporaryDirectory(prefix="svae_lab-") as folder:
        logger = instantiate(cfg.tracking.logger, record=record)
        args = builders.trainer_args(cfg, model, root_dir=folder)  # the run's files go there
        trainer = instantiate(cfg.trainer, callbacks=callbacks, logger=logger, **args)
        trainer.fit(model, datamodule=datamodule)  # the selected weights restored at its end
        trainer.test(model, datamodule=datamodule, verbose=False)  # then scored and recorded
    return logger.metrics


def compose_config(overrides: Sequence[str] = (), return_hydra_config: bool = False) -> DictConfig:
    """The config as `python -m svae_lab.train OVERRIDES…` composes it, outside a Hydra app
    (tests, benchmarks); the schemas are registered by the modules `train` imports."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=list(overrides), return_hydra_config=return_hydra_config)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> float | None:
    try:
        metrics = train(cfg)
    except (ConfigError, RunLogError, OutputError, WriteError) as error:
        if current_sweep() is not None:
            raise  # the sweep records the job's failure
        print(f"svae_lab.train: {error}", file=sys.stderr)
        sys.exit(1 if isinstance(error, WriteError) else 2)
    return metrics.get(f"best/{cfg.select_metric}")  # None without selection


if __name__ == "__main__":
    main()
