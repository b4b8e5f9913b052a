import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from runlog_factory import make_dataset, make_run
from svae_lab.core.robot import load_robot
from svae_lab.data.runlog import DatasetInfo, RunLogError, read_dataset, write_dataset


@pytest.fixture(scope="module")
def robot():
    return load_robot("terrasentia")


@pytest.fixture()
def dataset(tmp_path, robot):
    root, runs = make_dataset(tmp_path / "ds", robot, n_runs=3, n_steps=20)
    return root, runs


def _rewrite(root, run_id, **columns):
    """Replace or drop columns of one run file (None drops the column)."""
    path = root / "runs" / f"{run_id}.parquet"
    table = pq.read_table(path)
    for name, values in columns.items():
        index = table.column_names.index(name)
        table = table.remove_column(index)
        if values is not None:
            table = table.add_column(index, name, values)
    pq.write_table(table, path)
    return path


def test_round_trip_is_exact(dataset, robot):
    root, runs = dataset
    loaded = read_dataset(root, robot)
    assert [r.run_id for r in loaded.runs] == [r.run_id for r in runs]
    for original, read in zip(runs, loaded.runs):
        np.testing.assert_array_equal(original.ranges, read.ranges)  # +inf survives
        np.testing.assert_array_equal(original.label, read.label)
        np.testing.assert_array_equal(original.t, read.t)
    assert loaded.n_steps == sum(r.n_steps for r in runs)
    assert sum(loaded.class_counts().values()) == loaded.n_steps


def test_second_robot_round_trip(tmp_path):
    robot = load_robot("orchard_scout")
    root, _ = make_dataset(tmp_path / "ds", robot, n_runs=2, n_steps=12)
    assert read_dataset(root, robot).runs[0].ranges.shape == (12, 720)


def test_millimetre_units_are_converted(dataset, robot):
    root, runs = dataset
    info = json.loads((root / "dataset.json").read_text())
    info["range_units"] = "mm"
    (root / "dataset.json").write_text(json.dumps(info))
    loaded = read_dataset(root, robot)
    np.testing.assert_allclose(loaded.runs[0].ranges, runs[0].ranges / 1000, rtol=1e-6)


def test_wrong_beam_count(dataset, robot):
    root, _ = dataset
    ranges = pa.FixedSizeListArray.from_arrays(pa.array(np.ones(20 * 1000, np.float32)), 1000)
    _rewrite(root, "run_000", ranges=ranges)
    with pytest.raises(RunLogError, match=r"run_000.parquet: row 0, field 'ranges': 1000 beams"):
        read_dataset(root, robot)


def test_variable_length_list_names_the_row(dataset, robot):
    root, _ = dataset
    rows = [[1.0] * 1080] * 5 + [[1.0] * 1079] + [[1.0] * 1080] * 14
    _rewrite(root, "run_000", ranges=pa.array(rows, pa.list_(pa.float32())))
    with pytest.raises(RunLogError, match=r"run_000.parquet: row 5, field 'ranges': 1079 beams"):
        read_dataset(root, robot)


def _write_run(root, robot, run):
    info = json.loads((root / "dataset.json").read_text())
    write_dataset(root, DatasetInfo.for_robot(robot), [run])
    # keep the other runs listed as they were
    info["runs"][run.run_id] = run.n_steps
    (root / "dataset.json").write_text(json.dumps(info))


@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (lambda r: r.ranges.__setitem__((7, 3), np.nan), r"row 7, field 'ranges': NaN at beam 3"),
        (lambda r: r.ranges.__setitem__((4, 9), -0.5), r"row 4, field 'ranges': negative range"),
        (lambda r: r.label.__setitem__(6, 9), r"row 6, field 'label': 9 is outside the class list"),
        (lambda r: r.label.__setitem__(2, -3), r"row 2, field 'label': -3"),
        (lambda r: r.t.__setitem__(5, r.t[4]), r"row 5, field 't': time .* does not increase"),
        (lambda r: r.v_left.__setitem__(3, np.nan), r"row 3, field 'v_left': not a finite"),
    ],
)
def test_bad_values_name_file_row_and_field(dataset, robot, corrupt, message):
    root, runs = dataset
    run = make_run(robot, "run_002", 20, seed=2)
    run.t = run.t.copy()
    corrupt(run)
    _write_run(root, robot, run)
    with pytest.raises(RunLogError, match="run_002.parquet: " + message):
        read_dataset(root, robot)


def test_missing_column(dataset, robot):
    root, _ = dataset
    _rewrite(root, "run_001", reset=None)
    with pytest.raises(RunLogError, match=r"run_001.parquet: missing column\(s\) \['reset'\]"):
        read_dataset(root, robot)


def test_empty_run(dataset, robot):
    root, _ = dataset
    run = make_run(robot, "run_001", 20, seed=1)
    for name in ("t", "ranges", "v_left", "v_right", "label", "reset"):
        setattr(run, name, getattr(run, name)[:0])
    _write_run(root, robot, run)
    with pytest.raises(RunLogError, match=r"run_001.parquet: the run is empty"):
        read_dataset(root, robot)


def test_manifest_disagreements(dataset, robot):
    root, _ = dataset
    info = json.loads((root / "dataset.json").read_text())
    info["runs"]["run_000"] = 99
    (root / "dataset.json").write_text(json.dumps(info))
    with pytest.raises(RunLogError, match=r"has 20 rows but dataset.json field 'runs' says 99"):
        read_dataset(root, robot)
    info["runs"]["run_000"] = 20
    info["runs"]["run_999"] = 5
    (root / "dataset.json").write_text(json.dumps(info))
    with pytest.raises(RunLogError, match=r"lists \['run_999'\] but there is no such file"):
        read_dataset(root, robot)
    del info["runs"]["run_999"], info["runs"]["run_002"]
    (root / "dataset.json").write_text(json.dumps(info))
    with pytest.raises(RunLogError, match=r"\['run_002.parquet'\] are not listed"):
        read_dataset(root, robot)


def test_manifest_fields(dataset, robot, tmp_path):
    root, _ = dataset
    with pytest.raises(RunLogError, match=r"robot 'orchard_scout' has 720"):
        read_dataset(root, load_robot("orchard_scout"))
    info = json.loads((root / "dataset.json").read_text())
    del info["class_names"]
    (root / "dataset.json").write_text(json.dumps(info))
    with pytest.raises(RunLogError, match=r"dataset.json: field class_names: missing"):
        read_dataset(root, robot)
    (root / "dataset.json").write_text("{not json")
    with pytest.raises(RunLogError, match=r"dataset.json: line 1: not valid JSON"):
        read_dataset(root, robot)
    with pytest.raises(RunLogError, match=r"dataset.json: missing"):
        read_dataset(tmp_path / "nowhere", robot)
