"""Generate a simulated dataset, and the cached default benchmark.

    from svae_lab.simulate.benchmark import ensure_benchmark
    root = ensure_benchmark("terrasentia", "default")   # generated on first use, then reused

Datasets are cached under `<cache>/<robot>-<simulator>-<key>/`, where the key hashes the robot
config, the simulator config and the simulator's version, so a changed config makes a new
dataset. The cache root is `$SVAE_LAB_CACHE` if set, else `.cache/datasets` in the checkout.
A dataset is written as the importers write one (`DatasetWriter`, `core/swap.py`): into a hidden
sibling that names its owning process, renamed into place when complete, so parallel jobs never
see a half-written one; callers that generate the same dataset at once each write their own and
the first rename wins. What a killed generation left is recovered or removed by the next call.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from contextlib import closing
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tqdm import tqdm

from svae_lab.core.outputs import OutputError
from svae_lab.core.paths import PROJECT_DIR
from svae_lab.core.robot import RobotConfig, load_robot
from svae_lab.core.swap import recover_interrupted
from svae_lab.data.importers.dataset_writer import DatasetWriter
from svae_lab.data.runlog import DatasetInfo, RunLog
from svae_lab.simulate.drive import simulate_run
from svae_lab.simulate.simulator_config import SimulatorConfig, load_simulator

SIMULATOR_VERSION = 4  # bump when the physics changes, so cached datasets are regenerated
CACHE_ENV = "SVAE_LAB_CACHE"
PARALLEL_MIN_STEPS = 3000  # below this, worker start-up costs more than it saves


def default_cache_dir() -> Path:
    return Path(os.environ.get(CACHE_ENV) or PROJECT_DIR / ".cache" / "datasets")


NOT_SIMULATED = ("ros", "clip_m", "sectors_deg", "balance")
"""Robot config keys that the simulator does not read (the preview's clip only draws)."""


def benchmark_key(robot: RobotConfig, sim: SimulatorConfig) -> str:
    """A short hash of everything that decides the generated data."""
    payload = json.dumps(
        {
            # Neither the robot's ROS topics nor its preprocessing and training settings change
            # what is simulated: a protocol that clips at another distance reads the same data.
            "robot": {
                key: value for key, value in asdict(robot).items() if key not in NOT_SIMULATED
            },
            "simulator": asdict(sim),
            "version": SIMULATOR_VERSION,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:12]


def benchmark_dir(robot: RobotConfig, sim: SimulatorConfig, cache_dir: Path | None = None) -> Path:
    """Where `ensure_benchmark` keeps this benchmark (default cache: `default_cache_dir()`)."""
    cache = cache_dir if cache_dir is not None else default_cache_dir()
    return cache / f"{robot.name}-{sim.name}-{benchmark_key(robot, sim)}"


def _simulate(args: tuple[RobotConfig, SimulatorConfig, int]) -> RunLog:
    return simulate_run(*args)


def generate_runs(
    robot: RobotConfig, sim: SimulatorConfig, progress: bool = False, workers: int | None = None
) -> list[RunLog]:
    """All runs of a benchmark, in run order (identical whatever the number of workers)."""
    return list(iter_runs(robot, sim, progress, workers))


def iter_runs(
    robot: RobotConfig, sim: SimulatorConfig, progress: bool = False, workers: int | None = None
) -> Iterator[RunLog]:
    """The runs of `generate_runs` one at a time, as they are simulated: writing them as they
    come keeps a season-sized benchmark (`benchmarks/scale_data.py`) out of memory."""
    jobs = [(robot, sim, i) for i in range(sim.n_runs)]
    expected_steps = sim.n_runs * sum(sim.run_steps) / 2
    workers = workers or min(os.cpu_count() or 1, sim.n_runs)
    bar = tqdm(total=sim.n_runs, desc=f"simulating {sim.name}", unit="run", disable=not progress)
    try:  # closed also when the caller stops early: an error then starts a line of its own
        if workers > 1 and expected_steps >= PARALLEL_MIN_STEPS:
            with ProcessPoolExecutor(workers) as pool:
                for run in pool.map(_simulate, jobs, chunksize=1):
                    bar.update(1)
                    yield run
        else:
            for run in map(_simulate, jobs):
                bar.update(1)
                yield run
    finally:
        bar.close()


def benchmark_info(robot: RobotConfig, sim: SimulatorConfig) -> DatasetInfo:
    """The `dataset.json` of a simulated dataset, before its runs are listed."""
    source: dict[str, Any] = {
        "kind": "simulator",
        "simulator": sim.name,
        "key": benchmark_key(robot, sim),
        "version": SIMULATOR_VERSION,
        "config": asdict(sim),
    }
    return DatasetInfo.for_robot(robot, source=source)


def write_benchmark(
    robot: RobotConfig,
    sim: SimulatorConfig,
    root: Path,
    overwrite: bool = False,
    progress: bool = False,
) -> Path:
    """Simulate a dataset and write it to `root` through `DatasetWriter`: every run checked as
    the reader checks it, whole or not at all; `root` must be new or empty, and `overwrite`
    replaces a run-log dataset there and nothing else."""
    with DatasetWriter(root, benchmark_info(robot, sim), overwrite) as writer:
        with closing(iter_runs(robot, sim, progress=progress)) as runs:
            for run in runs:
                writer.add(run)
    return Path(root)


def _completed(root: Path) -> tuple[int, int] | None:
    """Which `dataset.json` completes `root` (inode and modification time), None if none does."""
    try:
        stat = (root / "dataset.json").stat()
    except FileNotFoundError:
        return None
    return stat.st_ino, stat.st_mtime_ns


def ensure_benchmark(
    robot: str | RobotConfig | Any = "terrasentia",
    simulator_cfg: str | SimulatorConfig | Any = "default",
    cache_dir: str | Path | None = None,
    force: bool = False,
    progress: bool = False,
) -> Path:
    """The dataset directory of a simulated benchmark, generating it if it is not cached.

    Args:
        robot: a robot config or anything `load_robot` takes (a name, a path, a dict).
        simulator_cfg: a `SimulatorConfig` or anything `load_simulator` takes.
        cache_dir: the cache root; default `$SVAE_LAB_CACHE` or `<repo>/.cache/datasets`.
        force: regenerate even if cached.
        progress: show a progress bar while generating.
    """
    robot = load_robot(robot)
    sim = load_simulator(simulator_cfg)
    final = benchmark_dir(robot, sim, Path(cache_dir) if cache_dir is not None else None)
    # a generation killed earlier: finish its swap, remove its leftovers
    recover_interrupted(final)
    before = _completed(final)
    if before is not None and not force:
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    try:
        write_benchmark(robot, sim, final, overwrite=force, progress=progress)
    except (OutputError, OSError):
        # Refused or lost the last rename because another caller put a complete dataset of the
        # same key there meanwhile: that one is as good as ours.
        if _completed(final) in (None, before):
            raise
    return final
