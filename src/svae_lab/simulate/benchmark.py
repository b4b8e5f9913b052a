"""Generate a simulated dataset, and the cached default benchmark.

    from svae_lab.simulate.benchmark import ensure_benchmark
    root = ensure_benchmark("terrasentia", "default")   # generated on first use, then reused

Datasets are cached under `<cache>/<robot>-<simulator>-<key>/`, where the key hashes the robot
config, the simulator config and the simulator's version, so a changed config makes a new
dataset. The cache root is `$SVAE_LAB_CACHE` if set, else `.cache/datasets` in the checkout.
A dataset is written to a temporary folder and renamed into place, so parallel jobs never see a
half-written one.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path
from typing import Any

from tqdm import tqdm

from svae_lab.data.runlog import DatasetInfo, RunLog, write_dataset
from svae_lab.paths import PROJECT_DIR
from svae_lab.robot import RobotConfig, load_robot
from svae_lab.simulate.config import SimulatorConfig, load_simulator
from svae_lab.simulate.drive import simulate_run

SIMULATOR_VERSION = 4  # bump when the physics changes, so cached datasets are regenerated
CACHE_ENV = "SVAE_LAB_CACHE"
PARALLEL_MIN_STEPS = 3000  # below this, worker start-up costs more than it saves


def default_cache_dir() -> Path:
    return Path(os.environ.get(CACHE_ENV) or PROJECT_DIR / ".cache" / "datasets")


def benchmark_key(robot: RobotConfig, sim: SimulatorConfig) -> str:
    """A short hash of everything that decides the generated data."""
    payload = json.dumps(
        {
            # The robot's ROS topic names do not change what is simulated.
            "robot": {key: value for key, value in asdict(robot).items() if key != "ros"},
            "simulator": asdict(sim),
            "version": SIMULATOR_VERSION,
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:12]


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
    if workers > 1 and expected_steps >= PARALLEL_MIN_STEPS:
        with ProcessPoolExecutor(workers) as pool:
            for run in pool.map(_simulate, jobs, chunksize=1):
                bar.update(1)
                yield run
    else:
        for run in map(_simulate, jobs):
            bar.update(1)
            yield run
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
    robot: RobotConfig, sim: SimulatorConfig, root: Path, progress: bool = False
) -> Path:
    """Simulate and write a dataset to `root` (not atomic; see `ensure_benchmark`)."""
    runs = iter_runs(robot, sim, progress=progress)
    return write_dataset(root, benchmark_info(robot, sim), runs)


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
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    final = cache / f"{robot.name}-{sim.name}-{benchmark_key(robot, sim)}"
    if (final / "dataset.json").is_file() and not force:
        return final
    cache.mkdir(parents=True, exist_ok=True)
    temporary = Path(tempfile.mkdtemp(prefix=f".{final.name}.", dir=cache))
    try:
        write_benchmark(robot, sim, temporary, progress=progress)
        if force and final.exists():
            stale = Path(tempfile.mkdtemp(prefix=f".{final.name}.stale.", dir=cache))
            os.replace(final, stale / "old")
            shutil.rmtree(stale, ignore_errors=True)
        try:
            os.rename(temporary, final)
        except OSError:
            if not (final / "dataset.json").is_file():  # lost a race only if the winner finished
                raise
    finally:
        shutil.rmtree(temporary, ignore_errors=True)
    return final
