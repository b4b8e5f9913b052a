"""Run logs, the on-disk dataset format (docs/how-to/formats.md#run-logs): read and write a dataset.

    dataset = read_dataset(root, robot)           # validated, or a RunLogError
    write_dataset(root, DatasetInfo.for_robot(robot), runs)

A dataset is a directory::

    dataset.json            robot, beam geometry, range units, class names, format version, runs
    runs/<run_id>.parquet   one row per time step: t, ranges, v_left, v_right, label, reset

`read_dataset` validates everything and fails with a `RunLogError` that names the file, the row
and the field; nothing is silently dropped or reordered. The records are in
`svae_lab.data.schema` (and importable from here), the checks in `run_checks` and `dataset_json`.
"""

from __future__ import annotations

import errno
import json
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from svae_lab.data.dataset_json import check_robot_matches, read_info
from svae_lab.data.run_checks import RunProblem, find_problem, first_row
from svae_lab.data.schema import (
    COLUMNS,
    FORMAT_VERSION,
    RANGE_SCALE,
    UNLABELLED,
    Dataset,
    DatasetInfo,
    RunLog,
    RunLogError,
    check_run_id,
)

if TYPE_CHECKING:
    from svae_lab.core.robot import RobotConfig

__all__ = [
    "COLUMNS",
    "FORMAT_VERSION",
    "UNLABELLED",
    "Dataset",
    "DatasetInfo",
    "RunLog",
    "RunLogError",
    "RunProblem",
    "check_robot_matches",
    "check_run_id",
    "find_problem",
    "numeric_array",
    "read_dataset",
    "read_info",
    "read_run_table",
    "read_runs",
    "run_files",
    "unreadable",
    "write_dataset",
    "write_run",
]


def numeric_array(column: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A numeric or boolean Arrow column without nulls, as a NumPy array.

    pyarrow's own `to_numpy` imports pandas on first use, which is most of the time an import
    takes; reading the buffer does not.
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


def write_dataset(root: str | Path, info: DatasetInfo, runs: Iterable[RunLog]) -> Path:
    """Write runs and `dataset.json` under `root` (created; existing run files are replaced);
    each run is written as it comes, so `runs` may be a generator."""
    root = Path(root)
    (root / "runs").mkdir(parents=True, exist_ok=True)
    info.runs = {}
    for run in runs:
        check_run_id(run.run_id, str(root / "runs"))
        write_run(root / "runs" / f"{run.run_id}.parquet", run, info.n_beams)
        info.runs[run.run_id] = run.n_steps
    (root / "dataset.json").write_text(json.dumps(info.model_dump(), indent=2) + "\n")
    return root


def arrow_array(values: np.ndarray, dtype: type | np.dtype) -> pa.Array:
    """A 1-D NumPy array as an Arrow array of `dtype`, without nulls (`numeric_array` reversed).

    `pa.array` imports pandas on first use to ask whether `values` is a pandas type (most of what
    writing a dataset costs); the buffers say all it needs.
    """
    values = np.ascontiguousarray(values, dtype=dtype).reshape(-1)
    if values.dtype == np.bool_:
        data = np.packbits(values, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), len(values), [None, pa.py_buffer(data)])
    kind = pa.from_numpy_dtype(values.dtype)
    return pa.Array.from_buffers(kind, len(values), [None, pa.py_buffer(values)])


def write_run(path: Path, run: RunLog, n_beams: int) -> None:
    """Write one run as `runs/<run_id>.parquet` (t, ranges as a fixed-size list, …, reset)."""
    ranges = np.ascontiguousarray(run.ranges, dtype=np.float32)
    if ranges.ndim != 2 or ranges.shape[1] != n_beams:
        raise RunLogError(f"{path}: ranges has shape {ranges.shape}, expected (T, {n_beams})")
    table = pa.table(
        {
            "t": arrow_array(run.t, np.float64),
            "ranges": pa.FixedSizeListArray.from_arrays(arrow_array(ranges, np.float32), n_beams),
            "v_left": arrow_array(run.v_left, np.float32),
            "v_right": arrow_array(run.v_right, np.float32),
            "label": arrow_array(run.label, np.int8),
            "reset": arrow_array(run.reset, np.bool_),
        }
    )
    pq.write_table(table, path, compression="zstd")


def read_dataset(root: str | Path, robot: RobotConfig | None = None) -> Dataset:
    """Read and validate a run-log dataset (checked against `robot` when given)."""
    root = Path(root)
    info = read_info(root)
    if robot is not None:
        check_robot_matches(info, robot, str(root / "dataset.json"))
    runs = [_read_run(path, run_id, info) for run_id, path in run_files(root, info).items()]
    return Dataset(root=root, info=info, runs=runs)


def read_runs(
    root: str | Path, run_ids: Sequence[str], robot: RobotConfig | None = None
) -> Iterator[RunLog]:
    """Runs `run_ids` of a dataset, read and validated as `read_dataset` does, one at a time as
    they are asked for: only one run is in memory at once unless the caller keeps them.

    The dataset's manifest (and `robot`, when given) is checked, and every id looked up, before
    the first run is read."""
    root = Path(root)
    info = read_info(root)
    if robot is not None:
        check_robot_matches(info, robot, str(root / "dataset.json"))
    files = run_files(root, info)
    unknown = [run_id for run_id in run_ids if run_id not in files]
    if unknown:
        raise RunLogError(f"{root / 'dataset.json'}: field 'runs' has no run(s) {unknown}")
    return (_read_run(files[run_id], run_id, info) for run_id in run_ids)


def run_files(root: Path, info: DatasetInfo) -> dict[str, Path]:
    """The Parquet file of each run of `dataset.json`, in its order; every file must be listed."""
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
    return {run_id: root / "runs" / f"{run_id}.parquet" for run_id in info.runs}


def _read_run(path: Path, run_id: str, info: DatasetInfo) -> RunLog:
    return read_run_table(path, run_id, info)[0]


def unreadable(path: Path, error: Exception, what: str = "Parquet file") -> str:
    """The message for a file that cannot be opened (`error`: what the reader raised): a loop of
    symlinks, a missing target or no permission as the system says it, else not a `what`."""
    try:
        path.stat()
    except OSError as stat_error:
        reason = "a loop of symlinks" if stat_error.errno == errno.ELOOP else stat_error.strerror
        return f"{path}: cannot be read ({reason})"
    return f"{path}: not a readable {what} ({error})"


def read_run_table(path: Path, run_id: str, info: DatasetInfo) -> tuple[RunLog, pa.Table]:
    """One run file, validated, and the Parquet table it came from (ranges in the file's units)."""
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as error:
        raise RunLogError(unreadable(path, error)) from None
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
    ranges *= np.float32(RANGE_SCALE[info.range_units])
    run = RunLog(
        run_id=run_id,
        t=_numeric(path, table, "t", np.float64),
        ranges=ranges,
        v_left=_numeric(path, table, "v_left", np.float32),
        v_right=_numeric(path, table, "v_right", np.float32),
        label=_labels(path, table),
        reset=_resets(path, table),
    )
    if (problem := find_problem(run, len(info.class_names), info.wheel_speeds)) is not None:
        raise RunLogError(f"{path}: row {problem.row}, field '{problem.field}': {problem.message}")
    run.label = run.label.astype(np.int8)
    return run, table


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
    if (row := first_row((values != 0) & (values != 1))) is not None:
        raise RunLogError(f"{path}: row {row}, field 'reset': {values[row]}, expected 0 or 1")
    return values.astype(bool)
