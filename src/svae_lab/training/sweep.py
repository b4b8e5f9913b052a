"""Sweeps in MLflow: one parent run per Hydra multirun, its jobs nested under it, with progress.

`SweepCallback` (registered in `conf/train.yaml`) runs in the launching process. Before any job
starts it generates the simulated benchmark if the sweep uses it and it is not cached, creates
the experiment and the parent run (so parallel jobs never race to create the SQLite schema),
counts the jobs of the sweep and writes all of it into the sweep directory
(`mlflow_sweep.json`), where each job finds its parent. With `sweep_key` set (the reproduce
profiles set it) a restarted sweep reuses the parent run of that key, so with `skip_finished`
the runs that already finished are recognised and not redone. When the sweep ends the callback
prints a summary per method and closes the parent run. A sweep stopped by SIGINT (Ctrl-C) or
SIGTERM ends its parent KILLED, with `svae_lab.killed` saying which signal (`_StopOnSignal`);
a restart that reuses the parent and finishes drops that tag.
"""

from __future__ import annotations

import atexit
import json
import os
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from hydra.core.global_hydra import GlobalHydra
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.experimental.callback import Callback
from mlflow.entities import Metric, RunTag
from mlflow.tracking import MlflowClient
from omegaconf import DictConfig, OmegaConf

from svae_lab.core.provenance import git_commit, process_tags
from svae_lab.core.robot import load_robot
from svae_lab.models.components import dense_weights
from svae_lab.models.task import TaskSpec
from svae_lab.tracking import store as tracking
from svae_lab.tracking.stale_runs import KILLED_TAG, close_stale_runs, mark_killed
from svae_lab.tracking.store import get_experiment_id, retry
from svae_lab.training.builders import build_model, dataset_path, parallel_jobs, planned_epochs
from svae_lab.training.sweep_progress import children, summary

SWEEP_FILE = "mlflow_sweep.json"
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def sweep_record(sweep_dir: str | Path) -> dict[str, Any] | None:
    """What `SweepCallback` wrote for this sweep directory, if anything."""
    path = Path(sweep_dir) / SWEEP_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def _sweep_overrides(config: DictConfig) -> list:
    """The sweep's overrides, parsed: the experiment's `hydra.sweeper.params`, overridden key by
    key by the command line, as the basic sweeper merges them."""
    swept: dict[str, str] = {}
    params = OmegaConf.select(config, "hydra.sweeper.params") or {}
    for key, value in params.items():
        swept[key] = f"{key}={value}"
    for line in config.hydra.overrides.task:
        key = line.split("=", 1)[0].lstrip("+~")
        swept[key] = line
    return OverridesParser.create().parse_overrides(list(swept.values()))


def count_jobs(config: DictConfig) -> dict[str, int]:
    """Jobs of the basic sweeper per model config: the product of the sizes of the swept keys,
    split over the swept (or the one chosen) model."""
    models = [str(config.hydra.runtime.choices.get("model", "model"))]
    total = 1
    for override in _sweep_overrides(config):
        if override.is_sweep_override():
            values = list(override.sweep_string_iterator())
            if override.key_or_group == "model":
                models = values
            else:
                total *= len(values)
        elif override.key_or_group == "model":
            models = [override.value()]
    return {model: total for model in models}


def swept_keys(config: DictConfig) -> list[str]:
    """Keys the sweep varies other than the model and the seed (for the progress lines)."""
    return [
        override.key_or_group
        for override in _sweep_overrides(config)
        if override.is_sweep_override() and override.key_or_group not in ("model", "seed")
    ]


def method_work(config: DictConfig) -> dict[str, float]:
    """Relative training cost of each swept model, known before any job runs: planned epochs ×
    dense weights of a job config of that model (every other swept key at its first value), the
    network built on the meta device (no memory, no data). {} where that cannot be done."""
    fixed, models = [], [str(config.hydra.runtime.choices.get("model", "model"))]
    for override in _sweep_overrides(config):
        values = list(override.sweep_string_iterator()) if override.is_sweep_override() else []
        if override.key_or_group == "model":
            models = values or [override.value()]
        else:
            fixed.append(
                f"{override.get_key_element()}={values[0]}" if values else override.input_line
            )
    try:
        loader = GlobalHydra.instance().config_loader()
        work = {}
        for model in models:
            job = loader.load_sweep_config(config, [*fixed, f"model={model}"])
            work[model] = _work(job, model)
        return work
    except Exception as error:  # the estimate of the time left must never stop a sweep
        print(f"[svae_lab] no cost model for the time-left estimate: {error}", flush=True)
        return {}


def _work(job: DictConfig, model_name: str) -> float:
    task = TaskSpec.for_robot(load_robot(job.robot), n_train=1, n_train_batches=1)
    with torch.device("meta"):
        model = build_model(job, task)
    return float(planned_epochs(job, model_name, model) * dense_weights(model))


def _parallel(config: DictConfig) -> int:
    """Jobs running at once: local jobs share the cores; a SLURM array runs up to its
    `array_parallelism` (the cluster's free CPUs may allow fewer: the time left is then short)."""
    array = OmegaConf.select(config, "hydra.launcher.array_parallelism", default=None)
    if array:
        return max(1, min(int(array), sum(count_jobs(config).values())))
    n_jobs = OmegaConf.select(config, "hydra.launcher.n_jobs", default=1)
    return parallel_jobs(n_jobs, os.cpu_count() or 1)


def _find_parent(client: MlflowClient, experiment_id: str, sweep_key: str):
    runs = client.search_runs(
        [experiment_id],
        filter_string=(
            f"tags.`svae_lab.sweep_key` = '{sweep_key}' and tags.`svae_lab.role` = 'sweep'"
        ),
        order_by=["attributes.start_time DESC"],
        max_results=1,
    )
    return runs[0] if runs else None


@contextmanager
def bookkeeping(what: str) -> Iterator[None]:
    """Fail the whole command when the sweep's own records fail.

    Hydra turns an exception in a callback into a warning and carries on, so a sweep whose
    parent run could not be made ran anyway with its runs filed under no sweep, and exited 0.
    """
    try:
        yield
    except Exception as error:
        print(
            f"[svae_lab] error: the sweep could not {what}: {type(error).__name__}: {error}",
            file=sys.stderr,
            flush=True,
        )
        raise SystemExit(1) from error


class _StopOnSignal:
    """Ends the sweep's parent run KILLED when SIGINT or SIGTERM stops the launching process.

    Hydra calls no callback when a sweep is interrupted, and SIGTERM's default action ends the
    process without any Python cleanup, so the parent stayed RUNNING. The handler only records
    the signal and stops the sweep (KeyboardInterrupt, or SystemExit for SIGTERM, which the jobs
    running in this process record as FAILED); the store is written at exit, not inside the
    handler, where the interrupted code may hold the store's lock.
    """

    def __init__(self, tracking_uri: str, run_id: str) -> None:
        self.tracking_uri, self.run_id = tracking_uri, run_id
        self.signal_name: str | None = None
        self.previous = {number: signal.getsignal(number) for number in STOP_SIGNALS}
        for number in STOP_SIGNALS:
            signal.signal(number, self._stop)
        atexit.register(self._record)

    def _stop(self, number: int, frame: Any) -> None:
        self.signal_name = signal.Signals(number).name
        self.restore()  # a second Ctrl-C stops at once, as without svae_lab
        print(f"[svae_lab] {self.signal_name}: stopping the sweep", file=sys.stderr, flush=True)
        if number == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(128 + number)

    def restore(self) -> None:
        for number, handler in self.previous.items():
            signal.signal(number, handler)

    def _record(self) -> None:
        if self.signal_name is None:
            return
        client = tracking.open_client(self.tracking_uri)
        run = client.get_run(self.run_id)
        if run.info.status == "RUNNING":
            mark_killed(client, [run], f"the sweep was stopped by {self.signal_name}")

    def finished(self) -> None:
        """The sweep ended by itself: nothing to record at exit."""
        self.restore()
        atexit.unregister(self._record)


class SweepCallback(Callback):
    """Hydra callback: the MLflow parent run of a multirun, progress and the closing summary.

    A failure of either step ends the command with status 1 and a message (`bookkeeping`).
    """

    _on_signal: _StopOnSignal | None = None

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        with bookkeeping("record its start in MLflow"):
            self._start(config)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        with bookkeeping("record its end in MLflow"):
            self._end(config)

    def _start(self, config: DictConfig) -> None:
        data_keys = {"robot", "data", "data.path", "data.simulator", "data.cache_dir"}
        if config.data.path is None and not data_keys & set(swept_keys(config)):
            # Once here, not once per parallel job racing to write the same cache entry (a sweep
            # over the robot or the data leaves it to its jobs: this config may not be one).
            dataset_path(config.data, load_robot(config.robot))
        store = config.tracking
        client = tracking.open_client(store.tracking_uri)
        experiment_id = get_experiment_id(client, store.experiment_name, store.artifact_location)
        close_stale_runs(client, experiment_id, by="a later sweep")
        sweep_dir = Path(config.hydra.sweep.dir)
        key = config.get("sweep_key")
        parent = _find_parent(client, experiment_id, key) if key else None
        jobs = count_jobs(config)
        tags = {
            "svae_lab.role": "sweep",
            "git_commit": git_commit(),
            "svae_lab.overrides": " ".join(config.hydra.overrides.task),
            "svae_lab.profile": str(config.get("profile") or ""),
            "svae_lab.jobs": json.dumps(jobs),
            **process_tags(),
        }
        if parent is None:
            sweep_id = key or f"{sweep_dir.name}-{os.getpid()}"
            tags |= {"svae_lab.sweep_id": sweep_id, "svae_lab.sweep_key": key or ""}
            parent = client.create_run(experiment_id, run_name=f"sweep-{sweep_id}", tags=tags)
        else:  # a restart: the same parent, running again; jobs cut off last time are KILLED
            client.update_run(parent.info.run_id, status="RUNNING")
            record = {"run_id": parent.info.run_id, "experiment_id": experiment_id}
            for run in children(client, record):
                if run.info.status == "RUNNING":
                    retry(lambda r=run: client.set_terminated(r.info.run_id, "KILLED"))
            run_tags = [RunTag(name, value) for name, value in tags.items()]
            retry(lambda: client.log_batch(parent.info.run_id, tags=run_tags))
        record = {
            "run_id": parent.info.run_id,
            "experiment_id": experiment_id,
            "sweep_id": parent.data.tags.get("svae_lab.sweep_id") or tags.get("svae_lab.sweep_id"),
            "tracking_uri": client.tracking_uri,
            "jobs": jobs,
            "work": method_work(config),
            "swept": swept_keys(config),
            "parallel": _parallel(config),
            "started": time.time(),
        }
        sweep_dir.mkdir(parents=True, exist_ok=True)
        (sweep_dir / SWEEP_FILE).write_text(json.dumps(record))
        self._on_signal = _StopOnSignal(client.tracking_uri, parent.info.run_id)
        print(
            f"[svae_lab] sweep {record['sweep_id']}: {sum(record['jobs'].values())} runs, "
            f"MLflow parent run {record['run_id']}",
            flush=True,
        )

    def _end(self, config: DictConfig) -> None:
        if self._on_signal is not None:
            self._on_signal.finished()
        record = sweep_record(config.hydra.sweep.dir)
        if record is None:
            return
        client = tracking.open_client(record["tracking_uri"])
        if KILLED_TAG in client.get_run(record["run_id"]).data.tags:  # from a stopped earlier try
            retry(lambda: client.delete_tag(record["run_id"], KILLED_TAG))
        runs = children(client, record)
        finished = [run for run in runs if run.info.status == "FINISHED"]
        now = int(time.time() * 1000)
        metrics = [
            Metric("sweep/n_runs", len(runs), now, 0),
            Metric("sweep/n_finished", len(finished), now, 0),
            Metric("sweep/n_failed", sum(run.info.status == "FAILED" for run in runs), now, 0),
        ]
        retry(lambda: client.log_batch(record["run_id"], metrics=metrics))
        retry(lambda: client.set_terminated(record["run_id"], "FINISHED"))
        print(summary(runs, time.time() - record["started"]), flush=True)
