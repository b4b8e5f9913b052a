"""A sweep stopped by SIGINT (Ctrl-C) or SIGTERM ends its MLflow parent run KILLED, saying why;
a restart that reuses the parent and finishes drops that tag."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from conftest import killed_at_exit, tiny_sweep_command
from svae_lab.training.sweep import SWEEP_FILE

SIGNALS = {"SIGINT": signal.SIGINT, "SIGTERM": signal.SIGTERM}


def _parents(uri: str) -> list:
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    return client.search_runs(
        [experiment.experiment_id], "tags.`svae_lab.role` = 'sweep'", max_results=10
    )


def _stop_and_restart(signal_number: int, dataset: Path, root: Path, uri: str) -> dict:
    """A sweep of 40 jobs stopped by the signal once its jobs run, its parent as the stop left
    it, then the restart of one job that reuses the parent."""
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri, OMP_NUM_THREADS="1")
    command = [
        *tiny_sweep_command(dataset, root), "model=pca_mlr", "tracking.log_figures=false",
        "hydra.launcher.n_jobs=1", "sweep_key=stopped",
    ]  # fmt: skip
    sweep = subprocess.Popen(
        [*command, "seed=range(40)"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    with killed_at_exit([sweep]):
        deadline = time.monotonic() + 120
        while not (root / "multirun" / SWEEP_FILE).is_file():
            assert sweep.poll() is None and time.monotonic() < deadline, sweep.stderr.read()
            time.sleep(0.2)
        time.sleep(2.0)  # into the jobs
        sweep.send_signal(signal_number)
        sweep.communicate(timeout=120)
    stopped = _parents(uri)
    restart = subprocess.run([*command, "seed=0"], env=env, capture_output=True, text=True,
                             timeout=300)  # fmt: skip
    return {"returncode": sweep.returncode, "stopped": stopped, "restart": restart,
            "restarted": _parents(uri)}  # fmt: skip


@pytest.fixture(scope="module")
def stopped_sweeps(request, tiny_dataset, tmp_path_factory, new_store) -> dict[str, dict]:
    """The sweeps of the selected signals, stopped and restarted side by side, each in a store
    of its own: each runs its jobs one after the other in one process, so each has a core."""
    names = {
        item.callspec.params["name"]
        for item in request.session.items
        if "stopped_sweeps" in item.fixturenames
    }
    with ThreadPoolExecutor(len(SIGNALS)) as pool:
        futures = {}
        for name in sorted(names):
            root = tmp_path_factory.mktemp(name)
            uri = new_store(root / "mlflow.db")
            futures[name] = pool.submit(_stop_and_restart, SIGNALS[name], tiny_dataset, root, uri)
        return {name: future.result() for name, future in futures.items()}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SIGNALS))
def test_a_signal_ends_the_parent_killed_and_a_finished_restart_drops_the_tag(name, stopped_sweeps):
    result = stopped_sweeps[name]
    assert result["returncode"] != 0
    (parent,) = result["stopped"]
    assert parent.info.status == "KILLED"
    assert parent.data.tags["svae_lab.killed"] == f"the sweep was stopped by {name}"

    done = result["restart"]
    assert done.returncode == 0, done.stderr[-3000:]
    (restarted,) = result["restarted"]
    assert restarted.info.run_id == parent.info.run_id
    assert restarted.info.status == "FINISHED"
    assert "svae_lab.killed" not in restarted.data.tags
