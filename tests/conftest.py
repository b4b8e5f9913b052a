"""Shared fixtures: small simulated datasets, built once per test session."""

import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

from svae_lab.core.robot import load_robot
from svae_lab.simulate.benchmark import ensure_benchmark
from svae_lab.simulate.simulator_config import load_simulator


@pytest.fixture(autouse=True)
def _lightning_as_a_run_sets_it() -> Iterator[None]:
    """Tests that build a Trainer themselves meet the Lightning notices and warnings a run leaves
    out (`builders.quiet_lightning`); pytest resets warning filters for every test, so they are
    set again for each one whose session has loaded Lightning. Other warnings still show."""
    if "lightning" in sys.modules:
        from svae_lab.training.builders import quiet_lightning

        quiet_lightning()
    yield


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The directory of the tiny TerraSentia benchmark (`conf/simulate/tiny.yaml`)."""
    cache = tmp_path_factory.mktemp("datasets")
    return ensure_benchmark(load_robot("terrasentia"), load_simulator("tiny"), cache_dir=cache)


@pytest.fixture(scope="session")
def tiny_dataset_orchard(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny benchmark for the orchard_scout robot (720 beams over 360°, 3 classes)."""
    cache = tmp_path_factory.mktemp("datasets_orchard")
    return ensure_benchmark(load_robot("orchard_scout"), load_simulator("tiny"), cache_dir=cache)


@pytest.fixture(scope="session")
def new_store(tmp_path_factory: pytest.TempPathFactory) -> Callable[[Path], str]:
    """`new_store(path)` puts an empty MLflow SQLite store at `path` and returns its URI.

    The first open of a new SQLite store runs MLflow's whole chain of schema migrations, seconds
    of CPU every time; this makes one such store per session, by MLflow's own first open, and
    copies it. A test about that first open (tests/unit/training/test_sweep_bookkeeping.py: two
    sweeps start together on a new store) leaves the store to MLflow instead.
    """
    from mlflow.tracking import MlflowClient

    template = tmp_path_factory.mktemp("empty_store") / "mlflow.db"
    MlflowClient(f"sqlite:///{template}").search_experiments()

    def make(path: Path) -> str:
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(template, path)
        return f"sqlite:///{path}"

    return make


@contextmanager
def killed_at_exit(processes: list[subprocess.Popen]) -> Iterator[list[subprocess.Popen]]:
    """On leaving the block, however it is left, kill (by PID) and reap every process still
    running: a timeout or a failed assertion leaves none behind."""
    try:
        yield processes
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
                process.wait()


def tiny_sweep_command(dataset: Path, root: Path) -> list[str]:
    """A multirun of one short epoch on `dataset`, its artefacts and sweep directory in `root`
    (the store comes from MLFLOW_TRACKING_URI); add the swept keys and the launcher."""
    return [
        sys.executable, "-m", "svae_lab.train", "-m",
        f"data.path={dataset}", f"tracking.artifact_location={(root / 'artifacts').as_uri()}",
        "trainer.max_epochs=1", "trainer.limit_train_batches=2",
        "trainer.enable_progress_bar=false", f"hydra.sweep.dir={root / 'multirun'}",
    ]  # fmt: skip


@pytest.fixture(scope="session", autouse=True)
def _tiny_sweep_started(request: pytest.FixtureRequest, tmp_path_factory) -> Iterator[dict | None]:
    """`tiny_sweep`'s multirun, started before the first test when a selected test uses it, and
    left to run in the background: most tests keep one core busy, the sweep takes the other
    instead of the time of the first test that waits for it. Its output goes to files (a pipe
    left unread would fill and stall it); still running at the end, its process group is
    killed."""
    if not any("tiny_sweep" in item.fixturenames for item in request.session.items):
        yield None
        return
    dataset = request.getfixturevalue("tiny_dataset")
    root = tmp_path_factory.mktemp("sweep")
    uri = request.getfixturevalue("new_store")(root / "mlflow.db")
    command = [
        *tiny_sweep_command(dataset, root), "seed=0,1", "model=svae", "hydra.launcher.n_jobs=2",
    ]  # fmt: skip
    env = dict(os.environ, MLFLOW_TRACKING_URI=uri)
    with (root / "stdout.log").open("w") as stdout, (root / "stderr.log").open("w") as stderr:
        process = subprocess.Popen(
            command, env=env, stdout=stdout, stderr=stderr, start_new_session=True
        )
    try:
        yield {"process": process, "uri": uri, "root": root}
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.fixture(scope="session")
def tiny_sweep(_tiny_sweep_started: dict) -> dict:
    """A real two-job multirun (svae, seeds 0 and 1, one short epoch) in a store of its own."""
    process, root = _tiny_sweep_started["process"], _tiny_sweep_started["root"]
    process.wait(timeout=600)
    stdout, stderr = (root / "stdout.log").read_text(), (root / "stderr.log").read_text()
    assert process.returncode == 0, stderr[-3000:]
    return {"uri": _tiny_sweep_started["uri"], "root": root, "stdout": stdout, "stderr": stderr}
