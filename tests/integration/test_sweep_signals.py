"""A sweep stopped by SIGINT (Ctrl-C) or SIGTERM ends its MLflow parent run KILLED, saying why;
a restart that reuses the parent and finishes drops that tag."""

from __future__ import annotations

import os
import signal
import subprocess
import time

import pytest
from mlflow.tracking import MlflowClient

from conftest import killed_at_exit, tiny_sweep_command
from svae_lab.training.sweep import SWEEP_FILE


def _parents(uri: str) -> list:
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    return client.search_runs(
        [experiment.experiment_id], "tags.`svae_lab.role` = 'sweep'", max_results=10
    )


@pytest.mark.slow
@pytest.mark.parametrize(
    "signal_number", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"]
)
def test_a_signal_ends_the_parent_killed_and_a_finished_restart_drops_the_tag(
    signal_number, tiny_dataset, tmp_path, new_store
):
    uri = new_store(tmp_path / "mlflow.db")
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri, OMP_NUM_THREADS="1")
    command = [
        *tiny_sweep_command(tiny_dataset, tmp_path), "model=pca_mlr", "tracking.log_figures=false",
        "hydra.launcher.n_jobs=1", "sweep_key=stopped",
    ]  # fmt: skip
    sweep = subprocess.Popen(
        [*command, "seed=range(40)"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    with killed_at_exit([sweep]):
        deadline = time.monotonic() + 120
        while not (tmp_path / "multirun" / SWEEP_FILE).is_file():
            assert sweep.poll() is None and time.monotonic() < deadline, sweep.stderr.read()
            time.sleep(0.2)
        time.sleep(2.0)  # into the jobs
        sweep.send_signal(signal_number)
        sweep.communicate(timeout=120)
    assert sweep.returncode != 0
    (parent,) = _parents(uri)
    name = signal.Signals(signal_number).name
    assert parent.info.status == "KILLED"
    assert parent.data.tags["svae_lab.killed"] == f"the sweep was stopped by {name}"

    done = subprocess.run([*command, "seed=0"], env=env, capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    (restarted,) = _parents(uri)
    assert restarted.info.run_id == parent.info.run_id
    assert restarted.info.status == "FINISHED"
    assert "svae_lab.killed" not in restarted.data.tags
