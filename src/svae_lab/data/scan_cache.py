"""A memory-mapped copy of a run-log dataset, for datasets larger than memory (`data.storage`).

    path = ensure_scan_cache(root, robot)   # written once beside the run logs, then reused
    scans = ScanStore(path)
    ranges = scans.ranges(rows)             # (n, H) float32 metres of any steps, by index

The cache is one uncompressed Arrow IPC file, `<root>/cache/scans-<key>.arrow`, one record
batch per run in `dataset.json` order, the ranges in the run logs' own units and dtype. The key
hashes `dataset.json` and each run file's name, size and modification time, so a changed dataset
gets a new cache; it is written to a temporary file and renamed into place
(`svae_lab.core.outputs.replace_files`), so parallel jobs never read a half-written one. Every run
is validated as `read_dataset` validates it before it is written, so reading the cache checks
nothing again; a cache file that cannot be read is a `RunLogError` naming it.

`ScanStore` reads the file through `pyarrow.memory_map` and copies only the rows asked for. The
pages a process has touched in a mapping count as its resident memory until the mapping goes,
and Linux maps `FAULT_AROUND_BYTES` around each page it faults in (a random 4 kB row costs
64 kB), so once `MAP_BUDGET_BYTES` may be mapped the store drops its mapping and maps the file
again: the operating system's page cache keeps the data, and the process's memory stays bounded.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from svae_lab.core.outputs import replace_files
from svae_lab.core.robot import RobotConfig
from svae_lab.data.dataset_json import check_robot_matches, read_info
from svae_lab.data.runlog import numeric_array, read_run_table, run_files, unreadable
from svae_lab.data.schema import RANGE_SCALE, DatasetInfo, RunLog, RunLogError

CACHE_VERSION = 1  # bump when the cache's layout changes
CACHE_DIR = "cache"
MAP_BUDGET_BYTES = 256 * 2**20
FAULT_AROUND_BYTES = 64 * 2**10  # Linux maps this much of a file around each page it faults in
STEP_COLUMNS = ("t", "v_left", "v_right", "label", "reset")


@dataclass
class RunSteps:
    """One run's per-step columns (a `RunLog` without its ranges), as `split_runs` needs them."""

    run_id: str
    t: np.ndarray  # (T,) float64
    v_left: np.ndarray  # (T,) float32
    v_right: np.ndarray  # (T,) float32
    label: np.ndarray  # (T,) int8
    reset: np.ndarray  # (T,) bool

    @property
    def n_steps(self) -> int:
        return len(self.t)


def scan_cache_key(root: Path) -> str:
    """A short hash of `dataset.json` and each run file's name, size and modification time."""
    digest = hashlib.sha256(f"scan cache {CACHE_VERSION}\n".encode())
    digest.update((root / "dataset.json").read_bytes())
    for path in sorted((root / "runs").glob("*.parquet")):
        try:
            stat = path.stat()
        except OSError as error:
            raise RunLogError(unreadable(path, error)) from None
        digest.update(f"{path.name} {stat.st_size} {stat.st_mtime_ns}\n".encode())
    return digest.hexdigest()[:16]


def ensure_scan_cache(root: str | Path, robot: RobotConfig) -> Path:
    """The cache file of the dataset at `root`, written (validating every run) if missing.

    Every run file is opened before the cache folder is made, and a folder made here is removed
    again if the cache cannot be written, so a dataset that cannot be cached is left as it was.
    """
    root = Path(root)
    info = read_info(root)
    check_robot_matches(info, robot, str(root / "dataset.json"))
    files = run_files(root, info)
    final = root / CACHE_DIR / f"scans-{scan_cache_key(root)}.arrow"
    if final.is_file():
        return final
    stored = _stored_type(files)
    made = not final.parent.exists()
    try:
        replace_files(
            [(final, lambda path: _write_cache(path, files, info, stored))],
            "the scan cache",
            note="; use data.storage=memory, or a copy of the dataset where there is room",
        )
    except BaseException:
        if made:
            with contextlib.suppress(OSError):  # made here and still empty: not left behind
                final.parent.rmdir()
        raise
    for stale in final.parent.glob("scans-*.arrow"):
        if stale != final:
            stale.unlink(missing_ok=True)
    return final


def _stored_type(files: dict[str, Path]) -> pa.DataType:
    """The runs' own range dtype where they all share one, else float32 (what the reader casts
    to); reads each file's schema, naming the file that cannot be read."""
    types = set()
    for path in files.values():
        try:
            schema = pq.read_schema(path)
        except (OSError, pa.ArrowException) as error:
            raise RunLogError(unreadable(path, error)) from None
        kind = schema.field("ranges").type if "ranges" in schema.names else None
        if isinstance(kind, pa.ListType | pa.FixedSizeListType | pa.LargeListType):
            types.add(kind.value_type)  # anything else: `read_run_table` says what is wrong
    stored = types.pop() if len(types) == 1 else pa.float32()
    if not (pa.types.is_floating(stored) or pa.types.is_integer(stored)):
        stored = pa.float32()
    return stored


def _write_cache(
    path: Path, files: dict[str, Path], info: DatasetInfo, stored: pa.DataType
) -> None:
    schema = pa.schema(
        [
            ("ranges", pa.list_(stored, info.n_beams)),
            ("t", pa.float64()),
            ("v_left", pa.float32()),
            ("v_right", pa.float32()),
            ("label", pa.int8()),
            ("reset", pa.bool_()),
        ],
        metadata={"range_units": info.range_units, "run_ids": "\n".join(files)},
    )
    with pa.OSFile(str(path), "wb") as sink, pa.ipc.new_file(sink, schema) as writer:
        for run_id, file in files.items():
            run, table = read_run_table(file, run_id, info)  # validated as read_dataset does
            values = table.column("ranges").combine_chunks().flatten()
            if values.type != stored:
                values = pa.array(numeric_array(values).astype(np.float32))
            ranges = pa.FixedSizeListArray.from_arrays(values, info.n_beams)
            columns = [ranges, *(pa.array(getattr(run, name)) for name in STEP_COLUMNS)]
            writer.write_batch(pa.record_batch(columns, schema=schema))


class ScanStore:
    """A scan cache, memory-mapped: the per-step columns in memory, ranges read by row.

    Rows are steps numbered through the whole dataset, run after run in `dataset.json` order.
    """

    def __init__(self, path: str | Path, map_budget_bytes: int = MAP_BUDGET_BYTES):
        self.path = Path(path)
        self.map_budget_bytes = map_budget_bytes
        self._source: pa.MemoryMappedFile | None = None
        self._reader: pa.ipc.RecordBatchFileReader | None = None
        self._views: dict[int, np.ndarray] = {}
        self._touched = 0
        self.n_maps = 0  # how often the file was mapped
        try:
            self._read_steps()
        except (OSError, pa.ArrowException, KeyError, TypeError, ValueError) as error:
            self._close()
            raise RunLogError(
                f"{unreadable(self.path, error, 'scan cache')}; delete it and it is written "
                "again from the run logs"
            ) from None
        self.starts = np.cumsum([0] + [run.n_steps for run in self.runs])  # (R + 1,)
        self._close()

    def _read_steps(self) -> None:
        reader = self._open()
        metadata = reader.schema.metadata
        self.range_scale = np.float32(RANGE_SCALE[metadata[b"range_units"].decode()])
        ranges_type = reader.schema.field("ranges").type
        self.n_beams = ranges_type.list_size
        self.row_bytes = self.n_beams * ranges_type.value_type.bit_width // 8
        self.runs = []
        for index, run_id in enumerate(metadata[b"run_ids"].decode().split("\n")):
            batch = reader.get_batch(index)
            columns = {name: numeric_array(batch.column(name)).copy() for name in STEP_COLUMNS}
            self.runs.append(RunSteps(run_id, **columns))

    @property
    def n_steps(self) -> int:
        return int(self.starts[-1])

    def _open(self) -> pa.ipc.RecordBatchFileReader:
        if self._reader is None:
            self._source = pa.memory_map(str(self.path))
            self._reader = pa.ipc.open_file(self._source)
            self.n_maps += 1
        return self._reader

    def _close(self) -> None:
        """Drop the mapping: its touched pages stop counting as this process's memory."""
        self._views.clear()
        self._reader = None
        if self._source is not None:
            self._source.close()
        self._source = None
        self._touched = 0

    def _view(self, run: int) -> np.ndarray:
        """(T, H) ranges of run number `run` in the file's units, a view of the mapping."""
        if run not in self._views:
            column = self._open().get_batch(run).column("ranges")
            values = numeric_array(column.flatten())
            self._views[run] = values.reshape(-1, self.n_beams)
        return self._views[run]

    def ranges(self, rows: np.ndarray) -> np.ndarray:
        """(n,) step indices → (n, H) float32 ranges in metres (+inf: no return), copied."""
        rows = np.asarray(rows, dtype=np.int64)
        if self._touched > self.map_budget_bytes:
            self._close()
        out = np.empty((len(rows), self.n_beams), np.float32)
        runs = np.searchsorted(self.starts, rows, side="right") - 1
        order = np.argsort(runs, kind="stable")
        bounds = np.flatnonzero(np.diff(runs[order])) + 1
        for group in np.split(order, bounds) if len(rows) else []:
            run = int(runs[group[0]])
            out[group] = self._view(run)[rows[group] - self.starts[run]]
        # The windows the rows' pages are mapped in (by position in the dataset: close enough).
        first_bytes = rows * self.row_bytes
        windows = np.r_[first_bytes, first_bytes + self.row_bytes - 1] // FAULT_AROUND_BYTES
        self._touched += len(np.unique(windows)) * FAULT_AROUND_BYTES
        out *= self.range_scale  # as `read_dataset` scales: float32 values × float32 factor
        return out

    def run_logs(self, run_ids: Sequence[str]) -> Iterator[RunLog]:
        """Runs `run_ids` whole, one at a time as they are asked for (`run_log`)."""
        index = {steps.run_id: i for i, steps in enumerate(self.runs)}
        return (self.run_log(index[run_id]) for run_id in run_ids)

    def run_log(self, run: int) -> RunLog:
        """Run number `run` whole, with its ranges in metres (a copy)."""
        steps = self.runs[run]
        ranges = self.ranges(np.arange(self.starts[run], self.starts[run + 1]))
        return RunLog(
            steps.run_id, steps.t, ranges, steps.v_left, steps.v_right, steps.label, steps.reset
        )
