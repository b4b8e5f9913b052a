"""Run logs, the on-disk dataset format (DESIGN.md §3).

A dataset is a directory::

    dataset.json            robot, beam geometry, range units, class names, format version, runs
    runs/<run_id>.parquet   one row per time step: t, ranges, v_left, v_right, label, reset

`read_dataset` validates everything and fails with a `RunLogError` that names the file, the row
and the field; nothing is silently dropped or reordered.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from svae_lab.robot import RobotConfig

FORMAT_VERSION = 1
COLUMNS = ("t", "ranges", "v_left", "v_right", "label", "reset")
UNLABELLED = -1
_RANGE_SCALE = {"m": 1.0, "mm": 1e-3}
RUN_ID_PATTERN = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_.\-]*")


class RunLogError(ValueError):
    """A dataset on disk is malformed; the message names the file, row and field."""


@dataclass
class RunLog:
    """One run: T time steps at the system rate. Ranges are in metres, +inf for no return."""

    run_id: str
    t: np.ndarray  # (T,) float64, seconds, strictly increasing
    ranges: np.ndarray  # (T, H) float32, metres
    v_left: np.ndarray  # (T,) float32, m/s
    v_right: np.ndarray  # (T,) float32, m/s
    label: np.ndarray  # (T,) int8, class index or -1 (unlabelled)
    reset: np.ndarray  # (T,) bool, the operator repositioned the robot before this step

    @property
    def n_steps(self) -> int:
        return len(self.t)


@dataclass
class DatasetInfo:
    """The contents of `dataset.json`."""

    robot: str
    n_beams: int
    angle_min_deg: float
    angle_increment_deg: float
    class_names: list[str]
    system_rate_hz: float
    runs: dict[str, int] = field(default_factory=dict)  # run_id -> number of steps
    range_units: str = "m"
    format_version: int = FORMAT_VERSION
    source: dict[str, Any] = field(default_factory=dict)  # where the data came from

    @classmethod
    def for_robot(cls, robot: RobotConfig, source: dict[str, Any] | None = None) -> DatasetInfo:
        return cls(
            robot=robot.name,
            n_beams=robot.lidar.n_beams,
            angle_min_deg=robot.lidar.angle_min_deg,
            angle_increment_deg=robot.lidar.angle_increment_deg,
            class_names=list(robot.class_names),
            system_rate_hz=robot.system_rate_hz,
            source=dict(source or {}),
        )


@dataclass
class Dataset:
    root: Path
    info: DatasetInfo
    runs: list[RunLog]

    @property
    def n_steps(self) -> int:
        return sum(run.n_steps for run in self.runs)

    def class_counts(self) -> dict[str, int]:
        labels = np.concatenate([run.label for run in self.runs])
        return {name: int((labels == i).sum()) for i, name in enumerate(self.info.class_names)}


def numeric_array(column: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A numeric or boolean Arrow column without nulls, as a NumPy array.

    pyarrow's own `to_numpy` imports pandas on first use (≈ 0.8 s a process, measured on a
    2-core Xeon), which is most of the time an import takes; reading the buffer does not.
    """
    array = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
    if array.null_count:
        raise ValueError("numeric_array: the column has nulls")
    data = array.buffers()[1]
    if pa.types.is_boolean(array.type):
        bits = np.unpackbits(np.frombuffer(data, np.uint8), bitorder="little")
        return bits[array.offset : array.offset + len(array)].astype(bool)
    dtype = np.dtype(array.type.to_pandas_dtype())
    return np.frombuffer(data, dtype, count=len(array), offset=array.offset * dtype.itemsize)


def write_dataset(root: str | Path, info: DatasetInfo, runs: list[RunLog]) -> Path:
    """Write runs and `dataset.json` under `root` (created; existing run files are replaced)."""
    root = Path(root)
    (root / "runs").mkdir(parents=True, exist_ok=True)
    info.runs = {}
    for run in runs:
        check_run_id(run.run_id, str(root / "runs"))
        write_run(root / "runs" / f"{run.run_id}.parquet", run, info.n_beams)
        info.runs[run.run_id] = run.n_steps
    (root / "dataset.json").write_text(json.dumps(asdict(info), indent=2) + "\n")
    return root


def write_run(path: Path, run: RunLog, n_beams: int) -> None:
    """Write one run as `runs/<run_id>.parquet` (t, ranges as a fixed-size list, …, reset)."""
    ranges = np.ascontiguousarray(run.ranges, dtype=np.float32)
    if ranges.ndim != 2 or ranges.shape[1] != n_beams:
        raise RunLogError(f"{path}: ranges has shape {ranges.shape}, expected (T, {n_beams})")
    table = pa.table(
        {
            "t": pa.array(np.asarray(run.t, dtype=np.float64)),
            "ranges": pa.FixedSizeListArray.from_arrays(pa.array(ranges.reshape(-1)), n_beams),
            "v_left": pa.array(np.asarray(run.v_left, dtype=np.float32)),
            "v_right": pa.array(np.asarray(run.v_right, dtype=np.float32)),
            "label": pa.array(np.asarray(run.label, dtype=np.int8)),
            "reset": pa.array(np.asarray(run.reset, dtype=bool)),
        }
    )
    pq.write_table(table, path, compression="zstd")


# field of dataset.json -> (accepted JSON types, what the message says is expected)
_INFO_TYPES: dict[str, tuple[tuple[type, ...], str]] = {
    "robot": ((str,), "a string"),
    "n_beams": ((int,), "a positive integer"),
    "angle_min_deg": ((int, float), "a number"),
    "angle_increment_deg": ((int, float), "a number"),
    "class_names": ((list,), "a list of strings"),
    "system_rate_hz": ((int, float), "a positive number"),
    "runs": ((dict,), "an object mapping run ids to step counts"),
    "range_units": ((str,), "'m' or 'mm'"),
    "format_version": ((int,), "an integer"),
    "source": ((dict,), "an object"),
}


def read_info(root: str | Path) -> DatasetInfo:
    """Read and check `dataset.json`: every field present, of its type, and sensible."""
    path = Path(root) / "dataset.json"
    if not path.is_file():
        raise RunLogError(f"{path}: missing; a run-log dataset needs a dataset.json")
    try:
        raw = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise RunLogError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(raw, dict):
        raise RunLogError(f"{path}: expected a JSON object at the top level")
    required = ("robot", "n_beams", "angle_min_deg", "angle_increment_deg", "class_names")
    for key in (*required, "system_rate_hz", "runs"):
        if key not in raw:
            raise RunLogError(f"{path}: field '{key}' is missing")
    unknown = set(raw) - set(DatasetInfo.__dataclass_fields__)
    if unknown:
        raise RunLogError(f"{path}: unknown field(s) {sorted(unknown)}")
    for key, value in raw.items():
        types, expected = _INFO_TYPES[key]
        if isinstance(value, bool) or not isinstance(value, types):
            raise RunLogError(f"{path}: field '{key}' is {value!r}, expected {expected}")
    info = DatasetInfo(**raw)
    if info.format_version != FORMAT_VERSION:
        raise RunLogError(
            f"{path}: field 'format_version' is {info.format_version}, "
            f"this svae_lab reads version {FORMAT_VERSION}"
        )
    if info.n_beams <= 0:
        raise RunLogError(f"{path}: field 'n_beams' must be a positive integer, got {info.n_beams}")
    if not math.isfinite(info.system_rate_hz) or info.system_rate_hz <= 0:
        raise RunLogError(
            f"{path}: field 'system_rate_hz' must be a positive number, got {info.system_rate_hz}"
        )
    if not info.class_names or not all(isinstance(name, str) for name in info.class_names):
        raise RunLogError(
            f"{path}: field 'class_names' is {info.class_names!r}, expected a list of strings"
        )
    if info.range_units not in _RANGE_SCALE:
        raise RunLogError(
            f"{path}: field 'range_units' must be 'm' or 'mm', got {info.range_units}"
        )
    if not info.runs:
        raise RunLogError(f"{path}: field 'runs' must map run ids to step counts, and not be empty")
    for run_id, n_steps in info.runs.items():
        check_run_id(run_id, f"{path}: field 'runs'")
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
            raise RunLogError(
                f"{path}: field 'runs', run {run_id!r}: {n_steps!r} steps, "
                "expected a number of steps"
            )
    return info


def check_robot_matches(info: DatasetInfo, robot: RobotConfig, where: str) -> None:
    """A dataset is only used with the robot whose beams, classes and rate it was recorded with."""
    expected = {
        "n_beams": robot.lidar.n_beams,
        "angle_min_deg": robot.lidar.angle_min_deg,
        "angle_increment_deg": robot.lidar.angle_increment_deg,
        "class_names": list(robot.class_names),
        "system_rate_hz": float(robot.system_rate_hz),
    }
    for key, value in expected.items():
        actual = getattr(info, key)
        same = math.isclose(actual, value) if isinstance(value, float) else actual == value
        if not same:
            raise RunLogError(
                f"{where}: field '{key}' is {actual!r} but robot '{robot.name}' has {value!r}"
            )


def read_dataset(root: str | Path, robot: RobotConfig | None = None) -> Dataset:
    """Read and validate a run-log dataset (checked against `robot` when given)."""
    root = Path(root)
    info = read_info(root)
    if robot is not None:
        check_robot_matches(info, robot, str(root / "dataset.json"))
    files = {p.stem for p in (root / "runs").glob("*.parquet")}
    listed = set(info.runs)
    if listed - files:
        raise RunLogError(
            f"{root / 'dataset.json'}: field 'runs' lists {sorted(listed - files)} "
            f"but there is no such file under {root / 'runs'}"
        )
    if files - listed:
        raise RunLogError(
            f"{root / 'runs'}: file(s) {sorted(f + '.parquet' for f in files - listed)} "
            f"are not listed in dataset.json field 'runs'"
        )
    runs = [_read_run(root / "runs" / f"{run_id}.parquet", run_id, info) for run_id in info.runs]
    return Dataset(root=root, info=info, runs=runs)


def _read_run(path: Path, run_id: str, info: DatasetInfo) -> RunLog:
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as error:
        raise RunLogError(f"{path}: not a readable Parquet file ({error})") from None
    missing = [name for name in COLUMNS if name not in table.column_names]
    if missing:
        raise RunLogError(f"{path}: missing column(s) {missing}; expected {list(COLUMNS)}")
    n_rows = table.num_rows
    if n_rows == 0:
        raise RunLogError(f"{path}: the run is empty (0 rows)")
    if info.runs[run_id] != n_rows:
        raise RunLogError(
            f"{path}: has {n_rows} rows but dataset.json field 'runs' says {info.runs[run_id]}"
        )
    ranges = _read_ranges(path, table.column("ranges"), info.n_beams)
    ranges *= np.float32(_RANGE_SCALE[info.range_units])
    run = RunLog(
        run_id=run_id,
        t=_numeric(path, table, "t", np.float64),
        ranges=ranges,
        v_left=_numeric(path, table, "v_left", np.float32),
        v_right=_numeric(path, table, "v_right", np.float32),
        label=_labels(path, table),
        reset=_resets(path, table),
    )
    if (problem := find_problem(run, len(info.class_names))) is not None:
        raise RunLogError(f"{path}: row {problem.row}, field '{problem.field}': {problem.message}")
    run.label = run.label.astype(np.int8)
    return run


def _read_ranges(path: Path, column: pa.ChunkedArray, n_beams: int) -> np.ndarray:
    array = column.combine_chunks()
    if column.null_count:
        row = int(np.flatnonzero(array.is_null().to_numpy(zero_copy_only=False))[0])
        raise RunLogError(f"{path}: row {row}, field 'ranges': null instead of a list of ranges")
    if pa.types.is_fixed_size_list(array.type):
        width = array.type.list_size
        if width != n_beams:
            raise RunLogError(
                f"{path}: row 0, field 'ranges': {width} beams, dataset.json says {n_beams}"
            )
    elif pa.types.is_list(array.type) or pa.types.is_large_list(array.type):
        lengths = np.diff(array.offsets.to_numpy())
        wrong = np.flatnonzero(lengths != n_beams)
        if wrong.size:
            row = int(wrong[0])
            raise RunLogError(
                f"{path}: row {row}, field 'ranges': {lengths[row]} beams, "
                f"dataset.json says {n_beams}"
            )
    else:
        raise RunLogError(
            f"{path}: field 'ranges' has type {array.type}, expected a list of floats"
        )
    values = array.flatten().to_numpy(zero_copy_only=False).astype(np.float32, copy=False)
    return values.reshape(len(array), n_beams).copy()


def _numeric(path: Path, table: pa.Table, name: str, dtype: type) -> np.ndarray:
    column = table.column(name)
    if column.null_count:
        row = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0])
        raise RunLogError(f"{path}: row {row}, field '{name}': null")
    values = column.to_numpy()
    if not np.issubdtype(values.dtype, np.number) or values.dtype == bool:
        raise RunLogError(f"{path}: field '{name}' has type {column.type}, expected a number")
    return values.astype(dtype, copy=False)


def _labels(path: Path, table: pa.Table) -> np.ndarray:
    column = table.column("label")
    if not pa.types.is_integer(column.type):
        raise RunLogError(
            f"{path}: field 'label' has type {column.type}, expected integers (class indices); "
            "a float label would be truncated"
        )
    return _numeric(path, table, "label", np.int64)


def _resets(path: Path, table: pa.Table) -> np.ndarray:
    column = table.column("reset")
    if column.null_count:
        row = int(np.flatnonzero(column.is_null().to_numpy(zero_copy_only=False))[0])
        raise RunLogError(f"{path}: row {row}, field 'reset': null")
    if pa.types.is_boolean(column.type):
        return column.to_numpy(zero_copy_only=False).astype(bool)
    if not pa.types.is_integer(column.type):
        raise RunLogError(
            f"{path}: field 'reset' has type {column.type}, expected booleans (or integers 0/1)"
        )
    values = column.to_numpy()
    if (row := _first((values != 0) & (values != 1))) is not None:
        raise RunLogError(f"{path}: row {row}, field 'reset': {values[row]}, expected 0 or 1")
    return values.astype(bool)


def _first(mask: np.ndarray) -> int | None:
    rows = np.flatnonzero(mask)
    return int(rows[0]) if rows.size else None


@dataclass(frozen=True)
class RunProblem:
    """What is wrong with one run: the row (time step), the field and what was found."""

    row: int
    field: str
    message: str


def find_problem(run: RunLog, n_classes: int) -> RunProblem | None:
    """The first problem of a run, or None: the checks every reader and writer applies."""
    nan_rows = np.isnan(run.ranges).any(axis=1)
    if (row := _first(nan_rows)) is not None:
        beam = int(np.flatnonzero(np.isnan(run.ranges[row]))[0])
        return RunProblem(row, "ranges", f"NaN at beam {beam}")
    negative = (run.ranges < 0).any(axis=1)
    if (row := _first(negative)) is not None:
        beam = int(np.flatnonzero(run.ranges[row] < 0)[0])
        return RunProblem(row, "ranges", f"negative range {run.ranges[row, beam]:g} at beam {beam}")
    for name in ("t", "v_left", "v_right"):
        if (row := _first(~np.isfinite(getattr(run, name)))) is not None:
            return RunProblem(row, name, "not a finite number")
    if (row := _first(np.diff(run.t) <= 0)) is not None:
        return RunProblem(
            row + 1,
            "t",
            f"time {run.t[row + 1]} does not increase (previous row: {run.t[row]})",
        )
    bad_label = (run.label < UNLABELLED) | (run.label >= n_classes)
    if (row := _first(bad_label)) is not None:
        return RunProblem(
            row,
            "label",
            f"{run.label[row]} is outside the class list "
            f"(0..{n_classes - 1}, or -1 for unlabelled)",
        )
    return None


def check_run_id(run_id: object, where: str) -> None:
    """A run id becomes a file name: letters, digits, `_`, `-`, `.`, not starting with a dot."""
    if not isinstance(run_id, str) or not RUN_ID_PATTERN.fullmatch(run_id):
        raise RunLogError(
            f"{where}: run id {run_id!r} is not a plain file name "
            "(letters, digits, '_', '-', '.'; not starting with '.')"
        )
