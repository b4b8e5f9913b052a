"""The cached benchmark is written as the importers write a dataset: a generation
killed at any point leaves only folders that name their owner, which the next `ensure_benchmark`
recovers or removes; callers generating it at once never corrupt it. The kill points are built
on disk by hand with an owner that has ended, as in `test_swap.py`."""

import json
import os
import subprocess
import sys

import pytest

from svae_lab.core.provenance import process_tags
from svae_lab.core.robot import load_robot
from svae_lab.core.swap import CONTENT, OWNER_FILE
from svae_lab.data.runlog import read_dataset
from svae_lab.simulate import benchmark
from svae_lab.simulate.benchmark import benchmark_dir, ensure_benchmark
from svae_lab.simulate.simulator_config import load_simulator
from swap_factory import KILL_POINTS, dead_owner, interrupted, sibling

ROBOT = load_robot("terrasentia")
SIMULATOR = {"name": "tiny4", "n_runs": 4, "run_steps": [5, 8]}  # 4 runs: not a hand-made 2 or 3
SIM = load_simulator(SIMULATOR)


def names(folder):
    return sorted(path.name for path in folder.iterdir())


def simulating_fails(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("simulated a dataset that was there to recover")

    monkeypatch.setattr(benchmark, "iter_runs", fail)


@pytest.mark.parametrize(("state", "runs"), KILL_POINTS)
def test_a_forced_regeneration_killed_at_any_point_is_recovered_not_redone(
    tmp_path, monkeypatch, state, runs
):
    final = interrupted(tmp_path, state, name=benchmark_dir(ROBOT, SIM, tmp_path).name)
    simulating_fails(monkeypatch)
    assert ensure_benchmark(ROBOT, SIM, cache_dir=tmp_path) == final
    assert len(read_dataset(final, ROBOT).runs) == runs
    assert names(tmp_path) == [final.name]


@pytest.mark.parametrize("state", ["while simulating", "before its rename"])
def test_a_generation_killed_before_its_rename_is_removed_and_done_again(tmp_path, state):
    final = benchmark_dir(ROBOT, SIM, tmp_path)
    partial = sibling(tmp_path, f".{final.name}.partial-k1", 2, dead_owner())
    if state == "while simulating":
        (partial / CONTENT / "dataset.json").unlink()
    assert ensure_benchmark(ROBOT, SIM, cache_dir=tmp_path) == final
    assert len(read_dataset(final, ROBOT).runs) == SIM.n_runs
    assert names(tmp_path) == [final.name]


def test_a_generation_in_progress_names_its_owner_and_another_owners_is_left_alone(
    tmp_path, monkeypatch
):
    final = benchmark_dir(ROBOT, SIM, tmp_path)
    live = sibling(tmp_path, f".{final.name}.partial-live", 2, process_tags())  # may still run
    unknown = tmp_path / f".{final.name}.partial-unknown"  # its owner not recorded yet
    unknown.mkdir()
    seen = []
    runs = benchmark.iter_runs

    def looking(*args, **kwargs):
        for run in runs(*args, **kwargs):
            seen.append({path.name: owner_of(path) for path in tmp_path.iterdir()})
            yield run

    monkeypatch.setattr(benchmark, "iter_runs", looking)
    ensure_benchmark(ROBOT, SIM, cache_dir=tmp_path)
    assert len(seen) == SIM.n_runs and all(folders == seen[0] for folders in seen)
    ours = set(seen[0]) - {live.name, unknown.name}
    assert len(ours) == 1 and next(iter(ours)).startswith(f".{final.name}.partial-")
    assert seen[0][next(iter(ours))]["svae_lab.pid"] == str(os.getpid())
    assert names(tmp_path) == sorted([final.name, live.name, unknown.name])


def owner_of(folder):
    try:
        return json.loads((folder / OWNER_FILE).read_text())
    except FileNotFoundError:
        return None


@pytest.mark.parametrize("force", [False, True])
def test_a_caller_that_loses_the_race_returns_the_winners_dataset(tmp_path, monkeypatch, force):
    runs = benchmark.iter_runs
    winner = {}

    def another_caller_finishes_first(*args, **kwargs):
        monkeypatch.setattr(benchmark, "iter_runs", runs)
        root = ensure_benchmark(ROBOT, SIM, cache_dir=tmp_path, force=force)
        winner["dataset.json"] = (root / "dataset.json").stat().st_ino
        yield from runs(*args, **kwargs)

    if force:  # two forced regenerations of a cached dataset
        ensure_benchmark(ROBOT, SIM, cache_dir=tmp_path)
    monkeypatch.setattr(benchmark, "iter_runs", another_caller_finishes_first)
    final = ensure_benchmark(ROBOT, SIM, cache_dir=tmp_path, force=force)
    assert len(read_dataset(final, ROBOT).runs) == SIM.n_runs
    if not force:  # the winner's dataset stays, untouched; a forced one replaces it whole
        assert (final / "dataset.json").stat().st_ino == winner["dataset.json"]
    assert names(tmp_path) == [final.name]


def test_two_processes_generating_at_once_leave_one_whole_dataset(tmp_path):
    code = (
        "import json, sys\n"
        "from svae_lab.simulate.benchmark import ensure_benchmark\n"
        "print(ensure_benchmark('terrasentia', json.loads(sys.argv[1]), cache_dir=sys.argv[2]))"
    )
    command = [sys.executable, "-c", code, json.dumps(SIMULATOR), str(tmp_path)]
    callers = [subprocess.Popen(command, stdout=subprocess.PIPE, text=True) for _ in range(2)]
    printed = [caller.communicate(timeout=300)[0].strip() for caller in callers]
    assert [caller.returncode for caller in callers] == [0, 0]
    final = benchmark_dir(ROBOT, SIM, tmp_path)
    assert printed == [str(final), str(final)]
    assert len(read_dataset(final, ROBOT).runs) == SIM.n_runs
    assert names(tmp_path) == [final.name]
