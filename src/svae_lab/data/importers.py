"""Importers: other log layouts → run logs (DESIGN.md §3).

    python -m svae_lab.data.importers authors SRC DEST [--robot terrasentia]

The authors' published layout (Multimodal-SVAE): `SRC/<lidar_dir>/*.csv` and
`SRC/<system_dir>/*.csv`, one file per run, paired by sorted file name.
- LiDAR line: `timestamp, r_0, …, r_1080` in millimetres at 40 Hz; the first `n_beams` ranges are
  used (the authors use r_0 … r_1079). A range of 0 is the scanner's "no return" and becomes +inf.
- System line (5 Hz): wheel velocities left/right in columns 40 and 41 (0-based, m/s), the label in
  the last column. System line i pairs with LiDAR line 8·i (40 Hz / 5 Hz).
- Labels are renumbered from the authors' 0 normal, 1 untraversable, 2 traversable, 3 crash to the
  paper's 0 normal, 1 row collision, 2 untraversable, 3 traversable.
The time of a step is the timestamp of its LiDAR line. A gap of more than `RESET_GAP_PERIODS`
system periods between steps marks an operator reset (the logs carry no explicit flag).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from svae_lab.data.runlog import DatasetInfo, RunLog, RunLogError, write_dataset
from svae_lab.robot import RobotConfig, load_robot

AUTHORS_TO_PAPER_LABEL = {0: 0, 1: 2, 2: 3, 3: 1}
SYSTEM_LEFT_COLUMN, SYSTEM_RIGHT_COLUMN = 40, 41
RESET_GAP_PERIODS = 3.0


def _read_csv(path: Path) -> list[list[str]]:
    with path.open(newline="") as handle:
        rows = [row for row in csv.reader(handle) if row and any(cell.strip() for cell in row)]
    if rows and not _is_number(rows[0][0]):
        rows = rows[1:]  # a header line
    if not rows:
        raise RunLogError(f"{path}: no data lines")
    return rows


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _to_float(path: Path, line: int, column: int, text: str, field: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise RunLogError(
            f"{path}: line {line + 1}, column {column} ({field}): {text!r} is not a number"
        ) from None
    if np.isnan(value):
        raise RunLogError(f"{path}: line {line + 1}, column {column} ({field}): NaN")
    return value


def _import_run(lidar_path: Path, system_path: Path, robot: RobotConfig) -> RunLog:
    n_beams = robot.lidar.n_beams
    lidar_rows = _read_csv(lidar_path)
    system_rows = _read_csv(system_path)
    stride = round(robot.lidar.rate_hz / robot.system_rate_hz)
    needed = stride * (len(system_rows) - 1) + 1
    if len(lidar_rows) < needed:
        raise RunLogError(
            f"{lidar_path}: {len(lidar_rows)} LiDAR lines, but {system_path.name} has "
            f"{len(system_rows)} system lines, which need {needed} (line 8·i pairs with i)"
        )
    n_steps = len(system_rows)
    t = np.empty(n_steps)
    ranges = np.empty((n_steps, n_beams), dtype=np.float32)
    v_left = np.empty(n_steps, dtype=np.float32)
    v_right = np.empty(n_steps, dtype=np.float32)
    label = np.empty(n_steps, dtype=np.int8)
    for i, system_row in enumerate(system_rows):
        line = stride * i
        lidar_row = lidar_rows[line]
        if len(lidar_row) < 1 + n_beams:
            raise RunLogError(
                f"{lidar_path}: line {line + 1}: {len(lidar_row) - 1} ranges, "
                f"the robot has {n_beams} beams"
            )
        t[i] = _to_float(lidar_path, line, 0, lidar_row[0], "timestamp")
        try:
            millimetres = np.asarray(lidar_row[1 : 1 + n_beams], dtype=np.float64)
        except ValueError:
            bad = next(k for k, c in enumerate(lidar_row[1 : 1 + n_beams]) if not _is_number(c))
            raise RunLogError(
                f"{lidar_path}: line {line + 1}, column {bad + 1} (range r_{bad}): "
                f"{lidar_row[bad + 1]!r} is not a number"
            ) from None
        if np.isnan(millimetres).any():
            bad = int(np.flatnonzero(np.isnan(millimetres))[0])
            raise RunLogError(f"{lidar_path}: line {line + 1}, column {bad + 1} (r_{bad}): NaN")
        ranges[i] = np.where(millimetres == 0, np.inf, millimetres / 1000.0)
        if len(system_row) <= SYSTEM_RIGHT_COLUMN + 1:
            raise RunLogError(
                f"{system_path}: line {i + 1}: {len(system_row)} columns, expected wheel "
                f"velocities in columns {SYSTEM_LEFT_COLUMN}, {SYSTEM_RIGHT_COLUMN}, label last"
            )
        v_left[i] = _to_float(
            system_path, i, SYSTEM_LEFT_COLUMN, system_row[SYSTEM_LEFT_COLUMN], "v_left"
        )
        v_right[i] = _to_float(
            system_path, i, SYSTEM_RIGHT_COLUMN, system_row[SYSTEM_RIGHT_COLUMN], "v_right"
        )
        raw = _to_float(system_path, i, len(system_row) - 1, system_row[-1], "label")
        if raw not in AUTHORS_TO_PAPER_LABEL:
            raise RunLogError(
                f"{system_path}: line {i + 1}, last column (label): {system_row[-1]!r}, "
                f"expected one of the authors' labels {sorted(AUTHORS_TO_PAPER_LABEL)}"
            )
        label[i] = AUTHORS_TO_PAPER_LABEL[int(raw)]
    gaps = np.diff(t, prepend=t[0])
    reset = gaps > RESET_GAP_PERIODS / robot.system_rate_hz
    return RunLog(lidar_path.stem, t, ranges, v_left, v_right, label, reset)


def import_authors_csv(
    source: str | Path,
    destination: str | Path,
    robot: RobotConfig | str = "terrasentia",
    lidar_dir: str = "lidar",
    system_dir: str = "system",
) -> Path:
    """Convert the authors' CSV layout under `source` into a run-log dataset at `destination`."""
    robot = load_robot(robot)
    source = Path(source)
    lidar_files = sorted((source / lidar_dir).glob("*.csv"))
    system_files = sorted((source / system_dir).glob("*.csv"))
    if not lidar_files:
        raise RunLogError(f"{source / lidar_dir}: no LiDAR .csv files")
    if len(lidar_files) != len(system_files):
        raise RunLogError(
            f"{source}: {len(lidar_files)} LiDAR files in {lidar_dir}/ but "
            f"{len(system_files)} system files in {system_dir}/; they pair up by sorted name"
        )
    runs = [_import_run(lidar, system, robot) for lidar, system in zip(lidar_files, system_files)]
    info = DatasetInfo.for_robot(robot, source={"importer": "authors_csv", "path": source.name})
    return write_dataset(destination, info, runs)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m svae_lab.data.importers")
    sub = parser.add_subparsers(dest="layout", required=True)
    authors = sub.add_parser("authors", help="the authors' published CSV layout")
    authors.add_argument("source", type=Path)
    authors.add_argument("destination", type=Path)
    authors.add_argument("--robot", default="terrasentia")
    authors.add_argument("--lidar-dir", default="lidar")
    authors.add_argument("--system-dir", default="system")
    args = parser.parse_args(argv)
    path = import_authors_csv(
        args.source, args.destination, args.robot, args.lidar_dir, args.system_dir
    )
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
