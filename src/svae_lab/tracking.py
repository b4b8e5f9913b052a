"""MLflow tracking (DESIGN.md §5): the store, runs, their tags and params, and sweeps.

The default store is SQLite under the project's `mlruns/` (`sqlite:///…/mlruns/mlflow.db`,
artefacts in `mlruns/artifacts`); `MLFLOW_TRACKING_URI` or `logger.tracking_uri` override it.
A Hydra multirun becomes one parent run with its jobs nested under it: `SweepCallback` creates the
experiment and the parent run once, before any job starts (so parallel jobs never race to create
the SQLite schema), and writes the parent's id into the sweep directory for the jobs to find.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

from hydra.experimental.callback import Callback
from mlflow.entities import Metric, Param, RunTag
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from svae_lab.robot import CONF_DIR

PROJECT_DIR = CONF_DIR.parent
SWEEP_FILE = "mlflow_sweep.json"
T = TypeVar("T")


def default_tracking_uri() -> str:
    return f"sqlite:///{PROJECT_DIR / 'mlruns' / 'mlflow.db'}"


def tracking_uri(configured: str | None = None) -> str:
    """`logger.tracking_uri`, else `$MLFLOW_TRACKING_URI`, else the project's SQLite store."""
    uri = configured or os.environ.get("MLFLOW_TRACKING_URI") or default_tracking_uri()
    if uri.startswith("sqlite:///"):
        Path(uri.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    return uri


def retry(call: Callable[[], T], attempts: int = 8) -> T:
    """Retry a store call that SQLite refused because another job held the lock."""
    for attempt in range(attempts):
        try:
            return call()
        except MlflowException as error:
            if "locked" not in str(error) or attempt == attempts - 1:
                raise
            time.sleep(0.2 * 2**attempt)
    raise AssertionError("unreachable")


def get_experiment_id(client: MlflowClient, name: str, artifact_root: str | None = None) -> str:
    """The experiment's id, creating it (with artefacts under `mlruns/artifacts`) if needed."""
    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    if artifact_root is None and client.tracking_uri == default_tracking_uri():
        artifact_root = (PROJECT_DIR / "mlruns" / "artifacts").as_uri()
    try:
        return client.create_experiment(name, artifact_location=artifact_root)
    except MlflowException:  # created meanwhile by a parallel job
        return client.get_experiment_by_name(name).experiment_id


def flatten(config: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, str]]:
    """Nested config → ("a.b.c", "value") pairs, lists kept as one value."""
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from flatten(value, f"{name}.")
        else:
            yield name, str(value)[:6000]


def log_params(client: MlflowClient, run_id: str, config: DictConfig) -> None:
    container = OmegaConf.to_container(config, resolve=True)
    params = [Param(key, value) for key, value in flatten(container)]
    for start in range(0, len(params), 100):  # MLflow takes at most 100 params per batch
        retry(lambda s=start: client.log_batch(run_id, params=params[s : s + 100]))


def log_metrics(client: MlflowClient, run_id: str, metrics: Mapping[str, float], step=0) -> None:
    now = int(time.time() * 1000)
    entries = [Metric(key, float(value), now, step) for key, value in metrics.items()]
    for start in range(0, len(entries), 500):
        retry(lambda s=start: client.log_batch(run_id, metrics=entries[s : s + 500]))


def git_commit() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=PROJECT_DIR,
            capture_output=True,
            text=True,
            timeout=5,
        )
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    if out.returncode != 0:
        return "unknown"
    dirty = subprocess.run(
        ["git", "status", "--porcelain", "--untracked-files=no"],
        cwd=PROJECT_DIR,
        capture_output=True,
        text=True,
        timeout=5,
    ).stdout.strip()
    return out.stdout.strip() + ("-dirty" if dirty else "")


def sweep_parent(sweep_dir: str | Path) -> dict[str, str] | None:
    """The parent run written by `SweepCallback` for this sweep directory, if any."""
    path = Path(sweep_dir) / SWEEP_FILE
    return json.loads(path.read_text()) if path.is_file() else None


class SweepCallback(Callback):
    """Hydra callback: one MLflow parent run per multirun, created before the jobs start."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        logger = config.logger
        client = MlflowClient(tracking_uri(logger.tracking_uri))
        experiment_id = get_experiment_id(client, logger.experiment_name, logger.artifact_location)
        sweep_dir = Path(config.hydra.sweep.dir)
        sweep_id = f"{Path(sweep_dir).name}-{os.getpid()}"
        run = client.create_run(
            experiment_id,
            run_name=f"sweep-{config.get('experiment_name') or 'train'}-{sweep_dir.name}",
            tags={
                "svae_lab.sweep_id": sweep_id,
                "svae_lab.role": "sweep",
                "git_commit": git_commit(),
            },
        )
        sweep_dir.mkdir(parents=True, exist_ok=True)
        record = {
            "run_id": run.info.run_id,
            "experiment_id": experiment_id,
            "sweep_id": sweep_id,
            "tracking_uri": client.tracking_uri,
        }
        (sweep_dir / SWEEP_FILE).write_text(json.dumps(record))
        retry(
            lambda: client.log_batch(
                run.info.run_id, tags=[RunTag("svae_lab.overrides", " ".join(_task_overrides()))]
            )
        )

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        record = sweep_parent(config.hydra.sweep.dir)
        if record is None:
            return
        client = MlflowClient(record["tracking_uri"])
        children = client.search_runs(
            [record["experiment_id"]],
            filter_string=f"tags.mlflow.parentRunId = '{record['run_id']}'",
            max_results=5000,
        )
        failed = sum(run.info.status != "FINISHED" for run in children)
        retry(
            lambda: client.log_batch(
                record["run_id"],
                metrics=[
                    Metric("sweep/n_runs", len(children), int(time.time() * 1000), 0),
                    Metric("sweep/n_failed", failed, int(time.time() * 1000), 0),
                ],
            )
        )
        retry(lambda: client.set_terminated(record["run_id"], "FINISHED"))


def _task_overrides() -> list[str]:
    from hydra.core.hydra_config import HydraConfig

    try:
        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []
