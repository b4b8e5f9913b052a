"""Write a simulated dataset (and optionally its preview figure).

    python -m svae_lab.simulate [robot=terrasentia] [simulator=default] [--out DIR] [--preview]
                                [--force] [--overwrite] [--bag OUT.bag [--run RUN_ID]]

- `robot=` and `simulator=` name configs under `conf/robot/` and `conf/simulate/` (or YAML paths).
- Without `--out` the dataset goes to the benchmark cache (`$SVAE_LAB_CACHE`, default
  `.cache/datasets` in the checkout) and is reused if it is already there; `--force` regenerates.
- With `--out DIR` it is written to DIR as the importers write (`DatasetWriter`): DIR must be
  new or empty, `--overwrite` replaces a run-log dataset there and nothing else; the dataset
  appears whole or not at all, and what a killed earlier run left behind is removed.
- `--preview` also writes `preview.png` (example scans per class, one run's wheel speeds) into
  the dataset directory.
- `--bag OUT.bag` also writes one run (`--run`, default the first) as a ROS 1 bag with the robot's
  `ros.*` topics (`svae_lab.data.bag_writer`), for the bag importer and the ROS node; it is
  written beside OUT.bag and renamed into place, and may not be a folder or lie in the dataset.

A DIR or OUT.bag that may not be written, a bad config or dataset ends the command with one line
(exit status 2), a failed write (a full disk) with one naming the path (exit status 1).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from svae_lab.core.config import ConfigError
from svae_lab.core.outputs import OutputError, WriteError, check_file_output, replace_files
from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.runlog import RunLogError, read_dataset, read_info, read_runs
from svae_lab.simulate.benchmark import benchmark_dir, ensure_benchmark, write_benchmark
from svae_lab.simulate.preview import write_preview
from svae_lab.simulate.simulator_config import load_simulator


def parse(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m svae_lab.simulate", description=__doc__.splitlines()[0]
    )
    parser.add_argument("overrides", nargs="*", help="robot=NAME and/or simulator=NAME")
    parser.add_argument("--out", type=Path, help="write the dataset here instead of the cache")
    parser.add_argument("--preview", action="store_true", help="also write preview.png")
    parser.add_argument("--force", action="store_true", help="regenerate a cached dataset")
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace the run-log dataset already at --out (nothing else is ever replaced)",
    )
    parser.add_argument("--bag", type=Path, help="also write one run as a ROS 1 bag here")
    parser.add_argument("--run", help="the run --bag writes (default: the first)")
    args = parser.parse_args(argv)
    if args.run is not None and args.bag is None:
        parser.error("--run names the run that --bag writes; give --bag too")
    if args.overwrite and args.out is None:
        parser.error("--overwrite replaces the dataset at --out; give --out too")
    args.robot, args.simulator = "terrasentia", "default"
    for item in args.overrides:
        key, sep, value = item.partition("=")
        if not sep or key not in ("robot", "simulator") or not value:
            parser.error(f"unknown argument {item!r}; expected robot=NAME or simulator=NAME")
        setattr(args, key, value)
    return args


def main(argv: list[str] | None = None) -> Path:
    """The command; the dataset's folder, or SystemExit (status 2 or 1) after one line."""
    args = parse(sys.argv[1:] if argv is None else argv)
    try:
        return simulate(args)
    except (ConfigError, RunLogError, OutputError, WriteError) as error:
        print(f"svae_lab.simulate: {error}", file=sys.stderr)
        sys.exit(1 if isinstance(error, WriteError) else 2)


def simulate(args: argparse.Namespace) -> Path:
    robot, sim = load_robot(args.robot), load_simulator(args.simulator)
    root = args.out if args.out is not None else benchmark_dir(robot, sim)
    if args.bag is not None:
        check_file_output(args.bag, inputs=[root])  # before anything is simulated
    start = time.perf_counter()
    if args.out is None:
        root = ensure_benchmark(robot, sim, force=args.force, progress=True)
    else:
        write_benchmark(robot, sim, root, args.overwrite, progress=True)
    info = read_info(root)
    # --preview draws examples from every run, so it reads the whole dataset once; else the
    # runs are read (and validated) one at a time.
    dataset = read_dataset(root, robot) if args.preview else None
    counts = np.zeros(len(info.class_names), np.int64)
    for run in dataset.runs if dataset else read_runs(root, list(info.runs), robot):
        counts += np.bincount(run.label[run.label >= 0], minlength=len(counts))
    per_class = ", ".join(f"{name} {n}" for name, n in zip(info.class_names, counts.tolist()))
    print(f"{root}: {len(info.runs)} runs, {sum(info.runs.values())} steps ({per_class})")
    if dataset is not None:
        preview = root / "preview.png"
        replace_files([(preview, lambda path: write_preview(dataset, robot, path))], "the preview")
        print(f"preview: {preview}")
    if args.bag is not None:
        run_id = args.run or next(iter(info.runs))
        if run_id not in info.runs:
            raise RunLogError(f"--run {run_id}: no such run in {root} (runs: {sorted(info.runs)})")
        (run,) = read_runs(root, [run_id], robot)
        replace_files([(args.bag, lambda path: write_bag(run, robot, path))], "the bag")
        print(f"bag of {run_id}: {args.bag}")
    print(f"done in {time.perf_counter() - start:.1f} s")
    return root


if __name__ == "__main__":
    main()
