"""How fast a run-log dataset is read and validated, and how much memory it takes once loaded.

    python benchmarks/read_dataset.py [PATH]     # default: the simulated default benchmark

Prints steps per second of `read_dataset` (Parquet → validated arrays) and of the data module's
`setup()` (features, split, balancing), the bytes held by the loaded arrays, and the process's
peak and current resident memory after each stage (Linux). The data module keeps the features
only, so what it holds once set up is the imports plus the features.
"""

from __future__ import annotations

import resource
import sys
import time

from svae_lab.core.robot import load_robot
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.data.runlog import read_dataset
from svae_lab.simulate.benchmark import ensure_benchmark


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def resident_mib() -> float:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * resource.getpagesize() / 2**20


def main() -> None:
    robot = load_robot("terrasentia")
    path = sys.argv[1] if len(sys.argv) > 1 else ensure_benchmark(robot, "default")
    print(f"before reading: peak RSS {peak_mib():.0f} MiB")
    start = time.perf_counter()
    dataset = read_dataset(path, robot)
    seconds = time.perf_counter() - start
    arrays = sum(
        getattr(run, name).nbytes
        for run in dataset.runs
        for name in ("t", "ranges", "v_left", "v_right", "label", "reset")
    )
    print(
        f"read_dataset: {dataset.n_steps} steps in {len(dataset.runs)} runs, {seconds:.2f} s "
        f"({dataset.n_steps / seconds:,.0f} steps/s); arrays {arrays / 2**20:.0f} MiB; "
        f"peak RSS {peak_mib():.0f} MiB"
    )
    n_steps = dataset.n_steps
    del dataset
    print(f"after dropping the read: RSS {resident_mib():.0f} MiB")
    start = time.perf_counter()
    datamodule = FieldDataModule(robot, path=path)
    datamodule.setup()
    seconds = time.perf_counter() - start
    splits = (datamodule.train_split, datamodule.val_split, datamodule.test_split)
    features = sum(split.x_h.nbytes + split.x_l.nbytes for split in splits)
    print(
        f"FieldDataModule.setup (read + features + split + balance): {seconds:.2f} s "
        f"({n_steps / seconds:,.0f} steps/s); features {features / 2**20:.0f} MiB; "
        f"peak RSS {peak_mib():.0f} MiB, RSS now {resident_mib():.0f} MiB"
    )


if __name__ == "__main__":
    main()
