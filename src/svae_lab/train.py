"""Train, select and test one method; every run is tracked in MLflow.

    python -m svae_lab.train model=svae seed=0
    python -m svae_lab.train -m 'seed=range(10)' model=svae,vae_mlp      # a sweep, jobs in parallel
    python -m svae_lab.train robot=orchard_scout data.path=logs/my_runs  # another robot's logs

`train(cfg)` is a plain function returning the test metrics (tests call it); the Hydra main only
wraps it and returns the selection metric for sweepers. The weights of the epoch with the best
`select_metric` on the validation runs are tested once, at the end.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from hydra.core.hydra_config import HydraConfig
from hydra.utils import instantiate
from lightning.pytorch.callbacks import ModelCheckpoint
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from svae_lab import sweep as sweeps
from svae_lab import tracking
from svae_lab.allocator import reuse_freed_memory
from svae_lab.artifacts import write_artifacts
from svae_lab.config import register_schemas
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.models.base import TaskSpec
from svae_lab.progress_bar import ThrottledProgressBar
from svae_lab.robot import CONF_DIR, RobotConfig, load_robot


def progress_callbacks(trainer_args: dict[str, Any]) -> list[ThrottledProgressBar]:
    """The progress bar, throttled, where the trainer config enables one (Lightning's default)."""
    return [ThrottledProgressBar()] if trainer_args.get("enable_progress_bar", True) else []


def _hydra_config() -> Any | None:
    return HydraConfig.get() if HydraConfig.initialized() else None


def thread_count(cfg: DictConfig) -> int:
    """Intra-op threads for this job: `threads`, else the cores shared among parallel jobs."""
    if cfg.get("threads"):
        return int(cfg.threads)
    cores = os.cpu_count() or 1
    hydra_cfg = _hydra_config()
    n_jobs = 1
    if hydra_cfg is not None and hydra_cfg.mode.name == "MULTIRUN":
        n_jobs = int(hydra_cfg.launcher.get("n_jobs", 1) or 1)
        n_jobs = cores if n_jobs < 0 else n_jobs
    return max(1, cores // n_jobs)


def build_datamodule(cfg: DictConfig, robot: RobotConfig) -> FieldDataModule:
    data = OmegaConf.to_container(cfg.data, resolve=True)
    return FieldDataModule(robot, seed=cfg.seed, **data)


def build_task(robot: RobotConfig, datamodule: FieldDataModule) -> TaskSpec:
    return TaskSpec.for_robot(robot, datamodule.n_train, datamodule.n_train_batches)


def method_name(cfg: DictConfig) -> str:
    """The model config's name (`model=…`), or its module's name outside a Hydra app."""
    hydra_cfg = _hydra_config()
    if hydra_cfg is not None:
        return hydra_cfg.runtime.choices.get("model", "model")
    return cfg.model._target_.split(".")[-2]  # svae_lab.models.<method>.<Class>


# Keys that change how a run is watched or where it is stored, not what it computes.
NOT_IN_CONFIG_HASH = (
    "logger",
    "threads",
    "reuse_freed_memory",
    "skip_finished",
    "sweep_key",
    "profile",
)


def config_hash(cfg: DictConfig, dataset_fingerprint: str) -> str:
    """Identity of a run's computation: the resolved config (less `NOT_IN_CONFIG_HASH` and the
    progress bar) and the data, so a restarted sweep recognises the runs it already finished."""
    resolved = OmegaConf.to_container(cfg, resolve=True)
    for key in NOT_IN_CONFIG_HASH:
        resolved.pop(key, None)
    resolved["trainer"].pop("enable_progress_bar", None)
    text = json.dumps([resolved, dataset_fingerprint], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _sweep() -> dict[str, Any] | None:
    hydra_cfg = _hydra_config()
    if hydra_cfg is not None and hydra_cfg.mode.name == "MULTIRUN":
        return sweeps.sweep_record(hydra_cfg.sweep.dir)
    return None


def _finished_run(client: MlflowClient, experiment_id: str, sweep, identity: str):
    """A FINISHED run with the same config hash (under the same parent in a sweep), if any."""
    query = f"tags.`svae_lab.config_hash` = '{identity}' and attributes.status = 'FINISHED'"
    if sweep:
        query += f" and tags.`mlflow.parentRunId` = '{sweep['run_id']}'"
    runs = client.search_runs([experiment_id], filter_string=query, max_results=1)
    return runs[0] if runs else None


def _start_run(cfg: DictConfig, client, experiment_id, sweep, method, robot, dm, identity):
    tags = {
        "method": method,
        "seed": str(cfg.seed),
        "robot": robot.name,
        "dataset_fingerprint": dm.fingerprint(),
        "git_commit": tracking.git_commit(),
        "svae_lab.sweep_id": sweep["sweep_id"] if sweep else "none",
        "svae_lab.config_hash": identity,
    }
    if sweep:
        tags["mlflow.parentRunId"] = sweep["run_id"]
    run = tracking.retry(
        lambda: client.create_run(experiment_id, run_name=f"{method}-seed{cfg.seed}", tags=tags)
    )
    return run.info.run_id


def train(cfg: DictConfig) -> dict[str, float]:
    """Train one method as `cfg` says, select on validation, test once; return the metrics."""
    started = time.perf_counter()
    torch.set_num_threads(thread_count(cfg))
    robot = load_robot(cfg.robot)
    L.seed_everything(cfg.seed, workers=False, verbose=False)
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    method = method_name(cfg)
    client = MlflowClient(tracking.tracking_uri(cfg.logger.tracking_uri))
    sweep = _sweep()
    experiment_id = (
        sweep["experiment_id"]
        if sweep
        else tracking.get_experiment_id(
            client, cfg.logger.experiment_name, cfg.logger.artifact_location
        )
    )
    identity = config_hash(cfg, datamodule.fingerprint())
    label = run_label(method, cfg, sweep)
    if cfg.skip_finished and (done := _finished_run(client, experiment_id, sweep, identity)):
        _report(sweep, client, f"{label}: already finished in run "
                f"{done.info.run_id}, skipped")  # fmt: skip
        return dict(done.data.metrics)
    if cfg.reuse_freed_memory:  # after the data's setup, whose raw scans go back to the system
        reuse_freed_memory()
    # Built after the skip check: a restarted sweep need not allocate svae_uni's 35 M weights.
    model = instantiate(cfg.model, task=build_task(robot, datamodule), _convert_="object")
    run_id = _start_run(cfg, client, experiment_id, sweep, method, robot, datamodule, identity)
    try:
        tracking.log_params(client, run_id, cfg, method=method)  # for the UI's compare view
        tracking.log_metrics(
            client,
            run_id,
            {f"data/n_train/{k}": v for k, v in datamodule.train_class_counts().items()},
        )
        with tempfile.TemporaryDirectory(prefix="svae_lab-") as tmp:
            tmp = Path(tmp)
            checkpoint = ModelCheckpoint(
                dirpath=tmp / "checkpoints",
                filename="best",
                monitor=cfg.select_metric,
                mode="max",
                save_top_k=1,
                save_weights_only=True,
            )
            trainer_args = OmegaConf.to_container(cfg.trainer, resolve=True)
            budget = cfg.epochs_by_method.get(method, trainer_args.pop("max_epochs"))
            max_epochs = model.planned_epochs(budget)
            trainer = L.Trainer(
                max_epochs=max_epochs,
                logger=tracking.RunLogger(run_id=run_id, tracking_uri=client.tracking_uri),
                callbacks=[checkpoint, *progress_callbacks(trainer_args)],
                default_root_dir=tmp,
                **trainer_args,
            )
            _report(sweep, client, f"{label}: training, {max_epochs} epochs")
            trainer.fit(model, datamodule=datamodule)
            best_path, best_score = checkpoint.best_model_path, checkpoint.best_model_score
            if not best_path:
                # A method without gradient steps (pca_mlr) never advances global_step, so
                # ModelCheckpoint saves nothing: its single fitted state is the selected one.
                best_path = str(tmp / "checkpoints" / "fitted.ckpt")
                trainer.save_checkpoint(best_path, weights_only=True)
                best_score = trainer.callback_metrics[cfg.select_metric]
            # Our own checkpoint, written moments ago: it holds the TaskSpec and optimiser factory.
            tested = trainer.test(
                model, datamodule=datamodule, ckpt_path=best_path, verbose=False, weights_only=False
            )
            metrics = {key: float(value) for key, value in tested[0].items()}
            metrics[f"best/{cfg.select_metric}"] = float(best_score)
            metrics["time/train_s"] = time.perf_counter() - started
            tracking.log_metrics(client, run_id, metrics, step=trainer.global_step)
            (tmp / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
            client.log_artifact(run_id, str(tmp / "config.yaml"))
            if cfg.logger.log_artifacts:
                write_artifacts(model, datamodule, robot, best_path, tmp / "out")
                client.log_artifacts(run_id, str(tmp / "out"))
        tracking.retry(lambda: client.set_terminated(run_id, "FINISHED"))
    except BaseException as error:
        message = "".join(traceback.format_exception(error))[-5000:]
        tracking.retry(lambda: client.set_tag(run_id, "error", message))
        tracking.retry(lambda: client.set_terminated(run_id, "FAILED"))
        raise
    _report(
        sweep,
        client,
        f"{label}: kappa {metrics['test/kappa']:.3f}, "
        f"avg acc {metrics['test/avg_acc']:.3f}, {metrics['time/train_s']:.0f} s (run {run_id})",
    )
    return metrics


def run_label(method: str, cfg: DictConfig, sweep: dict[str, Any] | None) -> str:
    """`svae seed=3`, and the values of the other keys a sweep varies (`loss.alpha_factor=10`)."""
    swept = (sweep or {}).get("swept", [])
    return " ".join(
        [method, f"seed={cfg.seed}", *(f"{k}={OmegaConf.select(cfg, k)}" for k in swept)]
    )


def _report(sweep: dict[str, Any] | None, client: MlflowClient, line: str) -> None:
    """One line per started and finished run; in a sweep with the count done and the time left."""
    if sweep:
        line = sweeps.progress_line(sweep, client, line)
    print(f"[svae_lab] {line}", flush=True)


register_schemas()


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> float:
    metrics = train(cfg)
    return metrics[f"best/{cfg.select_metric}"]


if __name__ == "__main__":
    main()
