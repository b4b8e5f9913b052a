"""The authors' published CSV layout (Multimodal-SVAE) → a run-log dataset.

    python -m svae_lab.data.importers authors SRC DEST [--robot terrasentia] [--overwrite]

`SRC/<lidar_dir>/<run>.csv` and `SRC/<system_dir>/<run>.csv`, one file of each per run, paired
by name (`--pair-by-order` pairs files of different names by sorted order, and says which).
- LiDAR line: `timestamp, r_0, …, r_1080` in millimetres at 40 Hz; the first `n_beams` ranges are
  used (the authors use r_0 … r_1079). A range of 0 is the scanner's "no return" and becomes +inf.
- System line (5 Hz): wheel velocities left/right in columns 40 and 41 (0-based, m/s), the label in
  the last column. System line i pairs with LiDAR line 8·i (40 Hz / 5 Hz).
- Labels are renumbered from the authors' 0 normal, 1 untraversable, 2 traversable, 3 crash to the
  paper's 0 normal, 1 row collision, 2 untraversable, 3 traversable.
- A first line made only of column names is a header and skipped; any other line is data, and a
  cell that is not a number is an error naming file, line and column.
- More LiDAR lines than the system lines pair with (beyond the last system period) are refused:
  they mean the logs do not start or end together. `--drop-trailing-lidar` accepts dropping them.
The time of a step is the timestamp of its LiDAR line. A gap of more than `RESET_GAP_PERIODS`
system periods between steps marks an operator reset (the logs carry no explicit flag). Every run
is checked as the run-log reader checks it before anything is written, and errors name the CSV
file and line.

Only the LiDAR lines that pair with a system line are parsed (by pyarrow's CSV reader); the
seven of eight in between are found by their newline and skipped unread (the authors' reader
skips them too).
"""

from __future__ import annotations

import argparse
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.data.importers.csv_lines import parse_lines, parse_lines_split, read_lines
from svae_lab.data.importers.dataset_writer import DatasetWriter, Locate
from svae_lab.data.run_checks import first_row
from svae_lab.data.runlog import DatasetInfo, RunLog, RunLogError, RunProblem

NAME = "authors"
HELP = "the authors' published CSV layout (lidar/*.csv and system/*.csv, one file each per run)"

AUTHORS_TO_PAPER_LABEL = {0: 0, 1: 2, 2: 3, 3: 1}
SYSTEM_LEFT_COLUMN, SYSTEM_RIGHT_COLUMN = 40, 41
RESET_GAP_PERIODS = 3.0


class PairingWarning(UserWarning):
    """LiDAR and system files were paired by sorted order although their names differ."""


def _pair_files(
    source: Path, lidar_dir: str, system_dir: str, pair_by_order: bool
) -> list[tuple[Path, Path]]:
    lidar_files = sorted((source / lidar_dir).glob("*.csv"))
    system_files = sorted((source / system_dir).glob("*.csv"))
    if not lidar_files:
        raise RunLogError(f"{source / lidar_dir}: no LiDAR .csv files")
    if len(lidar_files) != len(system_files):
        raise RunLogError(
            f"{source}: {len(lidar_files)} LiDAR files in {lidar_dir}/ but "
            f"{len(system_files)} system files in {system_dir}/; each run needs one of each"
        )
    lidar_names = [path.name for path in lidar_files]
    system_names = [path.name for path in system_files]
    if lidar_names == system_names:
        return list(zip(lidar_files, system_files))
    unmatched = sorted(set(lidar_names) ^ set(system_names))
    if not pair_by_order:
        raise RunLogError(
            f"{source}: the LiDAR and system files do not pair up by name "
            f"(without a partner: {unmatched[:6]}{' …' if len(unmatched) > 6 else ''}); "
            "rename them, or pass --pair-by-order to pair them by sorted name"
        )
    pairs = [f"{lidar.name} ↔ {system.name}" for lidar, system in zip(lidar_files, system_files)]
    warnings.warn(
        f"{source}: pairing files by sorted order: {', '.join(pairs)}", PairingWarning, stacklevel=3
    )
    return list(zip(lidar_files, system_files))


def import_run(
    lidar_path: Path, system_path: Path, robot: RobotConfig, drop_trailing_lidar: bool = False
) -> tuple[RunLog, Locate]:
    """Read one run; returns it and the function that names the CSV line of a step's problem."""
    n_beams = robot.lidar.n_beams
    stride = round(robot.lidar.rate_hz / robot.system_rate_hz)
    system = read_lines(system_path)
    lidar = read_lines(lidar_path)
    n_steps = len(system)
    needed, paired = stride * (n_steps - 1) + 1, stride * n_steps
    if len(lidar) < needed:
        raise RunLogError(
            f"{lidar_path}: {len(lidar)} LiDAR lines, but {system_path.name} has "
            f"{n_steps} system lines, which need {needed} (line {stride}·i pairs with i)"
        )
    if len(lidar) > paired and not drop_trailing_lidar:
        raise RunLogError(
            f"{lidar_path}: {len(lidar)} LiDAR lines, but {system_path.name}'s {n_steps} system "
            f"lines pair with at most {paired}: the {len(lidar) - paired} lines from line "
            f"{lidar.line_number(paired)} on would be dropped, and the logs may not start "
            "together. Pass --drop-trailing-lidar if they only end apart"
        )
    system_last = system.text(0).count(",")
    system_table = parse_lines(
        system,
        range(n_steps),
        {SYSTEM_LEFT_COLUMN: "v_left", SYSTEM_RIGHT_COLUMN: "v_right", system_last: "label"},
    )
    lidar_fields = {0: "timestamp"} | {1 + k: f"range r_{k}" for k in range(n_beams)}
    lidar_t, lidar_ranges = parse_lines_split(
        lidar, range(0, stride * n_steps, stride), lidar_fields, head=1
    )

    raw_label = system_table[:, system_last]
    if (row := first_row(~np.isin(raw_label, list(AUTHORS_TO_PAPER_LABEL)))) is not None:
        raise RunLogError(
            f"{system_path}: line {system.line_number(row)}, last column (label): "
            f"{system.text(row).rsplit(',', 1)[-1]!r}, expected one of the authors' labels "
            f"{sorted(AUTHORS_TO_PAPER_LABEL)}"
        )
    remap = np.zeros(max(AUTHORS_TO_PAPER_LABEL) + 1, dtype=np.int8)
    for authors, paper in AUTHORS_TO_PAPER_LABEL.items():
        remap[authors] = paper
    millimetres = lidar_ranges[:, :n_beams]  # (T, H): int32, or float64 if any is not whole
    ranges = np.empty(millimetres.shape, np.float32)  # divided in float64, then rounded once
    np.divide(millimetres, 1000.0, out=ranges, casting="same_kind")
    ranges[millimetres == 0] = np.inf
    t = lidar_t[:, 0].copy()
    gaps = np.diff(t, prepend=t[0])
    run = RunLog(
        run_id=lidar_path.stem,
        t=t,
        ranges=ranges,
        v_left=system_table[:, SYSTEM_LEFT_COLUMN].astype(np.float32),
        v_right=system_table[:, SYSTEM_RIGHT_COLUMN].astype(np.float32),
        label=remap[raw_label.astype(np.int64)],
        reset=gaps > RESET_GAP_PERIODS / robot.system_rate_hz,
    )

    def locate(problem: RunProblem) -> str:
        if problem.field in ("t", "ranges"):
            return f"{lidar_path}: line {lidar.line_number(stride * problem.row)}"
        return f"{system_path}: line {system.line_number(problem.row)}"

    return run, locate


def import_authors_csv(
    source: str | Path,
    destination: str | Path,
    robot: RobotConfig | str = "terrasentia",
    lidar_dir: str = "lidar",
    system_dir: str = "system",
    overwrite: bool = False,
    pair_by_order: bool = False,
    drop_trailing_lidar: bool = False,
) -> Path:
    """Convert the authors' CSV layout under `source` into a run-log dataset at `destination`."""
    robot = load_robot(robot)
    source = Path(source)
    pairs = _pair_files(source, lidar_dir, system_dir, pair_by_order)
    info = DatasetInfo.for_robot(robot, source={"importer": "authors_csv", "path": source.name})
    with DatasetWriter(destination, info, overwrite) as writer:

        def convert(pair: tuple[Path, Path]) -> None:
            run, locate = import_run(*pair, robot, drop_trailing_lidar)
            writer.add(run, locate)

        with ThreadPoolExecutor(max_workers=os.cpu_count()) as pool:
            done = pool.map(convert, pairs)
            for _ in tqdm(
                done, total=len(pairs), desc="importing runs", unit="run", leave=False, disable=None
            ):
                pass
    return writer.destination


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", type=Path, help="folder holding the LiDAR and system folders")
    parser.add_argument("--lidar-dir", default="lidar")
    parser.add_argument("--system-dir", default="system")
    parser.add_argument(
        "--pair-by-order",
        action="store_true",
        help="pair LiDAR and system files by sorted name even where their names differ",
    )
    parser.add_argument(
        "--drop-trailing-lidar",
        action="store_true",
        help="accept LiDAR lines beyond the last system line's period, and drop them",
    )


def run(args: argparse.Namespace) -> Path:
    return import_authors_csv(
        args.source,
        args.destination,
        args.robot,
        args.lidar_dir,
        args.system_dir,
        overwrite=args.overwrite,
        pair_by_order=args.pair_by_order,
        drop_trailing_lidar=args.drop_trailing_lidar,
    )
