"""The report's event-level, calibration and robustness sections from a hand-made MLflow store."""

import csv
import json

import numpy as np
import pytest
from mlflow.entities import Metric, Param
from mlflow.tracking import MlflowClient

from svae_lab.evaluation.anomaly_pr import anomaly_pr_curve
from svae_lab.evaluation.reliability import reliability_bins
from svae_lab.report import write_report

CLASSES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
# method, seed → episode recall (raw), false alarms per hour (raw), kappa
RUNS = {("mlp", 0): (0.50, 30.0, 0.40), ("mlp", 1): (0.70, 50.0, 0.50),
        ("svae", 0): (0.80, 10.0, 0.70), ("svae", 1): (1.00, 20.0, 0.80)}  # fmt: skip


def _log(client, run_id, metrics, params=None):
    client.log_batch(
        run_id,
        metrics=[Metric(k, v, 0, 0) for k, v in metrics.items()],
        params=[Param(k, v) for k, v in (params or {}).items()],
    )


@pytest.fixture(scope="module")
def report(tmp_path_factory, new_store):
    tmp = tmp_path_factory.mktemp("report_evaluation")
    uri = new_store(tmp / "mlflow.db")
    client = MlflowClient(uri)
    experiment = client.create_experiment("svae_lab", (tmp / "artifacts").as_uri())
    parent = client.create_run(experiment, 1, {"svae_lab.role": "sweep",
                                               "svae_lab.sweep_id": "quick"})  # fmt: skip
    parent_id = parent.info.run_id
    rng = np.random.default_rng(0)
    y = rng.choice(4, 200, p=[0.7, 0.1, 0.1, 0.1])
    trained = {}
    for start, ((method, seed), (recall, alarms, kappa)) in enumerate(RUNS.items(), 2):
        tags = {"method": method, "seed": str(seed), "svae_lab.sweep_id": "quick",
                "mlflow.parentRunId": parent_id}  # fmt: skip
        run_id = client.create_run(
            experiment, start, tags, run_name=f"{method}-seed{seed}"
        ).info.run_id
        metrics = {f"test/acc/{name}": 0.5 for name in CLASSES}
        metrics |= {"test/avg_acc": 0.5, "test/kappa": kappa,
                    "test/event/raw/episode_recall/all": recall,
                    "test/event/raw/false_alarms_per_h": alarms,
                    "test/event/raw/episodes/row_collision": 7.0,
                    "test/event/held/episode_recall/all": recall - 0.1,
                    "test/anomaly/ap": recall / 2}  # fmt: skip
        _log(client, run_id, metrics, {"robot.class_names": str(CLASSES), "seed": str(seed)})
        probs = np.full((200, 4), 0.1) + 0.6 * np.eye(4)[(y + seed) % 4]
        out = tmp / run_id
        out.mkdir()
        np.savez_compressed(out / "pr_curve.npz", **anomaly_pr_curve(probs, y).to_arrays())
        (out / "reliability.json").write_text(json.dumps(reliability_bins(probs, y).to_dict()))
        client.log_artifacts(run_id, str(out))
        client.set_terminated(run_id, "FINISHED")
        trained[(method, seed)] = run_id
    # Robustness runs of `python -m svae_lab.evaluate`: kappa falls with the severity.
    for (method, seed), run_id in trained.items():
        for severity in (0.1, 0.3):
            tags = {"mlflow.parentRunId": parent_id, "svae_lab.role": "robustness",
                    "svae_lab.source_run": run_id, "method": method, "seed": str(seed),
                    "corruption": "beam_dropout", "severity": f"{severity:g}"}  # fmt: skip
            child = client.create_run(experiment, 100, tags).info.run_id
            kappa = RUNS[(method, seed)][2] - severity
            _log(client, child, {"test/kappa": kappa, "test/avg_acc": 0.5 - severity})
            client.set_terminated(child, "FINISHED")
    client.set_terminated(parent_id, "FINISHED")
    folder = write_report("quick", tracking_uri=uri, out=tmp / "reports", log_to_mlflow=False)
    return folder, (folder / "report.md").read_text()


def _csv_row(path, row):
    with open(path) as handle:
        return next(line for line in csv.DictReader(handle) if line[next(iter(line))] == row)


def test_robustness_runs_do_not_count_as_training_jobs(report):
    folder, text = report
    assert "| svae | " in text and "seeds finished" in text
    with open(folder / "runs.csv") as handle:
        assert len(list(csv.DictReader(handle))) == 4  # two methods × two seeds, nothing more


def test_event_tables_hold_mean_and_std_over_seeds_with_the_best_in_bold(report):
    folder, text = report
    row = _csv_row(folder / "tables" / "events_raw.csv", "svae")
    assert float(row["episode recall (%) mean"]) == pytest.approx(90.0)
    assert float(row["episode recall (%) std"]) == pytest.approx(np.std([80, 100], ddof=1))
    assert float(row["false alarms / h mean"]) == pytest.approx(15.0)
    assert row["best"] == "episode recall (%);false alarms / h"  # fewer false alarms is better
    held = _csv_row(folder / "tables" / "events_held.csv", "mlp")
    assert float(held["episode recall (%) mean"]) == pytest.approx(50.0)
    assert "Test episodes: 7 row collision" in text
    assert "| **90.0 ± 14.1** |" in text
    calibration = _csv_row(folder / "tables" / "calibration.csv", "mlp")
    assert float(calibration["anomaly AP mean"]) == pytest.approx(0.3)
    assert "ECE after T mean" not in calibration  # no run fitted a temperature
    assert (folder / "figures" / "pr_curves.png").stat().st_size > 0
    assert (folder / "figures" / "reliability.png").stat().st_size > 0


def test_robustness_table_has_the_clean_test_at_severity_zero(report):
    folder, text = report
    clean = _csv_row(folder / "tables" / "robustness_kappa.csv", "beam_dropout 0")
    assert float(clean["svae mean"]) == pytest.approx(0.75)
    faulty = _csv_row(folder / "tables" / "robustness_kappa.csv", "beam_dropout 0.3")
    assert float(faulty["mlp mean"]) == pytest.approx(0.15)
    assert float(faulty["svae std"]) == pytest.approx(np.std([0.4, 0.5], ddof=1))
    assert "## Robustness to sensor faults" in text
    assert (folder / "figures" / "robustness.png").stat().st_size > 0
