"""Every bad input the platform must refuse, beside the message it must give.

Each case builds its input under `tmp_path` and returns the call that must fail; the table says
what the error must say. A case that stops raising, or raises something vaguer, fails here.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from authors_factory import edit_line, write_authors_run
from runlog_factory import make_dataset
from svae_lab.core.robot import load_robot
from svae_lab.data.balance import ClassBalance
from svae_lab.data.importers.authors import import_authors_csv
from svae_lab.data.runlog import read_dataset
from svae_lab.deploy.bundle import read_spec
from svae_lab.report import write_report
from svae_lab.train import compose_config
from svae_lab.training.config_checks import check_config

TERRASENTIA = load_robot("terrasentia")


# ---- the authors' CSV importer ------------------------------------------------------------


def _import(source, destination, **options):
    return lambda: import_authors_csv(source, destination, **options)


def _edited(tmp_path, file: str, line: int, edit, labels=(0, 1, 0)):
    """Import one authors' run whose `file` ("lidar" or "system") has line `line` edited."""
    lidar, system = write_authors_run(tmp_path / "src", "run", list(labels))
    edit_line(lidar if file == "lidar" else system, line, edit)
    return _import(tmp_path / "src", tmp_path / "out")


def non_empty_destination(tmp_path):
    write_authors_run(tmp_path / "src", "run", [0, 1, 0])
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("not a dataset")
    return _import(tmp_path / "src", tmp_path / "out")


def overwrite_of_a_folder_that_is_no_dataset(tmp_path):
    write_authors_run(tmp_path / "src", "run", [0, 1, 0])
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "notes.txt").write_text("not a dataset")
    return _import(tmp_path / "src", tmp_path / "out", overwrite=True)


def existing_dataset_without_overwrite(tmp_path):
    write_authors_run(tmp_path / "src", "run", [0, 1, 0])
    import_authors_csv(tmp_path / "src", tmp_path / "out")
    return _import(tmp_path / "src", tmp_path / "out")


def first_cell_not_a_number(tmp_path):
    return _edited(tmp_path, "lidar", 0, lambda line: "oops" + line[line.index(",") :])


def time_going_back(tmp_path):
    return _edited(
        tmp_path, "lidar", 16, lambda line: "99.000" + line[line.index(",") :], labels=[0, 1, 0, 0]
    )


def with_cell(index: int, value: str):
    """An edit that sets cell `index` of a CSV line to `value`."""
    return lambda line: ",".join(value if k == index else c for k, c in enumerate(line.split(",")))


def negative_range(tmp_path):
    return _edited(tmp_path, "lidar", 8, lambda line: line.replace(",1010,", ",-1010,", 1))


def nan_wheel_velocity(tmp_path):
    return _edited(tmp_path, "system", 2, with_cell(41, "inf"))


def float_label_in_csv(tmp_path):
    return _edited(tmp_path, "system", 1, lambda line: line.rsplit(",", 1)[0] + ",0.7")


def short_lidar_line(tmp_path):
    return _edited(tmp_path, "lidar", 16, lambda line: line.rsplit(",", 3)[0])


def empty_lidar_line(tmp_path):
    return _edited(tmp_path, "lidar", 8, lambda line: "")


def empty_cell_in_a_system_line(tmp_path):
    return _edited(tmp_path, "system", 1, with_cell(10, ""))


def lidar_lines_whose_cells_balance_out(tmp_path):
    lidar, _ = write_authors_run(tmp_path / "src", "run", [0, 1, 0])
    edit_line(lidar, 8, lambda line: line + ",1000")  # one cell more, and one fewer later
    edit_line(lidar, 16, lambda line: line.rsplit(",", 1)[0])
    return _import(tmp_path / "src", tmp_path / "out")


def extra_lidar_lines(tmp_path):
    lidar, _ = write_authors_run(tmp_path / "src", "run", [0, 1, 0])
    longer, _ = write_authors_run(tmp_path / "longer", "run", [0, 1, 0, 0])
    lidar.write_text(longer.read_text())
    return _import(tmp_path / "src", tmp_path / "out")


def files_named_differently(tmp_path):
    write_authors_run(tmp_path / "src", "run_a", [0, 1, 0])
    _, system = write_authors_run(tmp_path / "src", "run_b", [0, 1, 0])
    (tmp_path / "src" / "lidar" / "run_b.csv").rename(tmp_path / "src" / "lidar" / "run_c.csv")
    return _import(tmp_path / "src", tmp_path / "out")


def run_id_with_path_characters(tmp_path):
    write_authors_run(tmp_path / "src", "..hidden", [0, 1, 0])
    return _import(tmp_path / "src", tmp_path / "out")


# ---- the run-log reader -------------------------------------------------------------------


def _dataset_with(tmp_path, **columns):
    """A small dataset whose run_001 has `columns` replaced (Arrow arrays)."""
    root, _ = make_dataset(tmp_path / "ds", TERRASENTIA, n_runs=2, n_steps=20)
    path = root / "runs" / "run_001.parquet"
    table = pq.read_table(path)
    for name, values in columns.items():
        index = table.column_names.index(name)
        table = table.remove_column(index).add_column(index, name, values)
    pq.write_table(table, path)
    return lambda: read_dataset(root, TERRASENTIA)


def float_label(tmp_path):
    labels = np.zeros(27)
    labels[4] = 0.7
    return _dataset_with(tmp_path, label=pa.array(labels))


def reset_of_two(tmp_path):
    reset = np.zeros(27, dtype=np.int64)
    reset[3] = 2
    return _dataset_with(tmp_path, reset=pa.array(reset))


def reset_of_minus_five(tmp_path):
    reset = np.zeros(27, dtype=np.int64)
    reset[8] = -5
    return _dataset_with(tmp_path, reset=pa.array(reset))


def float_reset(tmp_path):
    return _dataset_with(tmp_path, reset=pa.array(np.zeros(27)))


def _info_with(tmp_path, **fields):
    root, _ = make_dataset(tmp_path / "ds", TERRASENTIA, n_runs=2, n_steps=20)
    info = json.loads((root / "dataset.json").read_text()) | fields
    (root / "dataset.json").write_text(json.dumps(info))
    return lambda: read_dataset(root, TERRASENTIA)


def angle_as_string(tmp_path):
    return _info_with(tmp_path, angle_min_deg="-135")


def beams_as_float(tmp_path):
    return _info_with(tmp_path, n_beams=1080.0)


def class_names_not_strings(tmp_path):
    return _info_with(tmp_path, class_names=[0, 1, 2, 3])


def step_count_as_string(tmp_path):
    return _info_with(tmp_path, runs={"run_000": "20", "run_001": 27})


def run_id_escaping_the_folder(tmp_path):
    return _info_with(tmp_path, runs={"../run_000": 20, "run_001": 27})


def system_rate_other_than_the_robot(tmp_path):
    return _info_with(tmp_path, system_rate_hz=10.0)


def wheel_speeds_as_a_number(tmp_path):
    return _info_with(tmp_path, wheel_speeds=1)


def range_units_in_centimetres(tmp_path):
    return _info_with(tmp_path, range_units="cm")


def no_runs(tmp_path):
    return _info_with(tmp_path, runs={})


def negative_step_count(tmp_path):
    return _info_with(tmp_path, runs={"run_000": 20, "run_001": -27})


def a_later_format(tmp_path):
    return _info_with(tmp_path, format_version=2)


def unknown_dataset_field(tmp_path):
    return _info_with(tmp_path, operator="ann")


def infinite_system_rate(tmp_path):
    return _info_with(tmp_path, system_rate_hz=float("inf"))  # json.dumps writes Infinity


def dataset_json_a_list(tmp_path):
    root, _ = make_dataset(tmp_path / "ds", TERRASENTIA, n_runs=2, n_steps=20)
    (root / "dataset.json").write_text('["run_000"]')
    return lambda: read_dataset(root, TERRASENTIA)


# ---- files that cannot be decoded -------------------------------------------------------------


LATIN_1 = '{"robot": "terrasentia", "note": "Feld S\u00fcd"}\n'.encode("latin-1")
"""A JSON file saved by an editor in Latin-1: the ü is byte 0xfc, not UTF-8."""


def _dataset_root(tmp_path):
    return make_dataset(tmp_path / "ds", TERRASENTIA, n_runs=2, n_steps=20)[0]


def dataset_json_not_utf8(tmp_path):
    root = _dataset_root(tmp_path)
    (root / "dataset.json").write_bytes(LATIN_1)
    return lambda: read_dataset(root, TERRASENTIA)


def dataset_json_a_symlink_loop(tmp_path):
    root = _dataset_root(tmp_path)
    (root / "dataset.json").unlink()
    os.symlink("dataset.json", root / "dataset.json")
    return lambda: read_dataset(root, TERRASENTIA)


def run_file_a_symlink_loop(tmp_path):
    root = _dataset_root(tmp_path)
    (root / "runs" / "run_001.parquet").unlink()
    os.symlink("run_001.parquet", root / "runs" / "run_001.parquet")
    return lambda: read_dataset(root, TERRASENTIA)


def run_file_not_parquet(tmp_path):
    root = _dataset_root(tmp_path)
    (root / "runs" / "run_001.parquet").write_text("t,ranges\n0.0,1.0\n")
    return lambda: read_dataset(root, TERRASENTIA)


def detector_json_not_utf8(tmp_path):
    (tmp_path / "bundle").mkdir()
    (tmp_path / "bundle" / "detector.json").write_bytes(LATIN_1)
    return lambda: read_spec(tmp_path / "bundle")


def robot_config_not_utf8(tmp_path):
    (tmp_path / "mine.yaml").write_bytes("name: s\u00fcd\n".encode("latin-1"))
    return lambda: load_robot(tmp_path / "mine.yaml")


def robot_config_with_a_nan(tmp_path):
    (tmp_path / "mine.yaml").write_text("name: mine\nclip_m: .nan\n")
    return lambda: load_robot(tmp_path / "mine.yaml")


# ---- the report ------------------------------------------------------------------------------


def report_name_that_is_a_path(tmp_path):
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    return lambda: write_report("paper", name="../elsewhere", tracking_uri=uri, out=tmp_path)


# ---- the training config, checked when composed ------------------------------------------------


def _composed(*overrides):
    cfg = compose_config(overrides)
    return lambda: check_config(cfg)


def negative_learning_rate(tmp_path):
    return _composed("model=svae", "model.optimizer.lr=-0.001")


def zero_eval_batch_size(tmp_path):
    return _composed("data.eval_batch_size=0")


def misspelt_select_metric(tmp_path):
    return _composed("select_metric=val/avg_ac")


def seed_not_a_number(tmp_path):
    return _composed("seed=abc")


def zero_epochs(tmp_path):
    return _composed("trainer.max_epochs=0")


def all_steps_as_test_fraction(tmp_path):
    return _composed("data.test_fraction=1.0")


def infinite_alpha_factor(tmp_path):
    return _composed("model=svae", "model.loss.alpha_factor=inf")


def nan_range_noise(tmp_path):
    return _composed("data.range_noise=nan")


def infinite_robot_range(tmp_path):
    return _composed("robot.lidar.range_max_m=inf")


def negative_range_noise(tmp_path):
    return _composed("data.range_noise=-0.1")


def zero_latent_size(tmp_path):
    return _composed("model=svae", "model.latent_dim=0")


def zero_layer_width(tmp_path):
    return _composed("model=mlp", "model.hidden=[1024,0]")


def zero_variance(tmp_path):
    return _composed("model=svae", "model.loss.sigma2=0")


def zero_mmap_threshold(tmp_path):
    return _composed("data.mmap_threshold_gb=0")


def negative_seed(tmp_path):
    return _composed("seed=-1")


def keep_over_one(tmp_path):
    cfg = compose_config([])
    cfg.data.balance = {"normal": ClassBalance(keep=1.5, copies=1)}  # as an experiment file may
    return lambda: check_config(cfg)


def debounce_k_over_n(tmp_path):
    return _composed("evaluation.decision.debounce_k=4")


def negative_tolerance(tmp_path):
    return _composed("evaluation.tolerance_s=-1")


def negative_batch_limit(tmp_path):
    return _composed("trainer.limit_train_batches=-2")


CASES = [
    # item 2: the destination of an import
    (non_empty_destination, r"out: not empty; writing into it would mix old and new files"),
    (overwrite_of_a_folder_that_is_no_dataset, r"out: not empty and not a run-log dataset"),
    (existing_dataset_without_overwrite, r"out: not empty.*pass --overwrite"),
    # item 3: no line is taken for a header unless it is made of column names
    (first_cell_not_a_number, r"lidar/run.csv: line 1, column 0 \(timestamp\): 'oops' is not a"),
    # item 4: the reader's checks, naming the CSV file and line
    (time_going_back, r"lidar/run.csv: line 17, field 't': time 99.0 does not increase"),
    (negative_range, r"lidar/run.csv: line 9, field 'ranges': negative range -1.01"),
    (nan_wheel_velocity, r"system/run.csv: line 3, field 'v_right': not a finite number"),
    (float_label_in_csv, r"system/run.csv: line 2, last column \(label\): '0.7', expected one"),
    (short_lidar_line, r"lidar/run.csv: line 17: 1079 columns, the lines before have 1082"),
    (empty_lidar_line, r"lidar/run.csv: line 9: 1 columns, .* \(an empty line\)"),
    (empty_cell_in_a_system_line, r"system/run.csv: line 2, column 10 \(unused\): '' is not a"),
    (lidar_lines_whose_cells_balance_out, r"lidar/run.csv: line 9: 1083 columns, the lines befo"),
    (extra_lidar_lines, r"lidar/run.csv: 32 LiDAR lines, .* the 8 lines from line 25 on would"),
    (files_named_differently, r"do not pair up by name \(without a partner: \['run_b.csv', 'run"),
    (run_id_with_path_characters, r"run '..hidden': run id '..hidden' is not a plain file name"),
    # item 5: labels, resets and dataset.json fields of the wrong type
    (float_label, r"run_001.parquet: field 'label' has type double, expected integers"),
    (reset_of_two, r"run_001.parquet: row 3, field 'reset': 2, expected 0 or 1"),
    (reset_of_minus_five, r"run_001.parquet: row 8, field 'reset': -5, expected 0 or 1"),
    (float_reset, r"run_001.parquet: field 'reset' has type double, expected booleans"),
    (angle_as_string, r"dataset.json: field angle_min_deg: .* valid number, got '-135'"),
    (beams_as_float, r"dataset.json: field n_beams: .* valid integer, got 1080.0"),
    (class_names_not_strings, r"dataset.json: field class_names\[0\]: .* valid string, got 0"),
    (step_count_as_string, r"dataset.json: field runs.run_000: .* valid integer, got '20'"),
    (run_id_escaping_the_folder, r"dataset.json: field runs: run id '../run_000' is not a plain"),
    (wheel_speeds_as_a_number, r"dataset.json: field wheel_speeds: .* valid boolean, got 1"),
    (range_units_in_centimetres, r"dataset.json: field range_units: Input should be 'm' or 'mm'"),
    (no_runs, r"dataset.json: field runs: .* at least 1 item"),
    (negative_step_count, r"dataset.json: field runs.run_001: .* greater than or equal to 0"),
    (a_later_format, r"dataset.json: field format_version: this svae_lab reads version 1, got 2"),
    (unknown_dataset_field, r"dataset.json: field operator: unknown field"),
    (infinite_system_rate, r"dataset.json: field system_rate_hz: .* finite number, got inf"),
    (dataset_json_a_list, r"dataset.json: top level: must be a JSON object, got \['run_000'\]"),
    (system_rate_other_than_the_robot, r"field 'system_rate_hz' is 10.0 but robot 'terrasentia'"),
    # a file that cannot be decoded is named, with why
    (dataset_json_not_utf8, r"ds/dataset.json: line 1: not UTF-8 text \(byte 0xfc at offset 40\)"),
    (dataset_json_a_symlink_loop, r"ds/dataset.json: cannot be read \(a loop of symlinks\)"),
    (run_file_a_symlink_loop, r"runs/run_001.parquet: cannot be read \(a loop of symlinks\)"),
    (run_file_not_parquet, r"runs/run_001.parquet: not a readable Parquet file \(.*magic bytes"),
    (detector_json_not_utf8, r"bundle/detector.json: line 1: not UTF-8 text \(byte 0xfc"),
    (robot_config_not_utf8, r"mine.yaml: line 1: not UTF-8 text \(byte 0xfc at offset 7\)"),
    (robot_config_with_a_nan, r"mine.yaml: robot.clip_m: nan, expected a finite number"),
    # item 6: nothing that becomes a path may leave the report folder
    (report_name_that_is_a_path, r"report name '../elsewhere' is not a plain folder name"),
    # item 10: values that would fail late fail when composed, naming the key
    (negative_learning_rate, r"model.optimizer.lr: -0.001, expected a positive learning rate"),
    (zero_eval_batch_size, r"data.eval_batch_size: 0, expected a positive integer"),
    (misspelt_select_metric, r"select_metric: 'val/avg_ac' is not a validation metric"),
    (seed_not_a_number, r"seed: 'abc' is not an integer"),
    (zero_epochs, r"trainer.max_epochs: 0, expected a positive integer"),
    (all_steps_as_test_fraction, r"data.test_fraction: 1.0, expected a fraction strictly between"),
    # no number may be nan or inf, and each key is in its range, when composed
    (infinite_alpha_factor, r"model.loss.alpha_factor: inf, expected a finite number"),
    (nan_range_noise, r"data.range_noise: nan, expected a finite number"),
    (infinite_robot_range, r"robot.lidar.range_max_m: inf, expected a finite number"),
    (negative_range_noise, r"data.range_noise: -0.1, expected a noise scale >= 0"),
    (zero_latent_size, r"model.latent_dim: 0, expected a positive integer"),
    (zero_layer_width, r"model.hidden\[1\]: 0, expected a layer width >= 1"),
    (zero_variance, r"model.loss.sigma2: 0, expected a variance > 0"),
    (zero_mmap_threshold, r"data.mmap_threshold_gb: 0.0, expected a size in GB > 0"),
    (negative_seed, r"seed: -1, expected a seed in \[0, 2\*\*32\)"),
    (keep_over_one, r"data.balance.normal.keep: 1.5, expected \(0, 1\]"),
    (debounce_k_over_n, r"evaluation.decision.debounce_k: must be <= debounce_n=3, got 4"),
    (negative_tolerance, r"evaluation.tolerance_s: -1, expected seconds >= 0"),
    (negative_batch_limit, r"trainer.limit_train_batches: -2, expected a number of batches"),
]


@pytest.mark.parametrize(("make_input", "message"), CASES, ids=[case.__name__ for case, _ in CASES])
def test_bad_input_is_refused_with_a_message_naming_it(tmp_path, make_input, message):
    action = make_input(tmp_path)
    with pytest.raises(ValueError, match=message):
        action()
