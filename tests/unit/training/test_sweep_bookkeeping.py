"""The sweep's own records under concurrency, kills and a broken store."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from conftest import killed_at_exit
from svae_lab.core.provenance import process_tags
from svae_lab.tracking import store as tracking
from svae_lab.train import compose_config, train
from svae_lab.training.sweep import SweepCallback


def _sweep_command(dataset: Path, seeds: str, sweep_dir: Path) -> list[str]:
    """A plain sweep of pca_mlr; its artefacts without the PNG figures (the test reads none)."""
    return [
        sys.executable, "-m", "svae_lab.train", "-m", "model=pca_mlr", f"seed={seeds}",
        f"data.path={dataset}", "trainer.max_epochs=1", "trainer.enable_progress_bar=false",
        "tracking.log_figures=false", "hydra.launcher.n_jobs=1", f"hydra.sweep.dir={sweep_dir}",
    ]  # fmt: skip


def _dead_process_tags() -> dict[str, str]:
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    return {**process_tags(), "svae_lab.pid": done.stdout.strip(),
            "svae_lab.process_start": "1"}  # fmt: skip


@pytest.mark.slow
def test_two_sweeps_started_together_on_a_new_store(tiny_dataset, tmp_path):
    """Both sweeps record all their runs under their own parent, exit 0, keep their artefacts
    beside the store (not in the current directory), and close the runs a killed sweep left
    RUNNING, but not those of a process still alive."""
    store = tmp_path / "store"
    uri = f"sqlite:///{store / 'mlflow.db'}"
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri, OMP_NUM_THREADS="1")
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    sweeps = [
        subprocess.Popen(
            _sweep_command(tiny_dataset, seeds, tmp_path / f"multirun{k}"),
            cwd=cwd,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )  # fmt: skip
        for k, seeds in enumerate(("0,1", "2,3"))
    ]
    with killed_at_exit(sweeps):
        outputs = [sweep.communicate(timeout=600) for sweep in sweeps]
    for sweep, (_, stderr) in zip(sweeps, outputs):
        assert sweep.returncode == 0, stderr[-3000:]
        assert "Callback" not in stderr, stderr[-3000:]  # no Hydra warning about our callback
        assert "configure_optimizers" not in stderr  # pca_mlr has no optimiser by design

    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    assert Path(experiment.artifact_location.removeprefix("file://")) == store / "artifacts"
    assert not (cwd / "mlruns").exists()
    runs = client.search_runs([experiment.experiment_id], max_results=100)
    parents = [run for run in runs if run.data.tags.get("svae_lab.role") == "sweep"]
    assert len(parents) == 2 and {run.info.status for run in parents} == {"FINISHED"}
    for parent in parents:
        jobs = [
            run for run in runs if run.data.tags.get("mlflow.parentRunId") == parent.info.run_id
        ]
        assert len(jobs) == 2 and {run.info.status for run in jobs} == {"FINISHED"}
        assert {run.data.tags["svae_lab.sweep_id"] for run in jobs} == {
            parent.data.tags["svae_lab.sweep_id"]
        }
        for job in jobs:
            artifacts = store / "artifacts" / job.info.run_id / "artifacts"
            assert (artifacts / "config.yaml").is_file()


def _sweep_start(uri: str, dataset: Path, sweep_dir: Path) -> None:
    """What the launching process of `python -m svae_lab.train -m …` does before any job."""
    overrides = ["model=pca_mlr", f"data.path={dataset}", f"tracking.tracking_uri={uri}",
                 f"hydra.sweep.dir={sweep_dir}"]  # fmt: skip
    SweepCallback().on_multirun_start(compose_config(overrides, return_hydra_config=True))


def test_a_later_sweep_closes_runs_whose_process_is_gone(tiny_dataset, tmp_path, new_store):
    """A killed plain sweep left its parent and a job RUNNING; the next sweep marks them KILLED
    (their process is gone) but leaves alone a RUNNING run whose process is alive, or of another
    host, or of another machine with this host name."""
    uri = new_store(tmp_path / "mlflow.db")
    client = tracking.open_client(uri)
    experiment_id = tracking.get_experiment_id(client, "svae_lab")
    dead = _dead_process_tags()
    killed_parent = client.create_run(
        experiment_id, tags={"svae_lab.role": "sweep", "svae_lab.sweep_id": "killed", **dead}
    )
    killed_job = client.create_run(
        experiment_id, tags={"mlflow.parentRunId": killed_parent.info.run_id, **dead}
    )
    alive = client.create_run(experiment_id, tags=process_tags())
    elsewhere = client.create_run(experiment_id, tags={**dead, "svae_lab.host": "another-host"})
    same_name = client.create_run(experiment_id, tags={**dead, "svae_lab.boot_id": "another-boot"})
    _sweep_start(uri, tiny_dataset, tmp_path / "multirun")
    status = {run: client.get_run(run.info.run_id).info.status for run in
              (killed_parent, killed_job, alive, elsewhere, same_name)}  # fmt: skip
    assert status[killed_parent] == status[killed_job] == "KILLED"
    assert status[alive] == status[elsewhere] == status[same_name] == "RUNNING"
    reason = client.get_run(killed_job.info.run_id).data.tags["svae_lab.killed"]
    assert "process was gone" in reason


@pytest.mark.slow
def test_a_plain_run_closes_runs_whose_process_is_gone_as_a_sweep_does(
    tiny_dataset, tmp_path, new_store
):
    """`python -m svae_lab.train` outside a sweep (a rerun after a kill) closes what the killed
    process left RUNNING, and leaves alone a RUNNING run whose process is alive."""
    uri = new_store(tmp_path / "mlflow.db")
    client = tracking.open_client(uri)
    experiment_id = tracking.get_experiment_id(client, "svae_lab")
    killed = client.create_run(experiment_id, tags=_dead_process_tags(), run_name="pca_mlr-seed0")
    alive = client.create_run(experiment_id, tags=process_tags())
    cfg = compose_config(
        ["model=pca_mlr", f"data.path={tiny_dataset}", f"tracking.tracking_uri={uri}",
         "tracking.log_artifacts=false", "trainer.enable_progress_bar=false"]
    )  # fmt: skip
    train(cfg)
    assert client.get_run(killed.info.run_id).info.status == "KILLED"
    assert client.get_run(alive.info.run_id).info.status == "RUNNING"
    reason = client.get_run(killed.info.run_id).data.tags["svae_lab.killed"]
    assert reason == "its process was gone when a later run started"
    finished = client.search_runs([experiment_id], "attributes.status = 'FINISHED'")
    assert [run.info.run_name for run in finished] == ["pca_mlr-seed0"]


def test_a_sweep_whose_records_fail_stops_the_command(tiny_dataset, tmp_path, capsys, monkeypatch):
    """Hydra turns a callback's Exception into a warning and goes on; SystemExit is no Exception,
    so the command ends, with status 1 and a message, before any job."""
    # MLflow retries opening a SQLite store 10 times with back-off (about 100 s) before it fails.
    monkeypatch.setattr("mlflow.store.db.utils.MAX_RETRY_COUNT", 1)
    (tmp_path / "not_a_database").mkdir()  # a folder where the SQLite file should be
    uri = f"sqlite:///{tmp_path / 'not_a_database'}"
    with pytest.raises(SystemExit) as stopped:
        _sweep_start(uri, tiny_dataset, tmp_path / "multirun")
    assert stopped.value.code == 1 and not isinstance(stopped.value, Exception)
    assert "[svae_lab] error: the sweep could not record its start in MLflow" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "multirun" / "mlflow_sweep.json").exists()
