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
import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from svae_lab import sweep as sweeps
from svae_lab import tracking
from svae_lab.allocator import reuse_freed_memory
from svae_lab.artifacts import write_artifacts
from svae_lab.builders import (
    build_datamodule,
    build_model,
    build_task,
    build_trainer,
    hydra_config,
    method_name,
    thread_count,
)
from svae_lab.config import CONF_DIR
from svae_lab.robot import load_robot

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
    hydra_cfg = hydra_config()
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
    model = build_model(cfg, build_task(robot, datamodule))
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
            logger = tracking.RunLogger(run_id=run_id, tracking_uri=client.tracking_uri)
            trainer, best = build_trainer(cfg, method, model, logger, tmp)
            _report(sweep, client, f"{label}: training, {trainer.max_epochs} epochs")
            trainer.fit(model, datamodule=datamodule)
            best_score = best.restore(model)
            tested = trainer.test(model, datamodule=datamodule, verbose=False)
            metrics = {key: float(value) for key, value in tested[0].items()}
            metrics[f"best/{cfg.select_metric}"] = float(best_score)
            metrics["time/train_s"] = time.perf_counter() - started
            tracking.log_metrics(client, run_id, metrics, step=trainer.global_step)
            (tmp / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
            client.log_artifact(run_id, str(tmp / "config.yaml"))
            if cfg.logger.log_artifacts:
                write_artifacts(model, datamodule, robot, tmp / "out")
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


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> float:
    metrics = train(cfg)
    return metrics[f"best/{cfg.select_metric}"]


if __name__ == "__main__":
    main()
