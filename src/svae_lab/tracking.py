"""MLflow tracking (DESIGN.md §5): the store, runs, their tags and params, and sweeps.

The default store is SQLite under the project's `mlruns/` (`sqlite:///…/mlruns/mlflow.db`,
artefacts in `mlruns/artifacts`); `MLFLOW_TRACKING_URI` or `logger.tracking_uri` override it.
Sweeps (one parent run, jobs nested under it) are in `svae_lab.sweep`.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar

from lightning.pytorch.loggers import MLFlowLogger
from mlflow.entities import Metric, Param
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from svae_lab.robot import CONF_DIR

PROJECT_DIR = CONF_DIR.parent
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


class RunLogger(MLFlowLogger):
    """Lightning's MLflow logger on an existing run, leaving the run's status to `train`.

    `MLFlowLogger.finalize` marks the run FINISHED at the end of `fit`, before the test metrics
    and the artefacts are written: a job killed in between would look finished, and a restarted
    sweep would skip it. `train` sets FINISHED (or FAILED) itself, as its last step.
    """

    def finalize(self, status: str = "success") -> None:
        """Leave the run open (no checkpoints are logged as models here)."""


def flatten(config: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, str]]:
    """Nested config → ("a.b.c", "value") pairs, lists kept as one value."""
    for key, value in config.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            yield from flatten(value, f"{name}.")
        else:
            yield name, str(value)[:6000]


def log_params(client: MlflowClient, run_id: str, config: DictConfig, **extra: str) -> None:
    """The resolved config, flattened (`model.latent_dim`, …), plus `extra` params."""
    container = OmegaConf.to_container(config, resolve=True)
    params = [Param(key, value) for key, value in flatten(container)]
    params += [Param(key, str(value)) for key, value in extra.items()]
    for start in range(0, len(params), 100):  # MLflow takes at most 100 params per batch
        retry(lambda s=start: client.log_batch(run_id, params=params[s : s + 100]))


def log_metrics(client: MlflowClient, run_id: str, metrics: Mapping[str, float], step=0) -> None:
    now = int(time.time() * 1000)
    entries = [Metric(key, float(value), now, step) for key, value in metrics.items()]
    for start in range(0, len(entries), 500):
        retry(lambda s=start: client.log_batch(run_id, metrics=entries[s : s + 500]))


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=PROJECT_DIR, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def git_commit() -> str:
    """The checkout's short commit, `-dirty` when tracked files changed; `unknown` outside git."""
    commit = _git("rev-parse", "--short", "HEAD")
    if commit is None:
        return "unknown"
    return commit + ("-dirty" if _git("status", "--porcelain", "--untracked-files=no") else "")
