"""How fast the authors' CSV layout is imported, beside the authors' reader and our old importer.

    python benchmarks/import_authors.py [--authors-reader PATH/TO/their_dataset.py] [--repeats 3]
                                        [--no-old-importer]

Writes the simulated default benchmark (≈ 25 000 steps, 80 runs) in the authors' layout (LiDAR
lines at 40 Hz in mm, system lines at 5 Hz with the authors' label numbering; ≈ 0.9 GB of CSV) into
a temporary folder, then times whole processes, taking turns, and prints the median of each:
- `ours`: `python -m svae_lab.data.importers authors …` (every check, Parquet written);
- `old importer`: the single-file `csv.reader` importer this package replaced, taken from git
  history (`--old-rev`, default the last commit that had it), which writes the same dataset
  (`--no-old-importer` leaves it out: at ≈ 10× ours it takes most of the time);
- `authors' reader`: `TerraDataset(root, clip_thres, test_flag=1)` from the file `--authors-reader`
  points at (their published `TerraDataset`; never downloaded, so left out when not given). It
  builds their in-memory samples rather than writing a dataset, so it does less work than ours.
The outputs of ours and the old importer are compared array by array. The figures are whole
process wall times on a machine that may be shared: compare them as ratios measured in one run.
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pa_csv
from tqdm import tqdm

from svae_lab.core.robot import load_robot
from svae_lab.data.importers.authors import AUTHORS_TO_PAPER_LABEL
from svae_lab.data.runlog import Dataset, read_dataset
from svae_lab.simulate.benchmark import ensure_benchmark

REPO = Path(__file__).resolve().parents[1]
PAPER_TO_AUTHORS_LABEL = {paper: authors for authors, paper in AUTHORS_TO_PAPER_LABEL.items()}
N_AUTHORS_RANGES = 1081  # r_0 … r_1080
AUTHORS_RUN = """
import importlib.util, sys, time
spec = importlib.util.spec_from_file_location("authors_dataset", sys.argv[1])
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
start = time.perf_counter()
data = module.TerraDataset(sys.argv[2], float(sys.argv[3]), 1)
print(len(data), time.perf_counter() - start)
"""


def write_authors_layout(dataset: Dataset, root: Path, stride: int) -> tuple[str, str]:
    """Write `dataset` as the authors' CSV folders; returns the LiDAR and system folder names.

    The authors' reader takes the first entry of `os.listdir(root)` as the LiDAR folder and the
    second as the system folder, so the names are chosen for the order this file system lists.
    """
    for lidar_dir, system_dir in (("lidar", "system"), ("a_lidar", "b_system"), ("l", "s")):
        shutil.rmtree(root, ignore_errors=True)
        (root / lidar_dir).mkdir(parents=True)
        (root / system_dir).mkdir()
        if os.listdir(root) == [lidar_dir, system_dir]:
            break
    else:
        raise RuntimeError(f"{root}: no folder names that the authors' reader lists in order")
    options = pa_csv.WriteOptions(include_header=False)
    for run in tqdm(dataset.runs, desc="writing the authors' layout", unit="run"):
        n_lines = stride * run.n_steps
        millimetres = np.where(np.isinf(run.ranges), 0, np.round(run.ranges * 1000)).astype(
            np.int32
        )
        scans = np.repeat(millimetres, stride, axis=0)  # the lines between go unread; same scan
        lidar = {"t": np.repeat(run.t, stride) + np.tile(np.arange(stride) / 40.0, run.n_steps)}
        for k in range(N_AUTHORS_RANGES):
            lidar[f"r{k}"] = scans[:, min(k, scans.shape[1] - 1)]
        pa_csv.write_csv(pa.table(lidar), root / lidar_dir / f"{run.run_id}.csv", options)
        assert len(lidar["t"]) == n_lines
        system = {f"c{k}": np.zeros(run.n_steps, dtype=np.int8) for k in range(45)}
        system["c40"], system["c41"] = run.v_left, run.v_right
        system["label"] = np.vectorize(PAPER_TO_AUTHORS_LABEL.get)(run.label).astype(np.int8)
        pa_csv.write_csv(pa.table(system), root / system_dir / f"{run.run_id}.csv", options)
    return lidar_dir, system_dir


def old_importer(rev: str | None, folder: Path) -> Path:
    """The single-file importer from git history, written to `folder`."""
    path = "src/svae_lab/data/importers.py"
    if rev is None:
        removed = subprocess.run(
            ["git", "-C", str(REPO), "rev-list", "-1", "HEAD", "--", path],
            capture_output=True, text=True, check=True,
        ).stdout.strip()  # fmt: skip
        rev = f"{removed}^"
    source = subprocess.run(
        ["git", "-C", str(REPO), "show", f"{rev}:{path}"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    (folder / "old_importers.py").write_text(source)
    return folder / "old_importers.py"


def timed(command: list[str]) -> tuple[float, float, str]:
    """Wall and CPU (user + system, all threads) seconds of a whole process, and its stdout."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return seconds, cpu, done.stdout


def same_datasets(ours: Path, theirs: Path) -> None:
    a, b = read_dataset(ours), read_dataset(theirs)
    assert [run.run_id for run in a.runs] == [run.run_id for run in b.runs]
    for run_a, run_b in zip(a.runs, b.runs):
        for name in ("t", "ranges", "v_left", "v_right", "label", "reset"):
            np.testing.assert_array_equal(getattr(run_a, name), getattr(run_b, name), err_msg=name)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--authors-reader", type=Path, help="their file defining TerraDataset")
    parser.add_argument("--clip-thres", type=float, default=1800.0, help="passed to TerraDataset")
    parser.add_argument("--old-rev", help="git revision holding src/svae_lab/data/importers.py")
    parser.add_argument("--simulator", default="default", help="the benchmark to write (conf name)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--no-old-importer", action="store_true", help="time ours and the authors' reader only"
    )
    args = parser.parse_args()
    robot = load_robot("terrasentia")
    dataset = read_dataset(ensure_benchmark(robot, args.simulator), robot)
    stride = round(robot.lidar.rate_hz / robot.system_rate_hz)
    with tempfile.TemporaryDirectory(prefix="import-bench-") as work:
        work = Path(work)
        source = work / "authors"
        lidar_dir, system_dir = write_authors_layout(dataset, source, stride)
        size = sum(path.stat().st_size for path in source.rglob("*.csv"))
        print(
            f"{len(dataset.runs)} runs, {dataset.n_steps} steps, {stride * dataset.n_steps} LiDAR "
            f"lines, {size / 1e9:.2f} GB of CSV"
        )
        layout = ["--lidar-dir", lidar_dir, "--system-dir", system_dir]
        commands = {
            "ours": [sys.executable, "-m", "svae_lab.data.importers", "authors", str(source),
                     str(work / "ours"), "--overwrite", *layout],
            "old importer": [sys.executable, str(old_importer(args.old_rev, work)), "authors",
                             str(source), str(work / "old"), *layout],
        }  # fmt: skip
        if args.no_old_importer:
            del commands["old importer"]
        if args.authors_reader:
            commands["authors' reader"] = [sys.executable, "-c", AUTHORS_RUN,
                                           str(args.authors_reader), str(source),
                                           str(args.clip_thres)]  # fmt: skip
        else:
            print("authors' reader: not measured (no --authors-reader given)")
        seconds: dict[str, list[float]] = {name: [] for name in commands}
        cpu: dict[str, list[float]] = {name: [] for name in commands}
        in_process: list[float] = []
        for _ in tqdm(range(args.repeats), desc="timing, taking turns", unit="round"):
            for name, command in commands.items():
                if name == "old importer":
                    shutil.rmtree(work / "old", ignore_errors=True)
                elapsed, used, out = timed(command)
                seconds[name].append(elapsed)
                cpu[name].append(used)
                if name == "authors' reader":
                    n_samples, reading = out.split()
                    assert int(n_samples) == dataset.n_steps, (n_samples, dataset.n_steps)
                    in_process.append(float(reading))
        if "old importer" in commands:
            same_datasets(work / "ours", work / "old")
            print("ours and the old importer wrote identical datasets")
    wall = {name: statistics.median(values) for name, values in seconds.items()}
    used = {name: statistics.median(values) for name, values in cpu.items()}
    print(f"whole processes, median of {args.repeats}; ratio = its time / ours")
    for name in commands:
        print(
            f"{name:>16}: wall {wall[name]:6.2f} s ({wall[name] / wall['ours']:4.1f}×), "
            f"CPU {used[name]:6.2f} s ({used[name] / used['ours']:4.1f}×), "
            f"{dataset.n_steps / wall[name]:,.0f} steps/s"
        )
    if in_process:
        print(
            "authors' reader inside its process (without imports): "
            f"{statistics.median(in_process):.2f} s"
        )


if __name__ == "__main__":
    main()
