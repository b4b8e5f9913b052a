"""The report from a hand-made MLflow store: Table 1 values, bold, seed counts, failed and missing
runs, the simplified matrix from counts, grouping by a param, logging, and clear errors."""

import csv
import errno
import json
import os
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imsave
from mlflow.entities import Metric, Param
from mlflow.tracking import MlflowClient

from svae_lab.core.robot import load_robot
from svae_lab.report import SweepNotFoundError, write_report
from svae_lab.report.__main__ import main
from svae_lab.report.stats import merge_obstacles, simplified_classes
from svae_lab.tracking.store import flatten

CLASSES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
ORCHARD = ["normal", "collision", "obstacle"]
PROFILE = "quick: 3 seeds, svae_uni 5 epochs"

# Test accuracy per class, in CLASSES order, and kappa; avg_acc is their mean.
SCORES = {
    ("mlp", 0): ([0.90, 0.50, 0.10, 0.70], 0.60),
    ("mlp", 1): ([0.92, 0.60, 0.20, 0.70], 0.62),
    ("mlp", 2): ([0.94, 0.70, 0.30, 0.70], 0.64),
    ("svae", 0): ([0.96, 0.80, 0.50, 0.60], 0.80),
    ("svae", 1): ([0.98, 0.84, 0.70, 0.64], 0.84),
}
# Counts with rows = actual, columns = predicted.
SVAE_COUNTS = {
    0: [[90, 5, 3, 2], [0, 8, 1, 1], [0, 2, 5, 3], [0, 1, 2, 17]],
    1: [[96, 2, 1, 1], [1, 9, 0, 0], [0, 4, 6, 0], [0, 2, 4, 14]],
}
MLP_COUNTS = [[80, 10, 5, 5], [2, 6, 1, 1], [1, 4, 2, 3], [0, 3, 3, 14]]
TIMELINE_T = np.arange(12) * 0.2
TIMELINE_TRUE = np.array([0, 0, 0, 1, 1, 1, 0, 0, 2, 2, 3, 3])


def _percent(counts) -> list:
    counts = np.asarray(counts, dtype=float)
    return (100 * counts / counts.sum(axis=1, keepdims=True)).T.tolist()


def _run(client, experiment_id, parent, method, seed, start, *, status="FINISHED", **extra):
    """One job of a sweep, recorded as `svae_lab.train` records it."""
    robot = load_robot(extra.get("robot", "terrasentia"))
    class_names = list(robot.class_names)
    tags = {
        "method": method,
        "seed": str(seed),
        "robot": robot.name,
        "dataset_fingerprint": "fp1234",
        "git_commit": "abc1234",
        "svae_lab.sweep_id": parent.data.tags["svae_lab.sweep_id"],
        "mlflow.parentRunId": parent.info.run_id,
    }
    run = client.create_run(experiment_id, start, tags, run_name=f"{method}-seed{seed}")
    run_id = run.info.run_id
    params = {"robot.class_names": str(class_names), "seed": str(seed), **extra.get("params", {})}
    params |= flatten({"event_classes": robot.event_classes}, "robot.")
    metrics = extra.get("metrics", {})
    client.log_batch(
        run_id,
        metrics=[Metric(key, value, 0, 0) for key, value in metrics.items()],
        params=[Param(key, value) for key, value in params.items()],
    )
    if status == "FINISHED":
        out = extra["tmp"] / run_id
        out.mkdir()
        counts = extra["counts"]
        (out / "confusion.json").write_text(
            json.dumps(
                {
                    "class_names": class_names,
                    "counts_actual_by_predicted": counts,
                    "percent_predicted_by_actual": _percent(counts),
                }
            )
        )
        y_true = TIMELINE_TRUE % len(class_names)
        y_pred = (y_true + seed + len(method)) % len(class_names)
        np.savez_compressed(
            out / "timeline.npz",
            run_id="run_007",
            t=TIMELINE_T,
            y_true=y_true,
            y_pred=y_pred,
            probs=np.eye(len(class_names))[y_pred],
            reset=np.zeros(12, dtype=bool),
            class_names=np.array(class_names),
        )
        if method == "svae":
            for name in ("reconstructions", "latent_grid"):
                imsave(out / f"{name}.png", np.full((4, 4), seed + start % 7, dtype=float))
        client.log_artifacts(run_id, str(out))
    if status != "RUNNING":
        client.set_terminated(run_id, status)
    return run_id


def _metrics(method, seed):
    accuracy, kappa = SCORES[(method, seed)]
    metrics = {f"test/acc/{name}": value for name, value in zip(CLASSES, accuracy)}
    timing = {"time/train_s": 10.0 * (int(seed) + 1)}  # 10, 20, 30 s
    return {**metrics, "test/avg_acc": float(np.mean(accuracy)), "test/kappa": kappa, **timing}


@pytest.fixture(scope="module")
def store(tmp_path_factory, new_store):
    """Two sweeps: "paper" (mlp, svae; a FAILED, a RUNNING and a missing seed), then a later
    α sweep of svae on a 3-class robot."""
    tmp = tmp_path_factory.mktemp("report_store")
    uri = new_store(tmp / "mlflow.db")
    client = MlflowClient(uri)
    experiment_id = client.create_experiment("svae_lab", (tmp / "artifacts").as_uri())
    art = tmp / "run_files"
    art.mkdir()

    paper = client.create_run(
        experiment_id,
        1_000,
        {
            "svae_lab.role": "sweep",
            "svae_lab.sweep_id": "sweep-paper",
            "svae_lab.profile": PROFILE,
            "svae_lab.overrides": "experiment=paper seed=range(3)",
            "git_commit": "abc1234",
        },
        run_name="sweep-paper",
    )
    start = 1_001
    for seed in range(3):
        _run(
            client,
            experiment_id,
            paper,
            "mlp",
            seed,
            start + seed,
            tmp=art,
            metrics=_metrics("mlp", seed),
            counts=MLP_COUNTS,
            params={"loss.alpha_factor": "0.01"},
        )
    for seed in range(2):
        _run(
            client,
            experiment_id,
            paper,
            "svae",
            seed,
            start + 10 + seed,
            tmp=art,
            metrics=_metrics("svae", seed),
            counts=SVAE_COUNTS[seed],
            params={"loss.alpha_factor": ["0.01", "0.1"][seed]},
        )
    # A failed job that logged a suspiciously good score before failing: it must not count.
    bogus = {"test/acc/traversable_obstacle": 0.99, "test/avg_acc": 0.99, "test/kappa": 0.99}
    _run(
        client,
        experiment_id,
        paper,
        "svae",
        2,
        start + 20,
        status="FAILED",
        metrics=bogus,
        params={"loss.alpha_factor": "0.1"},
    )
    _run(
        client,
        experiment_id,
        paper,
        "mlp",
        3,
        start + 21,
        status="RUNNING",
        params={"loss.alpha_factor": "0.01"},
    )
    client.set_terminated(paper.info.run_id, "FINISHED")

    alpha = client.create_run(
        experiment_id,
        2_000,
        {"svae_lab.role": "sweep", "svae_lab.sweep_id": "sweep-alpha", "git_commit": "def5678"},
    )
    for k, (factor, seed) in enumerate([(f, s) for f in ("0.1", "0.01") for s in (0, 1)]):
        kappa = {"0.01": 0.5, "0.1": 0.7}[factor] + 0.1 * seed
        metrics = {f"test/acc/{name}": kappa for name in ORCHARD}
        metrics |= {"test/avg_acc": kappa, "test/kappa": kappa}
        _run(
            client,
            experiment_id,
            alpha,
            "svae",
            seed,
            2_001 + k,
            tmp=art,
            metrics=metrics,
            counts=np.diag([5, 3, 2]).tolist(),
            robot="orchard_scout",
            params={"loss.alpha_factor": factor},
        )
    return uri, client, paper.info.run_id


@pytest.fixture(scope="module")
def paper_report(store, tmp_path_factory):
    uri, _, _ = store
    out = tmp_path_factory.mktemp("reports")
    return write_report("sweep-paper", tracking_uri=uri, out=out)


def _read_csv(path):
    with path.open() as handle:
        return {row[next(iter(row))]: row for row in csv.DictReader(handle)}


def test_table1_mean_std_bold_and_n_are_computed_over_finished_seeds(paper_report):
    assert paper_report.name == "paper"  # from the parent's `experiment=paper` override
    rows = _read_csv(paper_report / "tables" / "table1.csv")
    assert list(rows) == ["mlp", "svae"]  # the paper's order
    mlp, svae = rows["mlp"], rows["svae"]
    expected_mlp = {
        "normal": (92.0, 2.0),
        "row collision": (60.0, 10.0),
        "untraversable obstacle": (20.0, 10.0),
        "traversable obstacle": (70.0, 0.0),
        "average": (60.5, 5.5),
        "kappa": (0.62, 0.02),
    }
    root2 = np.sqrt(2.0)  # sample std (ddof=1) of two values d apart is d / √2
    expected_svae = {
        "normal": (97.0, 2 / root2),
        "row collision": (82.0, 4 / root2),
        "untraversable obstacle": (60.0, 20 / root2),
        "traversable obstacle": (62.0, 4 / root2),
        "average": (75.25, 7.5 / root2),
        "kappa": (0.82, 0.04 / root2),
    }
    for row, expected in ((mlp, expected_mlp), (svae, expected_svae)):
        for column, (mean, std) in expected.items():
            assert float(row[f"{column} mean"]) == pytest.approx(mean, rel=1e-12, abs=1e-12)
            assert float(row[f"{column} std"]) == pytest.approx(std, rel=1e-12, abs=1e-12)
    assert (mlp["n"], svae["n"]) == ("3", "2")
    assert mlp["best"] == "traversable obstacle"  # the FAILED run's 99 % did not count
    assert svae["best"] == "normal;row collision;untraversable obstacle;average;kappa"

    markdown = (paper_report / "tables" / "table1.md").read_text()
    assert "| mlp | 92.00 ± 2.00 | 60.00 ± 10.00 | 20.00 ± 10.00 | **70.00 ± 0.00** |" in markdown
    assert "**0.820 ± 0.028** | 2 |" in markdown
    latex = (paper_report / "tables" / "table1.tex").read_text()
    assert r"\toprule" in latex and r"\bottomrule" in latex
    assert r"$\mathbf{97.00 \pm 1.41}$" in latex


def test_table1_beside_the_paper_has_its_figures_and_the_differences(paper_report):
    rows = _read_csv(paper_report / "tables" / "table1_beside_paper.csv")
    assert list(rows) == ["mlp", "MLP, paper", "mlp − paper", "svae", "SVAE, paper", "svae − paper"]
    assert float(rows["SVAE, paper"]["average mean"]) == pytest.approx(82.00)
    assert float(rows["svae"]["average mean"]) == pytest.approx(75.25)
    assert float(rows["svae − paper"]["average mean"]) == pytest.approx(75.25 - 82.00)
    assert float(rows["mlp − paper"]["kappa mean"]) == pytest.approx(0.62 - 0.63)
    assert "Beside the paper's Table 1" in (paper_report / "report.md").read_text()


def test_table1_worst_seed_shows_each_rows_lowest_value(paper_report):
    rows = _read_csv(paper_report / "tables" / "table1_worst_seed.csv")
    assert list(rows) == ["mlp", "svae"]
    # svae's two seeds: untraversable 60 ± 20/√2, so 50 and 70; its worst is 50
    assert float(rows["svae"]["untraversable obstacle mean"]) == pytest.approx(50.0)
    assert float(rows["svae"]["kappa mean"]) == pytest.approx(0.80)
    assert float(rows["mlp"]["untraversable obstacle mean"]) == pytest.approx(10.0)
    assert rows["svae"]["untraversable obstacle std"] == ""  # a minimum, not a spread
    assert "Worst seed of each row" in (paper_report / "report.md").read_text()


def test_findings_are_checked_on_the_sweep_beside_the_paper(paper_report):
    text = (paper_report / "report.md").read_text()
    section = text[text.index("### Findings of the paper on this sweep") :]
    # mlp (60.5) against svae (75.25): svae best, mlp lowest; no svae_uni, vae_mlp or pca_mlr
    assert "| SVAE has the best average accuracy | ✓ svae 75.2, next mlp 60.5 |" in section
    assert "| MLP has the lowest average accuracy | ✓ mlp 60.5, next svae 75.2 |" in section
    assert (
        "| normal ≥ 96 % for every method | ✗ lowest mlp 92.0 | ✓ lowest pca_mlr 97.9 |" in section
    )
    assert "multi-modal beats uni-modal" not in section  # no svae_uni in this sweep
    assert "5 of 6 findings hold on this sweep." in section


def test_cost_table_has_time_per_run_and_recon_error_where_there_is_one(paper_report):
    rows = _read_csv(paper_report / "tables" / "cost.csv")
    seeds = {"mlp": [10.0, 20.0, 30.0], "svae": [10.0, 20.0]}
    for method, times in seeds.items():
        column = "training wall time per run (s)"
        assert float(rows[method][f"{column} mean"]) == pytest.approx(np.mean(times))
        assert float(rows[method][f"{column} std"]) == pytest.approx(np.std(times, ddof=1))
    assert rows["mlp"]["recon MAE (m) mean"] in ("", "nan")


def test_failed_running_and_missing_seeds_are_reported_not_averaged(paper_report):
    report = (paper_report / "report.md").read_text()
    reading = "x_l sector features: mean distance per sector (the paper's text)"
    assert report.splitlines()[0] == f"Profile: {PROFILE}; {reading}"
    assert "- mlp: 3 of 4 seeds finished; seed 3 RUNNING" in report
    assert "- svae: 2 of 4 seeds finished; seed 2 FAILED, seed 3 missing" in report
    assert "sweep-paper" in report and "abc1234" in report and "fp1234" in report
    assert "ddof=1" in report
    runs = list(csv.DictReader((paper_report / "runs.csv").open()))
    assert len(runs) == 8
    failed = next(r for r in runs if r["row"] == "svae" and r["seed"] == "2")
    assert (failed["status"], failed["counted"]) == ("FAILED", "False")


def test_confusion_matrices_and_simplified_matrix_from_counts(paper_report):
    rows = _read_csv(paper_report / "tables" / "confusion_svae.csv")
    # actual untraversable predicted as row collision: 20 % and 40 % of the seeds' actual class
    assert float(rows["row collision"]["untraversable obstacle mean"]) == pytest.approx(30.0)
    assert float(rows["row collision"]["untraversable obstacle std"]) == pytest.approx(20 / 2**0.5)

    simplified = _read_csv(paper_report / "tables" / "confusion_simplified_svae.csv")
    assert list(simplified) == ["normal", "row collision", "obstacle"]
    # Merged counts of actual obstacles: seed 0 → 27 of 30 predicted obstacle, seed 1 → 24 of 30
    # (averaging the two obstacle columns' percentages would give 87.5 and 75 instead).
    assert float(simplified["obstacle"]["obstacle mean"]) == pytest.approx(85.0)
    assert float(simplified["obstacle"]["obstacle std"]) == pytest.approx(10 / 2**0.5)
    assert float(simplified["row collision"]["obstacle mean"]) == pytest.approx(15.0)
    assert float(simplified["normal"]["normal mean"]) == pytest.approx(93.0)
    for name in ("confusion_mlp", "confusion_svae", "confusion_simplified_svae", "sensitivity"):
        assert (paper_report / "figures" / f"{name}.png").stat().st_size > 1000


def test_each_confusion_matrix_beside_the_papers_appendix_a(paper_report):
    rows = _read_csv(paper_report / "tables" / "confusion_svae_beside_paper.csv")
    assert list(rows)[:3] == ["normal", "normal, paper", "normal: ours − paper"]
    assert len(rows) == 12  # three rows per predicted class
    column = "untraversable obstacle mean"
    assert float(rows["row collision"][column]) == pytest.approx(30.0)  # ours, as above
    assert float(rows["row collision, paper"][column]) == pytest.approx(19.56)  # SVAE, appendix A
    assert float(rows["row collision: ours − paper"][column]) == pytest.approx(30.0 - 19.56)
    assert float(rows["untraversable obstacle, paper"][column]) == pytest.approx(58.45)
    mlp = _read_csv(paper_report / "tables" / "confusion_mlp_beside_paper.csv")
    assert float(mlp["normal, paper"]["row collision mean"]) == pytest.approx(26.03)
    assert rows["normal, paper"]["normal std"] == ""  # the paper's std is not ours
    report = (paper_report / "report.md").read_text()
    assert "Confusion matrix of svae beside SVAE's in the paper" in report


def test_merge_obstacles_sums_both_obstacle_rows_and_columns():
    obstacles = ["untraversable_obstacle", "traversable_obstacle"]
    merged = merge_obstacles(np.array(SVAE_COUNTS[0]), CLASSES, obstacles)
    np.testing.assert_array_equal(merged, [[90, 5, 5], [0, 8, 2], [0, 3, 27]])
    with pytest.raises(ValueError, match="do not contain two of"):
        merge_obstacles(np.eye(3), ORCHARD, ["obstacle"])


def test_the_merged_classes_and_their_name_come_from_the_class_list():
    names = ["normal", "rock", "obstacle", "log"]  # "obstacle" here is not one of the merged
    assert simplified_classes(names, ["rock", "log"]) == ["normal", "rock+log", "obstacle"]
    counts = np.arange(16).reshape(4, 4)
    merged = merge_obstacles(counts, names, ["log", "rock"])
    np.testing.assert_array_equal(merged, [[0, 1 + 3, 2], [4 + 12, 5 + 7 + 13 + 15, 6 + 14],
                                           [8, 9 + 11, 10]])  # fmt: skip


FIELD_ROVER = {
    "name": "field_rover",
    "class_names": ["normal", "stuck", "crash", "bump"],
    "event_classes": {
        "normal": "normal",
        "row_collision": "crash",
        "untraversable_obstacle": "stuck",
        "traversable_obstacle": "bump",
    },
}


def test_the_simplified_matrix_merges_the_robots_own_obstacle_classes(tmp_path, new_store):
    """A robot made here, with other class names in another order: its obstacle classes (what
    its config labels the obstacle situations as) are merged, whatever they are called."""
    uri = new_store(tmp_path / "mlflow.db")
    client = MlflowClient(uri)
    experiment_id = client.create_experiment("svae_lab", (tmp_path / "art").as_uri())
    tags = {"svae_lab.role": "sweep", "svae_lab.sweep_id": "rover"}
    parent = client.create_run(experiment_id, 1_000, tags, run_name="sweep-rover")
    files = tmp_path / "files"
    files.mkdir()
    counts = [[50, 2, 3, 1], [1, 6, 2, 1], [0, 1, 8, 1], [2, 3, 0, 5]]  # rows actual
    metrics = {f"test/acc/{name}": 0.5 for name in FIELD_ROVER["class_names"]}
    metrics |= {"test/avg_acc": 0.5, "test/kappa": 0.4}
    _run(client, experiment_id, parent, "svae", 0, 1_001, tmp=files, metrics=metrics,
         counts=counts, robot=FIELD_ROVER)  # fmt: skip
    report_dir = write_report("rover", tracking_uri=uri, out=tmp_path / "r", log_to_mlflow=False)
    simplified = _read_csv(report_dir / "tables" / "confusion_simplified_svae.csv")
    assert list(simplified) == ["normal", "obstacle", "crash"]
    # Actual obstacles (stuck + bump rows): 6 + 1 + 3 + 5 = 15 of 20 predicted stuck or bump,
    # 2 + 0 predicted crash, 1 + 2 normal.
    assert float(simplified["obstacle"]["obstacle mean"]) == pytest.approx(75.0)
    assert float(simplified["crash"]["obstacle mean"]) == pytest.approx(10.0)
    assert float(simplified["normal"]["obstacle mean"]) == pytest.approx(15.0)
    assert float(simplified["crash"]["crash mean"]) == pytest.approx(80.0)


def test_figures_come_from_the_median_kappa_seed(paper_report, store):
    _, client, _ = store
    report = (paper_report / "report.md").read_text()
    assert "mlp seed 1, svae seed 0" in report  # kappas .60 .62 .64 and .80 .84 (lower median)
    (svae_seed0,) = client.search_runs(
        [client.get_experiment_by_name("svae_lab").experiment_id],
        "attributes.run_name = 'svae-seed0' and tags.`svae_lab.sweep_id` = 'sweep-paper'",
    )
    original = client.download_artifacts(
        svae_seed0.info.run_id, "latent_grid.png", str(paper_report.parent)
    )
    copied = paper_report / "figures" / "latent_grid_svae.png"
    assert copied.read_bytes() == open(original, "rb").read()
    assert "figures/reconstructions_svae.png" in report


def test_report_files_are_logged_to_the_parent_run(paper_report, store):
    _, client, parent_id = store
    logged = {entry.path for entry in client.list_artifacts(parent_id, "report")}
    assert {"report/report.md", "report/runs.csv", "report/tables", "report/figures"} <= logged
    tables = {entry.path for entry in client.list_artifacts(parent_id, "report/tables")}
    assert {f"report/tables/table1.{suffix}" for suffix in ("md", "csv", "tex")} <= tables


def test_latest_sweep_grouped_by_a_param_on_a_three_class_robot(store, tmp_path):
    uri, _, _ = store
    report_dir = write_report(
        group_by="loss.alpha_factor", tracking_uri=uri, out=tmp_path, log_to_mlflow=False
    )
    assert report_dir.name == "sweep-alpha"  # the latest sweep; no experiment name recorded
    rows = _read_csv(report_dir / "tables" / "table1.csv")
    assert list(rows) == ["loss.alpha_factor=0.01", "loss.alpha_factor=0.1"]
    assert float(rows["loss.alpha_factor=0.1"]["kappa mean"]) == pytest.approx(0.75)
    assert rows["loss.alpha_factor=0.1"]["n"] == "2"
    report = (report_dir / "report.md").read_text()
    # No profile tag: the line only says which x_l reading the runs used (none recorded: mean).
    assert report.startswith("Profile: x_l sector features: mean distance per sector")
    # Both obstacle situations are one class on this robot (conf/robot/orchard_scout.yaml).
    assert "as ['obstacle'] of the classes ['normal', 'collision', 'obstacle']" in report
    assert "orchard_scout" in report


def test_group_by_a_param_keeps_the_method_when_the_sweep_has_several(store, tmp_path):
    uri, _, _ = store
    report_dir = write_report(
        "sweep-paper",
        group_by="loss.alpha_factor",
        tracking_uri=uri,
        out=tmp_path,
        name="alpha",
        log_to_mlflow=False,
    )
    rows = _read_csv(report_dir / "tables" / "table1.csv")
    assert list(rows) == [
        "loss.alpha_factor=0.01 (mlp)",
        "loss.alpha_factor=0.01 (svae)",
        "loss.alpha_factor=0.1 (svae)",
    ]
    assert [rows[label]["n"] for label in rows] == ["3", "1", "1"]
    with pytest.raises(ValueError, match="loss.alpha_factor"):
        write_report("sweep-paper", group_by="alpha_factor", tracking_uri=uri, out=tmp_path)


def test_missing_sweep_or_experiment_is_a_clear_error(store, tmp_path, capsys):
    uri, _, _ = store
    with pytest.raises(SweepNotFoundError, match="'nope' in experiment 'svae_lab'.*sweep-paper"):
        write_report("nope", tracking_uri=uri, out=tmp_path)
    with pytest.raises(SweepNotFoundError, match="no MLflow experiment 'other'"):
        write_report(experiment="other", tracking_uri=uri, out=tmp_path)
    assert main(["--sweep", "nope", "--tracking-uri", uri, "--out", str(tmp_path)]) == 2
    assert "no sweep 'nope' in experiment 'svae_lab'" in capsys.readouterr().err


def test_a_sweep_id_that_is_a_path_writes_only_inside_its_report_folder(tmp_path, new_store):
    """A shared store's sweep id `..` must not make the report delete or write outside `out/`."""
    uri = new_store(tmp_path / "store" / "mlflow.db")
    client = MlflowClient(uri)
    experiment_id = client.create_experiment("svae_lab", (tmp_path / "store" / "art").as_uri())
    tags = {"svae_lab.role": "sweep", "svae_lab.sweep_id": "..", "svae_lab.sweep_key": ".."}
    parent = client.create_run(experiment_id, 1_000, tags, run_name="sweep-..")
    files = tmp_path / "store" / "files"
    files.mkdir()
    _run(client, experiment_id, parent, "mlp", 0, 1_001, tmp=files, metrics=_metrics("mlp", 0),
         counts=MLP_COUNTS)  # fmt: skip
    client.set_terminated(parent.info.run_id, "FINISHED")
    out = tmp_path / "reports"
    (tmp_path / "report.md").write_text("mine")
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "keep.csv").write_text("mine")
    report_dir = write_report("..", tracking_uri=uri, out=out, log_to_mlflow=False)
    assert report_dir.parent == out and report_dir.name == parent.info.run_id
    assert (report_dir / "report.md").is_file()
    assert (tmp_path / "report.md").read_text() == "mine"
    assert (tmp_path / "tables" / "keep.csv").read_text() == "mine"


def test_methods_a_killed_sweep_never_started_are_listed_as_missing(tmp_path, new_store):
    uri = new_store(tmp_path / "mlflow.db")
    client = MlflowClient(uri)
    experiment_id = client.create_experiment("svae_lab", (tmp_path / "art").as_uri())
    tags = {
        "svae_lab.role": "sweep",
        "svae_lab.sweep_id": "cut",
        "svae_lab.jobs": '{"mlp": 1, "svae": 1}',
    }
    parent = client.create_run(experiment_id, 1_000, tags, run_name="sweep-cut")
    files = tmp_path / "files"
    files.mkdir()
    _run(client, experiment_id, parent, "mlp", 0, 1_001, tmp=files, metrics=_metrics("mlp", 0),
         counts=MLP_COUNTS)  # fmt: skip
    report_dir = write_report(
        "cut", tracking_uri=uri, out=tmp_path / "reports", log_to_mlflow=False
    )
    text = (report_dir / "report.md").read_text()
    assert "svae: 0 of 1 seeds finished; seed 0 missing" in text
    rows = list(csv.DictReader((report_dir / "runs.csv").open()))
    assert [(row["row"], row["status"]) for row in rows] == [
        ("mlp", "FINISHED"),
        ("svae", "missing"),
    ]


def _snapshot(root):
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_a_full_disk_keeps_the_previous_report_whole(store, tmp_path, capsys, monkeypatch):
    """Not the old `report.md` and `runs.csv` deleted first, then a report failed half-way with
    a 0-byte `calibration.csv`. A full disk is simulated: opening
    `tables/cost.csv` for writing leaves a 0-byte file and raises OSError(ENOSPC)."""
    uri, _, _ = store
    arguments = ["--sweep", "sweep-paper", "--name", "paper", "--tracking-uri", uri]
    arguments += ["--out", str(tmp_path)]
    assert main([*arguments, "--no-log"]) == 0
    before = _snapshot(tmp_path)
    capsys.readouterr()
    real_open = Path.open

    def open_on_a_full_disk(path, mode="r", *args, **kwargs):
        if path.name == "cost.csv" and "w" in mode:
            real_open(path, mode, *args, **kwargs).close()
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr(Path, "open", open_on_a_full_disk)
    assert main(arguments) == 1
    error = capsys.readouterr().err
    report_dir = tmp_path / "paper"
    assert error == (
        f"svae_lab.report: {report_dir}: could not write a report: No space left on device "
        f"({report_dir / 'tables' / 'cost.csv'}); what was there before is unchanged\n"
    )
    assert _snapshot(tmp_path) == before  # the old report, every file; nothing beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper"]


@pytest.mark.parametrize(
    ("make", "why"),
    [
        (lambda out: out.write_text("x"), "exists and is not a folder; a report is a folder"),
        (
            lambda out: (out.mkdir(), (out / "notes.md").write_text("mine")),
            "not empty and not a report (no report.md)",
        ),
        (
            lambda out: (out.mkdir(), (out / "report.md").touch(), (out / "notes.md").touch()),
            "holds ['notes.md'], which a report does not contain",
        ),
    ],
    ids=["a file", "a folder that is not a report", "a report with other files"],
)
def test_a_report_is_written_only_where_nothing_else_is_lost(store, tmp_path, capsys, make, why):
    """The report folder is replaced whole, so one that holds anything but a
    report is refused, with nothing touched."""
    uri, _, _ = store
    report_dir = tmp_path / "paper"
    make(report_dir)
    before = sorted(str(p) for p in tmp_path.rglob("*"))
    arguments = ["--sweep", "sweep-paper", "--name", "paper", "--tracking-uri", uri]
    code = main([*arguments, "--out", str(tmp_path)])
    assert code == 2
    assert capsys.readouterr().err == f"svae_lab.report: {report_dir}: {why}" + (
        "; choose a new or empty folder: nothing else is ever replaced\n"
        if "no report.md" in why
        else "; replacing the folder would delete them: move them, or choose a new folder\n"
        if "holds" in why
        else "\n"
    )
    assert sorted(str(p) for p in tmp_path.rglob("*")) == before


def test_a_report_inside_the_store_is_refused(tmp_path, new_store, capsys):
    """`--out` inside the MLflow store's artefacts."""
    uri = new_store(tmp_path / "mlflow.db")
    out = tmp_path / "artifacts" / "reports"
    code = main(["--name", "paper", "--tracking-uri", uri, "--out", str(out)])
    assert code == 2
    error = capsys.readouterr().err
    assert error.startswith(f"svae_lab.report: {out / 'paper'}: lies inside the input ")
    assert not out.exists()
