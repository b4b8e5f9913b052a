"""The training entry point end to end: every method, MLflow records, sweeps, failures."""

import errno
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import MissingConfigException
from mlflow.tracking import MlflowClient
from threadpoolctl import threadpool_info

from svae_lab.core.config import ConfigError
from svae_lab.core.paths import CONF_DIR
from svae_lab.models.networks import read_network
from svae_lab.train import train
from svae_lab.training.builders import limit_threads

METHODS = sorted(path.stem for path in (CONF_DIR / "model").glob("*.yaml"))
GENERATIVE = {"svae", "svae_uni", "vae_mlp"}


@pytest.fixture()
def store(tmp_path, monkeypatch, new_store):
    """An MLflow store of this test alone."""
    uri = new_store(tmp_path / "mlflow.db")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    return uri, (tmp_path / "artifacts").as_uri()


def make_cfg(dataset: Path, artifacts: str, *overrides: str):
    quick = [
        f"data.path={dataset}",
        f"tracking.artifact_location={artifacts}",
        "trainer.max_epochs=1",
        "trainer.limit_train_batches=3",
        "trainer.enable_progress_bar=false",
    ]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        return compose("train", overrides=quick + list(overrides))


def the_run(uri: str):
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    (run,) = client.search_runs([experiment.experiment_id])
    return client, run


def artifact_names(client, run_id, path=None):
    names = set()
    for entry in client.list_artifacts(run_id, path):
        if entry.is_dir:
            names |= artifact_names(client, run_id, entry.path)
        else:
            names.add(entry.path)
    return names


@pytest.mark.slow
def test_selection_on_validation_runs_tests_the_best_epoch(tiny_dataset, store, monkeypatch):
    """select_metric=val/avg_acc: validation runs, their curves, and the best epoch's weights are
    the ones tested; without it the last epoch's are (`select_metric: null`, the default)."""
    from svae_lab.training.callbacks import BestWeights

    uri, artifacts = store
    restored = []
    original = BestWeights.restore
    monkeypatch.setattr(
        BestWeights, "restore", lambda self, m: restored.append(self) or original(self, m)
    )
    overrides = ["model=mlp", "trainer.max_epochs=3", "data.val_fraction=0.2"]
    metrics = train(make_cfg(tiny_dataset, artifacts, *overrides, "select_metric=val/avg_acc"))
    (best,) = restored
    assert metrics["best/epoch"] == best.best_epoch in (0, 1, 2)
    assert metrics["best/val/avg_acc"] == pytest.approx(best.best_score)
    client, run = the_run(uri)
    history = client.get_metric_history(run.info.run_id, "val/avg_acc")
    assert len(history) == 3 and max(h.value for h in history) == pytest.approx(best.best_score)

    with pytest.raises(ValueError, match="data.val_fraction is 0; set select_metric=null"):
        train(make_cfg(tiny_dataset, artifacts, "model=mlp", "select_metric=val/avg_acc"))
    with pytest.raises(ValueError, match="model.calibrate: 'temperature' is fitted on validation"):
        train(make_cfg(tiny_dataset, artifacts, "model=mlp", "model.calibrate=temperature"))


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
def test_every_method_trains_tests_and_is_tracked(method, tiny_dataset, store, tmp_path):
    uri, artifacts = store
    cfg = make_cfg(tiny_dataset, artifacts, f"model={method}", "seed=3")
    metrics = train(cfg)
    class_names = list(cfg.robot.class_names)
    expected = {"test/kappa", "test/avg_acc", *(f"test/acc/{name}" for name in class_names)}
    if method in GENERATIVE:
        expected.add("test/recon_mae_m")
    assert expected <= set(metrics)
    assert all(value == value and abs(value) < float("inf") for value in metrics.values())
    assert -1.0 <= metrics["test/kappa"] <= 1.0 and 0.0 <= metrics["test/avg_acc"] <= 1.0

    client, run = the_run(uri)
    assert run.info.status == "FINISHED" and run.info.run_name == f"{method}-seed3"
    assert expected <= set(run.data.metrics)
    assert run.data.tags["method"] == method and run.data.tags["seed"] == "3"
    assert run.data.tags["robot"] == "terrasentia" and run.data.tags["dataset_fingerprint"]
    assert run.data.params["model._target_"] == cfg.model._target_
    assert run.data.params["method"] == method and run.data.params["seed"] == "3"
    curves = {"train/loss"}
    if method in GENERATIVE - {"vae_mlp"}:
        curves |= {"train/recon", "train/kl", "train/ce"}
    assert curves <= set(run.data.metrics)
    # the paper's protocol: no validation runs, so no validation loop and no selection
    assert not {key for key in run.data.metrics if key.startswith(("val/", "best/"))}
    names = artifact_names(client, run.info.run_id)
    wanted = {
        "config.yaml",
        "confusion.json",
        "confusion.csv",
        "confusion.png",
        "timeline.png",
        "timeline.npz",
        "model/network.json",
        "model/network.pt",
        "model/feature_stats.json",
        "model/robot.yaml",
    }
    if method in GENERATIVE:
        wanted |= {"reconstructions.png", "latent_space.png"}
    if cfg.model.get("latent_dim") == 2:
        wanted.add("latent_grid.png")
    assert wanted <= names
    # What others load needs no unpickling: tensors and JSON rebuild the selected network.
    model_dir = Path(client.download_artifacts(run.info.run_id, "model", str(tmp_path)))
    state_dict = torch.load(model_dir / "network.pt", weights_only=True)
    network = read_network(model_dir)
    assert network.state_dict().keys() == state_dict.keys()
    assert type(network).kind == json.loads((model_dir / "network.json").read_text())["network"]


@pytest.mark.slow
def test_second_robot_trains_without_code_change(tiny_dataset_orchard, store):
    uri, artifacts = store
    cfg = make_cfg(tiny_dataset_orchard, artifacts, "robot=orchard_scout", "model=svae")
    metrics = train(cfg)
    assert {"test/acc/normal", "test/acc/collision", "test/acc/obstacle"} <= set(metrics)
    assert "test/acc/row_collision" not in metrics


def test_same_seed_gives_the_same_test_metrics(tiny_dataset, store):
    _, artifacts = store
    # The test metrics are logged before any artefact is written: figures would only cost time.
    quiet = ("model=svae", "seed=5", "tracking.log_artifacts=false")
    first = train(make_cfg(tiny_dataset, artifacts, *quiet))
    second = train(make_cfg(tiny_dataset, artifacts, *quiet))
    for key in ("test/kappa", "test/avg_acc", "test/recon_mae_m", "test/loss"):
        assert first[key] == second[key]


def test_a_failing_run_is_marked_failed_with_its_error(tiny_dataset, store, monkeypatch):
    import svae_lab.training.callbacks

    def write_artifacts(*args, **kwargs):
        raise OSError("no space left for the artefacts")

    uri, artifacts = store
    monkeypatch.setattr(svae_lab.training.callbacks, "write_artifacts", write_artifacts)
    with pytest.raises(OSError, match="no space left"):
        train(make_cfg(tiny_dataset, artifacts, "model=mlp"))
    _, run = the_run(uri)
    assert run.info.status == "FAILED"
    assert "no space left for the artefacts" in run.data.tags["error"]


def test_a_full_disk_ends_the_run_failed_with_one_line_naming_the_file(
    tiny_dataset, store, monkeypatch, capsys
):
    """Not a run left RUNNING (until the next run marks it KILLED) and a raw
    `OSError: [Errno 28]` printed. A full disk is simulated: the write of
    `network.pt` (`torch.save`) raises OSError(ENOSPC), and the store, on the same disk, refuses
    the long `error` tag as SQLite refuses a write it has no room for."""
    from mlflow.exceptions import MlflowException

    import svae_lab.models.networks as networks
    import svae_lab.train as training

    def disk_full(state, path):
        Path(path).write_bytes(b"PK truncated")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    set_tag = MlflowClient.set_tag

    def store_full(self, run_id, key, value, *args, **kwargs):
        if key == "error":
            raise MlflowException("(sqlite3.OperationalError) database or disk is full")
        return set_tag(self, run_id, key, value, *args, **kwargs)

    uri, artifacts = store
    monkeypatch.setattr(networks.torch, "save", disk_full)
    monkeypatch.setattr(MlflowClient, "set_tag", store_full)
    with pytest.raises(SystemExit) as exit_status:
        training.main(make_cfg(tiny_dataset, artifacts, "model=mlp", "tracking.log_figures=false"))
    assert exit_status.value.code == 1
    error = capsys.readouterr().err
    assert re.fullmatch(
        r"svae_lab.train: /\S+: could not write the run's artefacts: No space left on device "
        r"\(/\S+/out/model/network.pt\); the MLflow run is marked FAILED\n",
        error,
    ), error
    assert the_run(uri)[1].info.status == "FAILED"


def test_a_bad_config_value_is_one_line_and_exit_status_2(tiny_dataset, store, capsys):
    import svae_lab.train as training

    _, artifacts = store
    with pytest.raises(SystemExit) as exit_status:
        training.main(make_cfg(tiny_dataset, artifacts, "model=svae", "data.range_noise=nan"))
    assert exit_status.value.code == 2
    assert capsys.readouterr().err == (
        "svae_lab.train: data.range_noise: nan, expected a finite number\n"
    )


def test_a_bad_config_value_fails_before_any_run(tiny_dataset, store):
    uri, artifacts = store
    cfg = make_cfg(tiny_dataset, artifacts, "model=mlp", "select_metric=val/no_such_metric")
    with pytest.raises(ValueError, match="select_metric: 'val/no_such_metric' is not a"):
        train(cfg)
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    assert experiment is None or not client.search_runs([experiment.experiment_id])


def test_a_run_is_not_finished_before_its_artefacts_are_written(tiny_dataset, store, monkeypatch):
    import svae_lab.training.callbacks

    uri, artifacts = store
    seen = []

    def write_artifacts(model, datamodule, robot, out, figures=True):
        client, run = the_run(uri)
        seen.append((run.info.status, "test/kappa" in run.data.metrics))
        out.mkdir(parents=True)

    monkeypatch.setattr(svae_lab.training.callbacks, "write_artifacts", write_artifacts)
    train(make_cfg(tiny_dataset, artifacts, "model=mlp"))
    assert seen == [("RUNNING", True)]
    assert the_run(uri)[1].info.status == "FINISHED"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("data.batch_size=many", "data.batch_size"),
        ("data.no_such_key=1", "no_such_key"),
        ("robot.lidar.n_beams=lots", "robot.lidar.n_beams"),
        ("tracking.log_artifacts=perhaps", "tracking.log_artifacts"),
    ],
)
def test_schemas_reject_bad_keys_and_types_when_composing(override, message, tiny_dataset, store):
    _, artifacts = store
    with pytest.raises(Exception, match=re.escape(message)):
        make_cfg(tiny_dataset, artifacts, override)


def test_bad_overrides_name_what_is_wrong(tiny_dataset, store):
    _, artifacts = store
    with pytest.raises(MissingConfigException, match="no_such_method"):
        make_cfg(tiny_dataset, artifacts, "model=no_such_method")
    cfg = make_cfg(tiny_dataset, artifacts, "model=svae", "model.latent_dim=-2")
    with pytest.raises(ConfigError, match=r"model.latent_dim: -2, expected a positive integer"):
        train(cfg)


@pytest.mark.slow
def test_two_job_multirun_lands_in_one_store_under_one_parent(tiny_sweep):
    client = MlflowClient(tiny_sweep["uri"])
    experiment = client.get_experiment_by_name("svae_lab")
    runs = client.search_runs([experiment.experiment_id])
    (parent,) = [run for run in runs if run.data.tags.get("svae_lab.role") == "sweep"]
    children = [
        run for run in runs if run.data.tags.get("mlflow.parentRunId") == parent.info.run_id
    ]
    assert sorted(run.info.run_name for run in children) == ["svae-seed0", "svae-seed1"]
    assert parent.info.status == "FINISHED" and parent.data.metrics["sweep/n_failed"] == 0
    for run in children:
        assert run.info.status == "FINISHED"
        assert run.data.tags["svae_lab.sweep_id"] == parent.data.tags["svae_lab.sweep_id"]
        assert {"confusion.json", "timeline.png", "latent_grid.png"} <= artifact_names(
            client, run.info.run_id
        )
    # one progress line per run with the count done, and the closing summary
    assert "[2/2] svae seed=" in tiny_sweep["stdout"]
    assert "sweep finished" in tiny_sweep["stdout"]


@pytest.mark.slow
def test_a_sweep_prints_no_lightning_notice_that_repeats_on_every_run(tiny_sweep):
    """Lightning's tip, device summary without a GPU and "fit stopped" are not printed, nor its
    srun hint (SLURM is installed for the integration tests); the runs' own lines are."""
    output = tiny_sweep["stdout"] + tiny_sweep["stderr"]
    for notice in ("💡 Tip", "GPU available: False", "TPU available", "`Trainer.fit` stopped",
                   "`srun` command is available", "LeafSpec"):  # fmt: skip
        assert notice not in output, notice
    assert output.count("svae seed=0: kappa") == 1 and output.count("svae seed=1: kappa") == 1


@pytest.mark.slow
def test_a_restarted_sweep_skips_finished_runs(tiny_dataset, tmp_path, new_store):
    uri = new_store(tmp_path / "mlflow.db")
    command = [
        sys.executable, "-m", "svae_lab.train", "-m", "seed=0,1", "model=mlp",
        f"data.path={tiny_dataset}", f"tracking.artifact_location={(tmp_path / 'a').as_uri()}",
        "trainer.max_epochs=1", "trainer.limit_train_batches=2", "tracking.log_artifacts=false",
        "trainer.enable_progress_bar=false", "hydra.launcher.n_jobs=1",
        "sweep_key=restart_test", "skip_finished=true",
    ]  # fmt: skip
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri)
    first = subprocess.run(
        [*command, f"hydra.sweep.dir={tmp_path / 's1'}"], env=env, capture_output=True, text=True
    )
    assert first.returncode == 0, first.stderr[-3000:]
    again = subprocess.run(
        [*command, "seed=0,1,2", f"hydra.sweep.dir={tmp_path / 's2'}"],
        env=env, capture_output=True, text=True,
    )  # fmt: skip
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("skipped") == 2 and "mlp seed=2: kappa" in again.stdout
    client = MlflowClient(uri)
    runs = client.search_runs([client.get_experiment_by_name("svae_lab").experiment_id])
    parents = [run for run in runs if run.data.tags.get("svae_lab.role") == "sweep"]
    assert len(parents) == 1 and parents[0].data.tags["svae_lab.sweep_id"] == "restart_test"
    children = [run for run in runs if run.data.tags.get("mlflow.parentRunId")]
    assert sorted(run.info.run_name for run in children) == ["mlp-seed0", "mlp-seed1", "mlp-seed2"]


def test_the_sweep_counts_its_jobs_per_method():
    from svae_lab.training.sweep import count_jobs, swept_keys

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        quick = compose("train", overrides=["experiment=quick"], return_hydra_config=True)
        single = compose("train", overrides=["model=mlp"], return_hydra_config=True)
        alpha = compose("train", overrides=["experiment=alpha_sweep"], return_hydra_config=True)
    assert count_jobs(quick) == {m: 3 for m in ("svae_uni", "mlp", "vae_mlp", "svae", "pca_mlr")}
    assert count_jobs(single) == {"mlp": 1}
    assert count_jobs(alpha) == {"svae": 15}
    assert swept_keys(quick) == [] and swept_keys(alpha) == ["model.loss.alpha_factor"]


@pytest.mark.parametrize(
    "experiment", sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml"))
)
def test_every_experiment_config_composes_and_trains(experiment, tiny_dataset, store):
    _, artifacts = store
    cfg = make_cfg(
        tiny_dataset, artifacts, f"experiment={experiment}", "tracking.log_artifacts=false",
        "trainer.limit_train_batches=1", "epochs_by_method={}",
    )  # fmt: skip
    assert cfg.sweep_key == experiment and cfg.skip_finished
    assert "test/kappa" in train(cfg)


def test_a_sweep_generates_the_simulated_benchmark_once_before_its_jobs(
    tmp_path, monkeypatch, new_store
):
    from svae_lab.training.sweep import SweepCallback, sweep_record

    monkeypatch.setenv("MLFLOW_TRACKING_URI", new_store(tmp_path / "mlflow.db"))
    cache = tmp_path / "cache"
    overrides = [
        "data.simulator=tiny", f"data.cache_dir={cache}", "model=mlp",
        f"hydra.sweep.dir={tmp_path / 'sweep'}", f"tracking.artifact_location={tmp_path.as_uri()}",
    ]  # fmt: skip
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("train", overrides=overrides, return_hydra_config=True)
        SweepCallback().on_multirun_start(cfg)
    (dataset,) = cache.iterdir()
    assert (dataset / "dataset.json").is_file()
    assert sweep_record(tmp_path / "sweep")["jobs"] == {"mlp": 1}


def test_a_job_limits_blas_as_well_as_torch_to_its_threads():
    """numpy's BLAS pool (scikit-learn's PCA and logistic regression run on it), not only
    torch's, runs on the job's threads."""
    torch_threads = torch.get_num_threads()
    limiter = limit_threads(1)
    try:
        assert torch.get_num_threads() == 1
        pools = [pool for pool in threadpool_info() if pool["user_api"] == "blas"]
        assert pools and all(pool["num_threads"] == 1 for pool in pools), pools
    finally:
        limiter.restore_original_limits()
        torch.set_num_threads(torch_threads)


def test_the_callbacks_come_from_their_config_in_order():
    """`conf/callbacks/default.yaml` in order; the bar only where the trainer shows one, and an
    entry set to null left out."""
    from lightning.pytorch.callbacks import ProgressBar

    from svae_lab.train import compose_config
    from svae_lab.training.callbacks import instantiate_callbacks

    names = [type(c).__name__ for c in instantiate_callbacks(compose_config([]))]
    assert names == ["BestWeights", "ThrottledProgressBar", "RunScores", "RunRecorder",
                     "ProgressLines"]  # fmt: skip
    quiet = compose_config(["trainer.enable_progress_bar=false", "callbacks.progress_lines=null"])
    names = [type(c).__name__ for c in instantiate_callbacks(quiet)]
    assert names == ["BestWeights", "RunScores", "RunRecorder"]
    selected = compose_config(["data.val_fraction=0.1", "select_metric=val/kappa"])
    (best, *_) = instantiate_callbacks(selected)
    assert best.monitor == "val/kappa" and not isinstance(best, ProgressBar)


def test_how_a_run_is_watched_is_not_part_of_its_identity():
    """The callbacks, the logger and the classes that build the data and the trainer leave the
    config hash as it was, so a restarted sweep still recognises what finished before; what a
    run computes changes it."""
    from svae_lab.tracking.store import config_hash
    from svae_lab.train import compose_config

    base = config_hash(compose_config([]), "data")
    for watched in ("callbacks.progress_bar.interval_s=1", "callbacks.progress_lines=null",
                    "trainer.enable_checkpointing=true"):  # fmt: skip
        assert config_hash(compose_config([watched]), "data") == base, watched
    assert config_hash(compose_config(["evaluation.tolerance_s=2"]), "data") != base
