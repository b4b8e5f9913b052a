"""`python -m svae_lab.evaluate` on a real trained sweep: child runs, clean = trained, restart."""

import os
import shutil
import subprocess
import sys

import pytest
from mlflow.tracking import MlflowClient

from svae_lab.evaluate import command_line


def test_command_line_turns_the_sweep_flag_into_an_override_of_a_multirun():
    assert command_line(["--sweep", "quick", "corruption=scan_delay", "severity=1,2"]) == [
        "--multirun", "sweep=quick", "corruption=scan_delay", "severity=1,2",
    ]  # fmt: skip
    assert command_line(["-m", "--sweep=paper"]) == ["-m", "sweep=paper"]


@pytest.mark.parametrize(
    ("corruption", "severity", "message"),
    [
        ("blocked_sector", 2, r"blocked_sector: severity is a share in \[0, 1\], got 2"),
        ("scan_delay", 1.5, "scan_delay: severity is a whole number >= 0, got 1.5"),
        ("mud", 0.1, "unknown corruption 'mud'; known: beam_dropout"),
    ],
)
def test_a_bad_fault_is_refused_before_anything_is_read(corruption, severity, message):
    from omegaconf import OmegaConf

    from svae_lab.evaluate import evaluate

    # Only the fault is set: reading the store or the sweep first would fail on a missing key.
    with pytest.raises(ValueError, match=message):
        evaluate(OmegaConf.create({"corruption": corruption, "severity": severity}))


def test_every_swept_fault_is_checked_before_the_first_job(monkeypatch, capsys):
    from svae_lab.evaluate import check_swept_faults, main

    check_swept_faults(["--multirun", "corruption=scan_delay,blocked_sector", "severity=0,1"])
    check_swept_faults(["corruption=scan_delay", "severity=range(1,3)"])
    check_swept_faults(["corruption=scan_delay", "severity=interval(0,1)"])  # left to each job
    with pytest.raises(ValueError, match=r"scan_delay: severity is a whole number >= 0, got 0\.5"):
        check_swept_faults(["corruption=scan_delay", "severity=range(0,1,0.5)"])
    with pytest.raises(ValueError, match=r"blocked_sector: severity is a share in \[0, 1\], got 2"):
        check_swept_faults(["corruption=choice(scan_delay,blocked_sector)", "severity=2"])
    monkeypatch.setattr(
        "sys.argv",
        ["evaluate", "--sweep", "quick", "corruption=blocked_sector,scan_delay", "severity=0.1,2"],
    )
    with pytest.raises(SystemExit) as exited:
        main()
    assert exited.value.code == 2
    error = capsys.readouterr().err
    assert "svae_lab.evaluate: corruption blocked_sector: severity is a share in [0, 1]" in error
    with pytest.raises(ValueError, match="severity=high: not a number"):
        check_swept_faults(["corruption=scan_delay", "severity=1,high"])


@pytest.fixture()
def sweep_copy(tiny_sweep, tmp_path):
    """The tiny sweep's store, copied so its runs gain no children for other tests."""
    shutil.copy(tiny_sweep["root"] / "mlflow.db", tmp_path / "mlflow.db")
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    client = MlflowClient(uri)
    experiment = client.get_experiment_by_name("svae_lab")
    (parent,) = client.search_runs([experiment.experiment_id], "tags.`svae_lab.role` = 'sweep'")
    return uri, client, experiment.experiment_id, parent


def _evaluate(uri, sweep_id, tmp_path, *overrides):
    command = [
        sys.executable, "-m", "svae_lab.evaluate", "--sweep", sweep_id, *overrides,
        "hydra.launcher.n_jobs=1", f"hydra.sweep.dir={tmp_path / 'multirun'}",
    ]  # fmt: skip
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri)
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


@pytest.mark.slow
def test_faults_are_scored_as_child_runs_and_severity_zero_is_the_clean_test(sweep_copy, tmp_path):
    uri, client, experiment_id, parent = sweep_copy
    sweep_id = parent.data.tags["svae_lab.sweep_id"]
    _evaluate(uri, sweep_id, tmp_path, "corruption=blocked_sector", "severity=0,0.5")
    children = client.search_runs(
        [experiment_id], f"tags.`mlflow.parentRunId` = '{parent.info.run_id}'"
    )
    trained = {r.info.run_id: r for r in children if "svae_lab.role" not in r.data.tags}
    evaluated = [r for r in children if r.data.tags.get("svae_lab.role") == "robustness"]
    assert len(trained) == 2 and len(evaluated) == 4  # 2 runs × 2 severities
    for run in evaluated:
        source = trained[run.data.tags["svae_lab.source_run"]]
        assert run.info.status == "FINISHED" and run.data.tags["method"] == "svae"
        assert run.data.tags["seed"] == source.data.tags["seed"]
        if run.data.tags["severity"] == "0":
            # No fault: the same features, the same model, the same test as in training.
            for key in ("test/kappa", "test/avg_acc", "test/acc/normal"):
                assert run.data.metrics[key] == pytest.approx(source.data.metrics[key], abs=1e-6)
        assert "test/event/held/alarm_share_normal" in run.data.metrics

    again = _evaluate(uri, sweep_id, tmp_path, "corruption=blocked_sector", "severity=0.5")
    assert again.count("already evaluated, skipped") == 2


@pytest.mark.parametrize("storage", ["memory", "mmap"])
def test_faults_are_scored_on_the_x_l_reading_the_run_was_trained_with(tmp_path, storage):
    import numpy as np

    from runlog_factory import make_dataset
    from svae_lab.core.robot import load_robot
    from svae_lab.evaluate import TestRuns
    from svae_lab.evaluation.fault_scores import faulty_outputs
    from svae_lab.train import compose_config
    from svae_lab.training.builders import build_datamodule

    root, _ = make_dataset(tmp_path / "data", load_robot("terrasentia"))
    trained = compose_config(
        [f"data.path={root}", "data.sector_features=authors_flags", f"data.storage={storage}"]
    )
    datamodule = build_datamodule(trained, load_robot(trained.robot))
    datamodule.setup()
    data = TestRuns().of(trained)
    assert data.sector_features == "authors_flags"
    seen = []

    def logits_of(x_h, x_l):
        seen.append((x_h, x_l))
        return np.zeros((len(x_h), 4))

    for _ in range(2):  # every pass sees the same test runs
        seen.clear()
        faulty_outputs(logits_of, data.logs(), data.robot, datamodule.stats, "blocked_sector",
                       0.0, sector_features=data.sector_features)  # fmt: skip
        # No fault: what the detector sees is its test split, x_l read as in training.
        test = datamodule.test_split
        assert len(seen) == len(test.run_ids)  # one run at a time
        np.testing.assert_array_equal(np.concatenate([x for x, _ in seen]), np.asarray(test.x_h))
        x_l = np.concatenate([x for _, x in seen])
        np.testing.assert_array_equal(x_l, datamodule.stats.apply(test.x_l))


def test_a_training_run_logs_event_scores_and_its_temperature(
    tiny_dataset, tmp_path, monkeypatch, new_store
):
    from svae_lab.train import compose_config, train

    uri = new_store(tmp_path / "mlflow.db")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    cfg = compose_config([
        f"data.path={tiny_dataset}", f"tracking.artifact_location={(tmp_path / 'a').as_uri()}",
        "trainer.max_epochs=1", "trainer.limit_train_batches=3",
        "trainer.enable_progress_bar=false", "model=mlp", "model.calibrate=temperature",
        "data.val_fraction=0.2",  # the temperature is fitted on validation runs
    ])  # fmt: skip
    metrics = train(cfg)
    client = MlflowClient(uri)
    (run,) = client.search_runs([client.get_experiment_by_name("svae_lab").experiment_id])
    logged = run.data.metrics
    for key in (
        "test/event/raw/episodes/all",
        "test/event/held/false_alarms",
        "test/anomaly/ap",
        "test/calibration/ece",
        "test/calibrated/temperature",
        "test/calibrated/ece",
    ):
        assert key in logged and logged[key] == pytest.approx(metrics[key])
    assert logged["test/calibrated/temperature"] > 0
    assert logged["test/event/raw/episodes/all"] >= 3  # every class occurs in the test runs
    names = {entry.path for entry in client.list_artifacts(run.info.run_id)}
    assert {"pr_curve.npz", "reliability.json", "reliability_calibrated.json"} <= names
    model = {entry.path for entry in client.list_artifacts(run.info.run_id, "model")}
    assert "model/calibration.json" in model
