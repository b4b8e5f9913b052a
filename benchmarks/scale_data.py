"""Season-scale logs: the default benchmark beside one `--scale` times its size.

    python benchmarks/scale_data.py [--scale 40] [--threads 2] [--fresh-cache]

The scaled dataset is the default simulator config with `--scale` × its runs (the first 80 runs
are the default benchmark's), simulated once into the benchmark cache (`.cache/datasets/`) and
reused. For each dataset it prints the steps and bytes on disk, the simulation time (when this
invocation simulated it), and the read time of the whole dataset: writing the Arrow scan cache
(when missing, or always with `--fresh-cache`), then one pass over every scan, memory-mapped,
through the features; for the default also `read_dataset` into float32 arrays. Then one epoch of
svae training (`svae_lab.train`'s objects, no MLflow) in a subprocess per case, with the test
pass after it: default storage (`auto`: memory for the default, mmap for the scaled one) and the
default with `data.storage=mmap`, side by side: setup time, time of the epoch's training batches,
samples/s, validation and test time, and the subprocess's peak resident memory (VmHWM).
On a loaded machine use `--threads 1`: two OpenMP threads that must wait for each other's core
make every step many times slower.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def cpu_name() -> str:
    for line in subprocess.run(["lscpu"], capture_output=True, text=True).stdout.splitlines():
        if line.startswith("Model name:"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def peak_rss_mib() -> float:
    """This process's peak resident memory (VmHWM), MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def datasets(scale: int) -> list[tuple[str, Path, float | None]]:
    """(label, root, simulation seconds or None when cached) of the default and scaled data."""
    from svae_lab.core.robot import load_robot
    from svae_lab.simulate.benchmark import benchmark_dir, ensure_benchmark
    from svae_lab.simulate.simulator_config import load_simulator

    robot, default = load_robot("terrasentia"), load_simulator("default")
    scaled = dataclasses.replace(default, name=f"default_x{scale}", n_runs=default.n_runs * scale)
    found = []
    for label, sim in (("default", default), (f"{scale}x", scaled)):
        root = benchmark_dir(robot, sim)
        cached = (root / "dataset.json").is_file()
        start = time.perf_counter()
        root = ensure_benchmark(robot, sim, progress=True)
        found.append((label, root, None if cached else time.perf_counter() - start))
    return found


def read_times(root: Path, fresh_cache: bool, in_memory: bool) -> dict[str, float]:
    """Seconds to write the scan cache (if it is written), to pass over every scan through it,
    and (`in_memory`) to `read_dataset` the run logs into float32 arrays."""
    import numpy as np

    from svae_lab.core.robot import load_robot
    from svae_lab.data.features import scan_features
    from svae_lab.data.runlog import read_dataset
    from svae_lab.data.scan_cache import CACHE_DIR, ScanStore, ensure_scan_cache

    robot, times = load_robot("terrasentia"), {}
    if fresh_cache:
        shutil.rmtree(root / CACHE_DIR, ignore_errors=True)
    existed = (root / CACHE_DIR).is_dir() and any((root / CACHE_DIR).glob("scans-*.arrow"))
    start = time.perf_counter()
    path = ensure_scan_cache(root, robot)
    if not existed:
        times["cache_write_s"] = time.perf_counter() - start
    times["cache_bytes"] = path.stat().st_size
    start = time.perf_counter()
    scans = ScanStore(path)
    total = 0.0
    for first in range(0, scans.n_steps, 4096):
        rows = np.arange(first, min(first + 4096, scans.n_steps))
        total += float(scan_features(scans.ranges(rows), robot).sum())
    times["mmap_pass_s"] = time.perf_counter() - start
    if in_memory:
        start = time.perf_counter()
        read_dataset(root, robot)
        times["read_dataset_s"] = time.perf_counter() - start
    return times


def train_one_epoch(root: str, threads: int, overrides: list[str]) -> dict:
    """One svae epoch and the test pass as `svae_lab.train` builds them (subprocess side)."""
    import lightning as L
    import torch
    from hydra.utils import instantiate
    from lightning.pytorch.callbacks import Callback

    from svae_lab.core.robot import load_robot
    from svae_lab.train import compose_config
    from svae_lab.training.allocator import reuse_freed_memory
    from svae_lab.training.builders import build_datamodule, build_model, build_task, trainer_args

    cfg = compose_config(
        ["model=svae", f"data.path={root}", "trainer.max_epochs=1", "seed=0", *overrides]
        + ["trainer.enable_progress_bar=false"]
    )
    torch.set_num_threads(threads)
    robot = load_robot(cfg.robot)
    L.seed_everything(cfg.seed, verbose=False)
    start = time.perf_counter()
    datamodule = build_datamodule(cfg, robot)
    datamodule.setup()
    result = {"setup_s": time.perf_counter() - start, "storage": datamodule.storage_used}
    result["rss_after_setup_mib"] = peak_rss_mib()
    if cfg.reuse_freed_memory:
        reuse_freed_memory()
    model = build_model(cfg, build_task(robot, datamodule))
    marks: dict[str, float] = {}

    class Marks(Callback):
        def on_train_epoch_start(self, *args):
            marks["train_start"] = time.perf_counter()

        def on_validation_start(self, *args):
            marks.setdefault("train_end", time.perf_counter())

        def on_validation_end(self, *args):
            marks["val_end"] = time.perf_counter()

    with tempfile.TemporaryDirectory(prefix="svae_lab-scale-") as tmp:
        args = trainer_args(cfg, model, root_dir=tmp)
        trainer = instantiate(cfg.trainer, callbacks=[Marks()], logger=False, **args)
        trainer.fit(model, datamodule=datamodule)
        start = time.perf_counter()
        (tested,) = trainer.test(model, datamodule=datamodule, verbose=False)
    result["epoch_s"] = marks["train_end"] - marks["train_start"]
    result["val_s"] = marks["val_end"] - marks["train_end"]
    result["test_s"] = time.perf_counter() - start
    result["n_train"] = datamodule.n_train
    result["samples_per_s"] = datamodule.n_train / result["epoch_s"]
    result["test_kappa"] = float(tested["test/kappa"])
    result["peak_rss_mib"] = peak_rss_mib()
    return result


def in_subprocess(root: Path, threads: int, overrides: list[str]) -> dict:
    command = [sys.executable, __file__, "--train", str(root), "--threads", str(threads)]
    done = subprocess.run([*command, *overrides], capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"training on {root} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def disk_bytes(root: Path) -> int:
    return sum(path.stat().st_size for path in (root / "runs").glob("*.parquet"))


def table(columns: dict[str, dict], rows: list[tuple[str, str, str]]) -> None:
    """Print `rows` (label, key, format) for each column."""
    print(f"{'':<40}" + "".join(f"{name:>22}" for name in columns))
    for label, key, form in rows:
        cells = [
            format(column[key], form) if column.get(key) is not None else "-"
            for column in columns.values()
        ]
        print(f"{label:<40}" + "".join(f"{cell:>22}" for cell in cells))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scale", type=int, default=40, help="runs × the default (default 40)")
    parser.add_argument("--threads", type=int, default=1, help="training threads (default 1)")
    parser.add_argument("--fresh-cache", action="store_true", help="rewrite the scan caches")
    parser.add_argument("--train", help=argparse.SUPPRESS)  # the subprocess side
    args, overrides = parser.parse_known_args()
    if args.train:
        print(json.dumps(train_one_epoch(args.train, args.threads, overrides)))
        return
    from svae_lab.data.runlog import read_info

    print(f"CPU: {cpu_name()}; training threads: {args.threads}")
    columns: dict[str, dict] = {}
    for label, root, simulated in datasets(args.scale):
        steps = sum(read_info(root).runs.values())
        data = {"steps": steps, "disk_mb": disk_bytes(root) / 1e6, "simulate_s": simulated}
        data |= read_times(root, args.fresh_cache, in_memory=label == "default")
        data["cache_mb"] = data.pop("cache_bytes") / 1e6
        data["mmap_steps_per_s"] = steps / data["mmap_pass_s"]
        cases = [(f"{label}, auto", [])]
        if label == "default":
            cases.append((f"{label}, mmap", ["data.storage=mmap"]))
        for name, extra in cases:
            columns[name] = data | in_subprocess(root, args.threads, extra)
    table(
        columns,
        [
            ("steps", "steps", ",d"),
            ("Parquet on disk (MB)", "disk_mb", ",.0f"),
            ("scan cache on disk (MB)", "cache_mb", ",.0f"),
            ("simulation (s, if simulated now)", "simulate_s", ".0f"),
            ("scan cache write (s, if written)", "cache_write_s", ".1f"),
            ("whole dataset, mmap pass (s)", "mmap_pass_s", ".1f"),
            ("  steps/s", "mmap_steps_per_s", ",.0f"),
            ("whole dataset, read_dataset (s)", "read_dataset_s", ".1f"),
            ("storage used", "storage", "s"),
            ("data module setup (s)", "setup_s", ".1f"),
            ("training samples (balanced)", "n_train", ",d"),
            ("epoch, training batches (s)", "epoch_s", ".1f"),
            ("  samples/s", "samples_per_s", ",.0f"),
            ("validation pass (s)", "val_s", ".1f"),
            ("test pass (s)", "test_s", ".1f"),
            ("peak RSS up to the end of setup (MiB)", "rss_after_setup_mib", ",.0f"),
            ("peak RSS, whole run (MiB)", "peak_rss_mib", ",.0f"),
            ("test kappa (1 epoch)", "test_kappa", ".3f"),
        ],
    )


if __name__ == "__main__":
    main()
