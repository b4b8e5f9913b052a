"""Batch prediction over a dataset, and the same decisions streamed scan by scan."""

import dataclasses
import errno
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from sklearn.metrics import cohen_kappa_score

from bundle_factory import make_toy_bundle
from runlog_factory import make_dataset
from svae_lab.core.robot import load_robot
from svae_lab.data.runlog import RunLogError, read_dataset, write_dataset
from svae_lab.deploy import Detector
from svae_lab.deploy.decision import DecisionSettings
from svae_lab.predict import main, predict

ROBOT = load_robot("terrasentia")
# A hold, a gap rule and a debounce, so that streaming and batch must agree on all three.
SETTINGS = DecisionSettings(hold_s=0.5, max_gap_s=0.3, debounce_k=2, debounce_n=3)


@pytest.fixture(scope="module")
def toy_bundle(tmp_path_factory):
    path = tmp_path_factory.mktemp("bundle") / "toy"
    make_toy_bundle(path, ROBOT, seed=4, decision=SETTINGS)
    return path


def test_predict_writes_steps_and_the_report_metrics(toy_bundle, tiny_dataset, tmp_path):
    out = tmp_path / "preds.parquet"
    summary = predict(toy_bundle, tiny_dataset, out, threads=1, progress=False)
    table = pq.read_table(out).to_pandas()
    dataset = read_dataset(tiny_dataset)
    assert len(table) == dataset.n_steps
    assert list(table.run_id.unique()) == [run.run_id for run in dataset.runs]
    probs = np.stack(table.probs.to_numpy())
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-5)
    assert (table["class"].to_numpy() == probs.argmax(axis=1)).all()
    labelled = table.label.to_numpy() >= 0
    kappa = cohen_kappa_score(table.label[labelled], table["class"][labelled])
    assert summary["raw"]["kappa"] == pytest.approx(kappa, abs=1e-9)
    assert summary["held"]["n_steps"] == int(labelled.sum())
    written = json.loads((tmp_path / "preds.metrics.json").read_text())
    assert written["raw"]["acc"].keys() == set(ROBOT.class_names)


def test_batch_and_streaming_give_identical_decisions(toy_bundle, tiny_dataset, tmp_path):
    out = tmp_path / "preds.parquet"
    predict(toy_bundle, tiny_dataset, out, threads=1, progress=False)
    table = pq.read_table(out).to_pandas()
    detector = Detector(toy_bundle)
    held_somewhere = False
    for run in read_dataset(tiny_dataset).runs:
        detector.clear()
        rows = table[table.run_id == run.run_id]
        steps = [
            detector.step(run.ranges[i], run.v_left[i], run.v_right[i], t=run.t[i],
                          reset=bool(run.reset[i]))
            for i in range(run.n_steps)
        ]  # fmt: skip
        assert [s.decision for s in steps] == rows.decision.tolist()
        assert [s.raw_class for s in steps] == rows["class"].tolist()
        np.testing.assert_allclose(
            np.stack([s.probs for s in steps]), np.stack(rows.probs.to_numpy()), atol=1e-6
        )
        held_somewhere |= any(s.held for s in steps)
    assert held_somewhere  # the runs have resets, so the hold was exercised


def test_dataset_of_another_robot(toy_bundle, tiny_dataset_orchard, tmp_path, capsys):
    code = main([str(toy_bundle), str(tiny_dataset_orchard), "--out", str(tmp_path / "p.parquet")])
    assert code == 2
    error = capsys.readouterr().err
    assert "dataset.json: field 'robot' is 'orchard_scout'" in error
    assert "bundle is for robot 'terrasentia'" in error


def unlabelled_copy(dataset: Path, root: Path) -> Path:
    """The dataset's first two runs with every label -1, as a new dataset."""
    source = read_dataset(dataset)
    runs = [dataclasses.replace(run, label=np.full(run.n_steps, -1, np.int8))
            for run in source.runs[:2]]  # fmt: skip
    return write_dataset(root, source.info, runs)


def test_unlabelled_data_leaves_no_scores_of_earlier_data_beside_its_predictions(
    toy_bundle, tiny_dataset, tmp_path
):
    out, scores = tmp_path / "preds.parquet", tmp_path / "preds.metrics.json"
    predict(toy_bundle, tiny_dataset, out, threads=1, progress=False)
    assert json.loads(scores.read_text())["raw"]["n_steps"] > 0
    unlabelled = unlabelled_copy(tiny_dataset, tmp_path / "unlabelled")
    summary = predict(toy_bundle, unlabelled, out, threads=1, progress=False)
    assert "raw" not in summary
    assert not scores.exists()  # the labelled data's scores are gone with its predictions
    assert len(pq.read_table(out)) == read_dataset(unlabelled).n_steps
    assert sorted(path.name for path in tmp_path.iterdir()) == ["preds.parquet", "unlabelled"]


def test_a_failed_write_leaves_the_earlier_predictions_and_no_partial_file(
    toy_bundle, tiny_dataset, tmp_path, monkeypatch
):
    out, scores = tmp_path / "preds.parquet", tmp_path / "preds.metrics.json"
    predict(toy_bundle, tiny_dataset, out, threads=1, progress=False)
    before = out.read_bytes(), scores.read_bytes()

    def disk_full(table, path, **_):
        Path(path).write_bytes(b"PAR1 half a file")
        raise OSError(28, "No space left on device")

    unlabelled = unlabelled_copy(tiny_dataset, tmp_path / "unlabelled")
    monkeypatch.setattr(pq, "write_table", disk_full)
    with pytest.raises(OSError, match="No space left"):
        predict(toy_bundle, unlabelled, out, threads=1, progress=False)
    assert (out.read_bytes(), scores.read_bytes()) == before  # the old pair, whole
    names = ["preds.metrics.json", "preds.parquet", "unlabelled"]
    assert sorted(path.name for path in tmp_path.iterdir()) == names


def test_a_bad_run_late_in_the_dataset_names_its_file_and_nothing_is_written(
    toy_bundle, tiny_dataset, tmp_path
):
    source = read_dataset(tiny_dataset)
    runs = source.runs[:3]
    runs[-1].ranges[4, 10] = np.nan  # read one run at a time: found after two runs predicted
    bad = write_dataset(tmp_path / "bad", source.info, runs)
    out = tmp_path / "preds.parquet"
    message = rf"{runs[-1].run_id}\.parquet: row 4, field 'ranges': NaN"
    with pytest.raises(RunLogError, match=message):
        predict(toy_bundle, bad, out, threads=1, progress=False)
    assert sorted(path.name for path in tmp_path.iterdir()) == ["bad"]


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under `root` (links as where they point), with its bytes."""
    return {
        str(path.relative_to(root)): os.readlink(path) if path.is_symlink() else path.read_bytes()
        for path in sorted(root.rglob("*"))
        if path.is_symlink() or path.is_file()
    }


@pytest.fixture()
def own_inputs(toy_bundle, tmp_path):
    """A bundle and a small dataset of this test alone, so that a write the command should
    have refused cannot spoil another test's."""
    bundle = shutil.copytree(toy_bundle, tmp_path / "bundle")
    data, _ = make_dataset(tmp_path / "data", ROBOT, n_runs=2, n_steps=20)
    os.symlink(data / "runs" / "run_001.parquet", tmp_path / "link.parquet")
    return bundle, data


@pytest.mark.parametrize(
    ("out", "why"),
    [
        ("data/runs/run_000.parquet", r"lies inside the input .*/data; writing there would change"),
        ("data/dataset.json", r"lies inside the input .*/data; writing there would change"),
        ("data", r"is a folder; give the path of the file to write"),
        ("link.parquet", r"lies inside the input .*/data"),
        ("bundle/detector.json", r"lies inside the input .*/bundle"),
    ],
)
def test_an_out_that_is_an_input_or_a_folder_is_refused_and_nothing_is_touched(
    own_inputs, tmp_path, capsys, out, why
):
    """`--out DATA/runs/…` must not replace a run log with predictions (and exit 0)."""
    bundle, data = own_inputs
    before = snapshot(tmp_path)
    code = main([str(bundle), str(data), "--out", str(tmp_path / out), "--no-progress"])
    error = capsys.readouterr().err
    assert code == 2
    assert len(error.splitlines()) == 1 and error.startswith("svae_lab.predict: ")
    assert re.search(why, error), error
    assert snapshot(tmp_path) == before


def test_a_full_disk_is_one_line_naming_the_file_and_exit_status_1(
    own_inputs, tmp_path, capsys, monkeypatch
):
    """A full disk is simulated: the lowest write, `pq.write_table`, raises
    OSError(ENOSPC) after writing half a file, as a write on a full disk does."""
    bundle, data = own_inputs
    out = tmp_path / "preds.parquet"
    assert main([str(bundle), str(data), "--out", str(out), "--no-progress"]) == 0
    before = snapshot(tmp_path)
    capsys.readouterr()

    def disk_full(table, path, **_):
        Path(path).write_bytes(b"PAR1 half a file")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pq, "write_table", disk_full)
    assert main([str(bundle), str(data), "--out", str(out), "--no-progress"]) == 1
    error = capsys.readouterr().err
    assert error == (
        f"svae_lab.predict: {out}: could not write the predictions: No space left on device; "
        "what was there before is unchanged\n"
    )
    assert snapshot(tmp_path) == before  # the old predictions, whole, and no temporary file


@pytest.mark.parametrize("file", ["data/dataset.json", "bundle/detector.json"])
def test_a_json_file_that_is_not_utf8_is_one_line_naming_it(own_inputs, tmp_path, capsys, file):
    """Not a `UnicodeDecodeError` traceback."""
    bundle, data = own_inputs
    (tmp_path / file).write_bytes((tmp_path / file).read_bytes() + "\n# Süd".encode("latin-1"))
    code = main([str(bundle), str(data), "--out", str(tmp_path / "p.parquet"), "--no-progress"])
    error = capsys.readouterr().err
    assert code == 2
    assert len(error.splitlines()) == 1
    assert f"{tmp_path / file}: line " in error and ": not UTF-8 text (byte 0xfc" in error
