"""Train, select and test one method; every run is tracked in MLflow.

    python -m svae_lab.train model=svae seed=0
    python -m svae_lab.train -m 'seed=range(10)' model=svae,vae_mlp      # a sweep, jobs in parallel
    python -m svae_lab.train robot=orchard_scout data.path=logs/my_runs  # another robot's logs

`train(cfg)` is a plain function returning the test metrics (tests call it); the Hydra main only
wraps it and returns the selection metric for sweepers. The weights of the last epoch are tested
once, at the end (the paper's protocol); with `select_metric=val/avg_acc` those of the epoch with
the best value on the validation runs instead.
A bad config or dataset ends a single run with one line naming the key or file (exit status 2),
a failed write (a full disk) with one naming the path (exit status 1, the MLflow run FAILED); a
sweep's job raises them.
"""

from __future__ import annotations

import gc
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hydra
import lightning as L
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from svae_lab.core.config import ConfigError
from svae_lab.core.outputs import OutputError, WriteError, writing
from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import load_robot
from svae_lab.data.runlog import RunLogError
from svae_lab.evaluation.run_scores import run_test_scores
from svae_lab.tracking.stale_runs import close_stale_runs
from svae_lab.tracking.store import RunRecord, artifact_location
from svae_lab.training.allocator import release_freed_memory, reuse_freed_memory
from svae_lab.training.artifacts import write_artifacts
from svae_lab.training.builders import (
    RunLogger,
    build_datamodule,
    build_model,
    build_task,
    build_trainer,
    hydra_config,
    limit_threads,
    method_name,
    thread_count,
)
from svae_lab.training.config_checks import check_config
from svae_lab.training.sweep import sweep_record
from svae_lab.training.sweep_progress import progress_line

FAILED_NOTE = "; the MLflow run is marked FAILED"


def train(cfg: DictConfig) -> dict[str, float]:
    """Train one method as `cfg` says, select on validation, test once; return the metrics."""
    check_config(cfg)  # before any data, model or MLflow run: a bad value fails naming its key
    started = time.perf_counter()
    limit_threads(thread_count(cfg))
    robot = load_robot(cfg.robot)
    L.seed_everything(cfg.seed, workers=False, verbose=False)
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    method, sweep = method_name(cfg), current_sweep()
    record = RunRecord(cfg, method, robot.name, datamodule.fingerprint(), sweep)
    if sweep is None:  # a sweep closes them once, at its start, before its jobs
        close_stale_runs(record.client, record.experiment_id, by="a later run")
    report = Progress(sweep, record, run_label(method, cfg, sweep))
    if cfg.skip_finished and (done := record.finished()):
        report(f"already finished in run {done.info.run_id}, skipped")
        return dict(done.data.metrics)
    if cfg.reuse_freed_memory:  # after the data's setup, whose raw scans go back to the system
        reuse_freed_memory()
    # Built after the skip check: a restarted sweep need not allocate svae_uni's 35 M weights.
    model = build_model(cfg, build_task(robot, datamodule))
    with record.running() as run, tempfile.TemporaryDirectory(prefix="svae_lab-") as tmp:
        counts = datamodule.train_class_counts()
        run.log_metrics({f"data/n_train/{name}": count for name, count in counts.items()})
        logger = RunLogger(run_id=run.run_id, tracking_uri=run.client.tracking_uri)
        trainer, best = build_trainer(cfg, method, model, logger, Path(tmp))
        report(f"training, {trainer.max_epochs} epochs")
        trainer.fit(model, datamodule=datamodule)
        best_score = best.restore(model) if best else None  # else the last epoch's weights
        (tested,) = trainer.test(model, datamodule=datamodule, verbose=False)
        metrics = {key: float(value) for key, value in tested.items()}
        with writing(Path(tmp), "the run's scores", FAILED_NOTE):
            metrics |= run_test_scores(  # events, AP, calibration (docs/how-to/evaluation.md)
                model.network, datamodule, list(robot.class_names),
                OmegaConf.to_container(cfg.evaluation, resolve=True),
                Path(tmp) / "scores" if cfg.tracking.log_artifacts else None,
                calibrate=cfg.model.get("calibrate", "none"),
            )  # fmt: skip
        if best:
            metrics[f"best/{cfg.select_metric}"] = best_score
            metrics["best/epoch"] = best.best_epoch
        metrics["time/train_s"] = time.perf_counter() - started
        run.log_metrics(metrics, step=trainer.global_step)
        store = artifact_location(run.client, run.run_id)
        with writing(store, "the run's config", FAILED_NOTE):
            run.log_config()
        if cfg.tracking.log_artifacts:
            with writing(Path(tmp), "the run's artefacts", FAILED_NOTE):
                write_artifacts(
                    model, datamodule, robot, Path(tmp) / "out", figures=cfg.tracking.log_figures
                )
            with writing(store, "the run's artefacts", FAILED_NOTE):
                run.log_artifacts(Path(tmp) / "out")
                run.log_artifacts(Path(tmp) / "scores")  # PR curve, reliability bins
    del model, trainer, datamodule, best
    gc.collect()  # Lightning's trainer and module refer to each other
    release_freed_memory()  # a reused worker process's next job starts from what it needs
    report(
        f"kappa {metrics['test/kappa']:.3f}, avg acc {metrics['test/avg_acc']:.3f}, "
        f"{metrics['time/train_s']:.0f} s (run {record.run_id})"
    )
    return metrics


def current_sweep() -> dict[str, Any] | None:
    """The record of the sweep this job belongs to, in a Hydra multirun."""
    hydra_cfg = hydra_config()
    if hydra_cfg is not None and hydra_cfg.mode.name == "MULTIRUN":
        return sweep_record(hydra_cfg.sweep.dir)
    return None


def run_label(method: str, cfg: DictConfig, sweep: dict[str, Any] | None) -> str:
    """`svae seed=3`, and the values of the other keys a sweep varies (`loss.alpha_factor=10`)."""
    swept = (sweep or {}).get("swept", [])
    return " ".join(
        [method, f"seed={cfg.seed}", *(f"{k}={OmegaConf.select(cfg, k)}" for k in swept)]
    )


class Progress:
    """One line per started and finished run; in a sweep with the count done and the time left."""

    def __init__(self, sweep: dict[str, Any] | None, record: RunRecord, label: str) -> None:
        self.sweep, self.record, self.label = sweep, record, label

    def __call__(self, line: str) -> None:
        line = f"{self.label}: {line}"
        if self.sweep:
            line = progress_line(self.sweep, self.record.client, line)
        print(f"[svae_lab] {line}", flush=True)


def compose_config(overrides: Sequence[str] = (), return_hydra_config: bool = False) -> DictConfig:
    """The config as `python -m svae_lab.train OVERRIDES…` composes it, outside a Hydra app
    (tests, benchmarks); the schemas are registered by the modules `train` imports."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=list(overrides), return_hydra_config=return_hydra_config)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> float:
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
