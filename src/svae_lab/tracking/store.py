"""MLflow tracking (docs/architecture.md#tracking): the store, the lifecycle of a training run, tags
and params.

    record = RunRecord(cfg, "svae", robot.name, datamodule.fingerprint(), sweep)
    if cfg.skip_finished and (done := record.finished()): ...     # same config and data: skip
    with record.running() as run:                                  # RUNNING → FINISHED | FAILED
        run.log_metrics({...}); run.log_artifacts(folder)

The default store is SQLite under the project's `mlruns/` (`sqlite:///…/mlruns/mlflow.db`,
artefacts in `mlruns/artifacts`); `MLFLOW_TRACKING_URI` or `tracking.tracking_uri` override it.
A SQLite store's artefacts go to `artifacts/` beside its database file, whatever the current
directory; a tracking server's go to its artefact store. `open_client` creates a new SQLite
store under a file lock, so processes started together never migrate its schema at once. Runs
record their host and process (`svae_lab.core.provenance`): `svae_lab.tracking.stale_runs` closes
those killed. Sweeps (one parent run, jobs nested under it) are in `svae_lab.training.sweep`.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from hydra.core.config_store import ConfigStore
from mlflow.entities import Metric, Param
from mlflow.exceptions import MlflowException
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from svae_lab.core.paths import PROJECT_DIR
from svae_lab.core.provenance import git_commit, process_tags

T = TypeVar("T")


@dataclass
class TrackingConfig:
    """The schema of conf/tracking/*.yaml (`defaults: [base_tracking, _self_]`): where runs go."""

    tracking_uri: str | None = None
    experiment_name: str = "svae_lab"
    artifact_location: str | None = None
    log_artifacts: bool = True
    log_figures: bool = True
    logger: Any = None  # Lightning's logger of a training run (`_target_`), given the run's record


ConfigStore.instance().store(group="tracking", name="base_tracking", node=TrackingConfig)


def default_tracking_uri() -> str:
    return f"sqlite:///{PROJECT_DIR / 'mlruns' / 'mlflow.db'}"


def tracking_uri(configured: str | None = None) -> str:
    """`tracking.tracking_uri`, else `$MLFLOW_TRACKING_URI`, else the project's SQLite store."""
    uri = configured or os.environ.get("MLFLOW_TRACKING_URI") or default_tracking_uri()
    if uri.startswith("sqlite:///"):
        Path(uri.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
    return uri


def open_client(uri: str | None = None) -> MlflowClient:
    """A client of the store `uri` (resolved by `tracking_uri`), safe to open from many processes.

    MLflow creates and migrates a SQLite store's schema when the first client opens it; two
    processes doing that at once fail (`duplicate column name`). Opening under an exclusive lock
    on `<database>.lock` lets the first create it while the others wait for it.
    """
    uri = tracking_uri(uri)
    if not uri.startswith("sqlite:///"):
        return MlflowClient(uri)
    with open(uri.removeprefix("sqlite:///") + ".lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            return MlflowClient(uri)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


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


def default_artifact_root(uri: str) -> str | None:
    """Where a new experiment of the store `uri` keeps its artefacts, unless configured.

    SQLite: `artifacts/` beside the database file (MLflow's own default is `./mlruns` of the
    current directory, so stores elsewhere wrote into whichever folder a command started in).
    None lets a tracking server (its artefact proxy) or a file store choose. A database server
    URI has no folder of its own: `tracking.artifact_location` must say where artefacts go.
    """
    if uri.startswith("sqlite:///"):
        return (Path(uri.removeprefix("sqlite:///")).parent / "artifacts").absolute().as_uri()
    scheme = uri.split(":", 1)[0].split("+", 1)[0]
    if scheme in ("postgresql", "mysql", "mssql"):
        raise ValueError(
            f"tracking store {uri.split('@')[-1]!r} is a database with no folder for artefacts; "
            "set tracking.artifact_location (or use a tracking server with an artefact store)"
        )
    return None


def store_paths(uri: str) -> list[Path]:
    """The local files and folders of the store `uri` (what a command reading it must not
    write over): a SQLite store's database and its `artifacts/`, a file store's folder; none
    for a server."""
    if uri.startswith("sqlite:///"):
        database = Path(uri.removeprefix("sqlite:///"))
        return [database, database.parent / "artifacts"]
    if uri.startswith("file:") or ":" not in uri:
        return [Path(uri.removeprefix("file://").removeprefix("file:"))]
    return []


def artifact_location(client: MlflowClient, run_id: str) -> Path:
    """Where a run's artefacts go, for messages: a local folder, or a server's URI."""
    uri = client.get_run(run_id).info.artifact_uri
    return Path(uri.removeprefix("file://")) if uri.startswith("file://") else Path(uri)


def get_experiment_id(client: MlflowClient, name: str, artifact_root: str | None = None) -> str:
    """The experiment's id, creating it (artefacts per `default_artifact_root`) if needed."""
    experiment = client.get_experiment_by_name(name)
    if experiment is not None:
        return experiment.experiment_id
    if artifact_root is None:
        artifact_root = default_artifact_root(client.tracking_uri)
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


# Keys that change how a run is watched, where it is stored or where its scans are held
# (`data.storage`: the same batches either way), not what it computes; the callbacks compute from
# keys hashed where they are (`select_metric`, …), `_target_`s name code, as the commit does.
NOT_IN_CONFIG_HASH = (
    *("tracking", "threads", "reuse_freed_memory", "skip_finished", "sweep_key", "profile"),
    *("trainer.enable_progress_bar", "data.storage", "data.mmap_threshold_gb"),
    *("callbacks", "data._target_", "trainer._target_", "trainer.enable_checkpointing"),
)


def config_hash(cfg: DictConfig, dataset_fingerprint: str) -> str:
    """Identity of a run's computation: the resolved config (less `NOT_IN_CONFIG_HASH`) and the
    data, so a restarted sweep recognises the runs it already finished."""
    resolved = OmegaConf.to_container(cfg, resolve=True)
    for key in NOT_IN_CONFIG_HASH:
        *parents, name = key.split(".")
        node = resolved
        for parent in parents:
            node = node.get(parent, {})
        node.pop(name, None)
    text = json.dumps([resolved, dataset_fingerprint], sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class RunRecord:
    """One training run in the store: its identity, the skip check and its lifecycle.

    Args:
        cfg: The run's composed config (`tracking.*` says which store).
        method: The model config's name, a tag and a param.
        robot: The robot's name, a tag.
        dataset_fingerprint: `FieldDataModule.fingerprint()`, a tag and part of the identity.
        sweep: The sweep's record (`svae_lab.training.sweep.sweep_record`) in a multirun, else None.
    """

    def __init__(
        self,
        cfg: DictConfig,
        method: str,
        robot: str,
        dataset_fingerprint: str,
        sweep: Mapping[str, Any] | None = None,
    ) -> None:
        self.cfg, self.method, self.sweep = cfg, method, sweep
        self.client = open_client(cfg.tracking.tracking_uri)
        self.experiment_id = (
            sweep["experiment_id"]
            if sweep
            else get_experiment_id(
                self.client, cfg.tracking.experiment_name, cfg.tracking.artifact_location
            )
        )
        self.identity = config_hash(cfg, dataset_fingerprint)
        self.tags = {
            "method": method,
            "seed": str(cfg.seed),
            "robot": robot,
            "dataset_fingerprint": dataset_fingerprint,
            "git_commit": git_commit(),
            "svae_lab.sweep_id": sweep["sweep_id"] if sweep else "none",
            "svae_lab.config_hash": self.identity,
            **process_tags(),
        }
        if sweep:
            self.tags["mlflow.parentRunId"] = sweep["run_id"]
        self.run_id: str | None = None
        self._marked = False  # FINISHED by `mark_finished`

    def finished(self):
        """A FINISHED run with the same identity (under the same parent in a sweep), if any."""
        query = (
            f"tags.`svae_lab.config_hash` = '{self.identity}' and attributes.status = 'FINISHED'"
        )
        if self.sweep:
            query += f" and tags.`mlflow.parentRunId` = '{self.sweep['run_id']}'"
        runs = self.client.search_runs([self.experiment_id], filter_string=query, max_results=1)
        return runs[0] if runs else None

    @contextmanager
    def running(self) -> Iterator[RunRecord]:
        """Create the run (tags, params); FINISHED by `mark_finished()` or when the block ends,
        FAILED with the error's traceback in the `error` tag when it raises. FINISHED only after
        everything it logs: a job killed before its artefacts are written never looks done."""
        run_name = f"{self.method}-seed{self.cfg.seed}"
        run = retry(
            lambda: self.client.create_run(self.experiment_id, run_name=run_name, tags=self.tags)
        )
        self.run_id = run_id = run.info.run_id
        try:
            log_params(self.client, run_id, self.cfg, method=self.method)  # for the compare view
            yield self
        except BaseException as error:
            # The status first, and each on its own: on a full disk the store may take the small
            # status update and refuse the long traceback, and the run must not stay RUNNING.
            message = "".join(traceback.format_exception(error))[-5000:]
            for call in (
                lambda: self.client.set_terminated(run_id, "FAILED"),
                lambda: self.client.set_tag(run_id, "error", message),
            ):
                with contextlib.suppress(MlflowException, OSError):
                    retry(call)
            raise
        self.mark_finished()

    def mark_finished(self) -> None:
        """FINISHED, once: the last of what the run logs."""
        if not self._marked:
            retry(lambda: self.client.set_terminated(self.run_id, "FINISHED"))
            self._marked = True

    def log_metrics(self, metrics: Mapping[str, float], step: int = 0) -> None:
        log_metrics(self.client, self.run_id, metrics, step)

    def log_config(self) -> None:
        """The resolved config as `config.yaml`."""
        with tempfile.TemporaryDirectory(prefix="svae_lab-") as folder:
            path = Path(folder) / "config.yaml"
            path.write_text(OmegaConf.to_yaml(self.cfg, resolve=True))
            self.client.log_artifact(self.run_id, str(path))

    def log_artifacts(self, folder: Path) -> None:
        self.client.log_artifacts(self.run_id, str(folder))
