"""ROS bags → a run-log dataset, one run per bag (reading: `svae_lab.data.bags`).

    python -m svae_lab.data.importers rosbag BAG... DEST [--robot terrasentia] [--labels CSV]
                                                          [--overwrite]

Each BAG is a ROS 1 `.bag` file or a ROS 2 bag folder (sqlite3 or mcap); the run id is its name
(without `.bag`). Topics and fields come from the robot config's `ros.*` keys. Labels come from
`ros.label_topic` in the bags, or from `--labels CSV` instead: lines `run,start_s,end_s,class`
(a header line of these names first), times in seconds from the run's first step, both ends
inclusive, spans of one run not overlapping; steps in no span are unlabelled (-1), so list the
normal driving too. Every bag is read and checked before anything is written; a failure leaves
DEST as it was.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from svae_lab.core.robot import RobotConfig, load_robot, robot_config_file
from svae_lab.data.bags import BagError, read_bag
from svae_lab.data.importers.dataset_writer import DatasetWriter
from svae_lab.data.runlog import UNLABELLED, DatasetInfo, RunLog

NAME = "rosbag"
HELP = "ROS 1 .bag files or ROS 2 bag folders (sqlite3, mcap), one run each (robot's ros.* keys)"
LABEL_COLUMNS = ("run", "start_s", "end_s", "class")

Span = tuple[float, float, int, int]  # start, end, class index, CSV line


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bags", nargs="+", type=Path, metavar="BAG", help="bags, one run each")
    parser.add_argument(
        "--labels", type=Path, help="CSV of labelled time spans (run,start_s,end_s,class)"
    )


def run(args: argparse.Namespace) -> Path:
    return import_bags(args.bags, args.destination, args.robot, args.labels, args.overwrite)


def import_bags(
    bags: list[Path],
    destination: str | Path,
    robot: RobotConfig | str = "terrasentia",
    labels: Path | None = None,
    overwrite: bool = False,
) -> Path:
    """Read `bags` (one run each) into a run-log dataset at `destination`."""
    robot_file = robot_config_file(robot)
    robot = load_robot(robot)
    bags = [Path(bag) for bag in bags]
    names = [bag.name.removesuffix(".bag") for bag in bags]
    if len(set(names)) != len(names):
        twice = sorted({name for name in names if names.count(name) > 1})
        raise BagError(f"bags named {twice} more than once; a bag's name is its run id")
    spans = read_label_spans(labels, robot, set(names)) if labels is not None else None
    source: dict = {"importer": NAME, "bags": {}}
    if labels is not None:
        source["labels"] = labels.name
    info = DatasetInfo.for_robot(robot, source=source)
    topic = robot.ros.scan_topic
    with DatasetWriter(destination, info, overwrite=overwrite) as writer:
        for bag in bags:
            read = read_bag(bag, robot, progress=True, robot_file=robot_file)
            if spans is not None:
                read.run.label = label_steps(read.run, spans.get(read.run.run_id, []))
            source["bags"][read.run.run_id] = {"file": bag.name, "start_stamp_ns": read.start_ns}
            if robot.ros.scan_fragments == "assemble":
                source["bags"][read.run.run_id]["dropped_revolutions"] = read.dropped_revolutions

            def locate(problem, bag=bag, index=read.scan_index) -> str:
                return f"{bag}: topic {topic}, message {index[problem.row]} (step {problem.row})"

            writer.add(read.run, locate)
    return Path(destination)


def read_label_spans(path: Path, robot: RobotConfig, runs: set[str]) -> dict[str, list[Span]]:
    """The labelled spans of a labels CSV, per run, checked (class names, order, overlaps)."""
    try:
        with path.open(newline="") as handle:
            rows = list(csv.reader(handle))
    except OSError as error:
        raise BagError(f"{path}: cannot read it ({error})") from None
    if not rows or tuple(cell.strip() for cell in rows[0]) != LABEL_COLUMNS:
        raise BagError(f"{path}: line 1: expected the header {','.join(LABEL_COLUMNS)}")
    spans: dict[str, list[Span]] = {}
    for line, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(LABEL_COLUMNS):
            raise BagError(
                f"{path}: line {line}: {len(row)} columns, expected {len(LABEL_COLUMNS)}"
            )
        run_id, start, end, name = (cell.strip() for cell in row)
        if run_id not in runs:
            raise BagError(
                f"{path}: line {line}, column run: {run_id!r} is none of the bags {sorted(runs)}"
            )
        times = []
        for column, text in (("start_s", start), ("end_s", end)):
            try:
                times.append(float(text))
            except ValueError:
                raise BagError(
                    f"{path}: line {line}, column {column}: {text!r} is not a number"
                ) from None
            if not np.isfinite(times[-1]):
                raise BagError(f"{path}: line {line}, column {column}: {text!r} is not finite")
        if times[1] < times[0]:
            raise BagError(f"{path}: line {line}: end_s {end} is before start_s {start}")
        if name not in robot.class_names:
            raise BagError(
                f"{path}: line {line}, column class: {name!r} is not a class of robot "
                f"'{robot.name}' ({list(robot.class_names)})"
            )
        spans.setdefault(run_id, []).append((times[0], times[1], robot.class_index(name), line))
    for run_spans in spans.values():
        run_spans.sort()
        for earlier, later in zip(run_spans, run_spans[1:]):
            if later[0] <= earlier[1]:
                raise BagError(
                    f"{path}: line {later[3]} overlaps line {earlier[3]} "
                    f"([{later[0]}, {later[1]}] s and [{earlier[0]}, {earlier[1]}] s)"
                )
    return spans


def label_steps(run: RunLog, spans: list[Span]) -> np.ndarray:
    """(T,) int8 labels: each span's class on the steps inside it, -1 elsewhere."""
    label = np.full(run.n_steps, UNLABELLED, dtype=np.int8)
    for start, end, class_index, _ in spans:
        label[(run.t >= start) & (run.t <= end)] = class_index
    return label
