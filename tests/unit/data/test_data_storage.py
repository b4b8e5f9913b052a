"""Memory-mapped storage (`data.storage=mmap`): the batches of the in-memory path, bit for bit,
from a cache written once."""

import errno
import os
import re

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from runlog_factory import make_run
from svae_lab.core.config import ConfigError
from svae_lab.core.outputs import WriteError
from svae_lab.core.robot import load_robot
from svae_lab.data.datamodule import FieldDataModule, storage_for
from svae_lab.data.runlog import (
    DatasetInfo,
    RunLogError,
    read_dataset,
    read_info,
    read_runs,
    write_dataset,
)
from svae_lab.data.scan_cache import ScanStore, ensure_scan_cache

ROBOT = load_robot("terrasentia")


def write_runs(root, units: str = "m", n_runs: int = 7):
    """Runs of the factory, a few steps unlabelled, ranges in `units`."""
    runs = [make_run(ROBOT, f"run_{i:03d}", 50 + 9 * i, seed=i) for i in range(n_runs)]
    for run in runs[::2]:
        run.label[-3:] = -1
    if units == "mm":
        for run in runs:
            run.ranges = run.ranges * np.float32(1000)
    info = DatasetInfo.for_robot(ROBOT, source={"factory": "tests"})
    info.range_units = units
    return write_dataset(root, info, runs)


def batches(loader, epochs: int = 1) -> list[dict[str, torch.Tensor]]:
    return [batch for _ in range(epochs) for batch in loader]


def assert_same_batches(first, second) -> None:
    assert len(first) == len(second)
    for a, b in zip(first, second):
        for key in ("x_h", "x_l", "y"):
            assert a[key].dtype == b[key].dtype
            assert torch.equal(a[key], b[key]), key


@pytest.mark.parametrize(
    "options",
    [
        {},
        {"augmentation": "fixed", "seed": 2},
        {"augmentation": "none"},
        {"sector_features": "authors_flags", "seed": 5, "batch_size": 7},
    ],
)
@pytest.mark.parametrize("units", ["m", "mm"])
def test_memory_mapped_batches_equal_the_in_memory_ones(tmp_path, options, units):
    root = write_runs(tmp_path, units)
    memory = FieldDataModule(ROBOT, root, storage="memory", eval_batch_size=40, **options)
    mapped = FieldDataModule(ROBOT, root, storage="mmap", eval_batch_size=40, **options)
    memory.setup()
    mapped.setup()
    assert (memory.storage_used, mapped.storage_used) == ("memory", "mmap")
    assert mapped.stats == memory.stats and mapped.n_train == memory.n_train
    assert mapped.fingerprint() == memory.fingerprint()
    assert mapped.train_class_counts() == memory.train_class_counts()
    assert_same_batches(
        batches(mapped.train_dataloader(), 3), batches(memory.train_dataloader(), 3)
    )
    for loader in ("val_dataloader", "test_dataloader"):
        assert_same_batches(batches(getattr(mapped, loader)()), batches(getattr(memory, loader)()))
    expected, actual = memory.test_run(), mapped.test_run()
    for key, value in expected.items():
        np.testing.assert_array_equal(actual[key], value, err_msg=key)
    split = memory.test_split
    np.testing.assert_array_equal(np.asarray(mapped.test_split.x_h), split.x_h)
    np.testing.assert_array_equal(mapped.test_split.x_h[5:9], split.x_h[5:9])
    np.testing.assert_array_equal(mapped.test_split.x_h[3], split.x_h[3])


@pytest.mark.parametrize("storage", ["memory", "mmap"])
def test_the_test_logs_are_the_raw_test_runs_one_at_a_time(tmp_path, storage):
    root = write_runs(tmp_path, "mm")
    datamodule = FieldDataModule(ROBOT, root, storage=storage)
    datamodule.setup()
    logs = datamodule.test_logs()
    first = next(logs)  # a generator: the runs are read as they are asked for
    whole = {run.run_id: run for run in read_dataset(root, ROBOT).runs}
    runs = [first, *logs]
    assert [run.run_id for run in runs] == datamodule.test_split.run_ids
    for run in runs:
        for field in ("t", "ranges", "v_left", "v_right", "label", "reset"):
            expected = getattr(whole[run.run_id], field)
            np.testing.assert_array_equal(getattr(run, field), expected, err_msg=field)
            assert getattr(run, field).dtype == expected.dtype, field


def test_read_runs_checks_the_manifest_before_reading_a_run(tmp_path):
    root = write_runs(tmp_path)
    (run,) = read_runs(root, ["run_003"], ROBOT)
    assert run.run_id == "run_003" and run.n_steps == 50 + 9 * 3
    unknown = r"dataset\.json: field 'runs' has no run\(s\) \['run_9'\]"
    with pytest.raises(RunLogError, match=unknown):
        read_runs(root, ["run_001", "run_9"])
    with pytest.raises(RunLogError, match="dataset.json"):
        read_runs(root, ["run_001"], load_robot("orchard_scout"))


def test_a_small_mapping_budget_remaps_and_reads_the_same(tmp_path):
    root = write_runs(tmp_path)
    path = ensure_scan_cache(root, ROBOT)
    whole, budgeted = ScanStore(path), ScanStore(path, map_budget_bytes=10_000)
    rows = np.random.default_rng(0).permutation(whole.n_steps)
    for start in range(0, len(rows), 16):
        chunk = rows[start : start + 16]
        np.testing.assert_array_equal(budgeted.ranges(chunk), whole.ranges(chunk))
    assert whole.n_maps == 2  # to read the step columns, then the ranges
    assert budgeted.n_maps > 5  # the mapping was dropped and made again on the way


def test_the_cache_is_written_once_and_follows_its_source(tmp_path):
    root = write_runs(tmp_path)
    path = ensure_scan_cache(root, ROBOT)
    written = path.stat().st_mtime_ns
    assert ensure_scan_cache(root, ROBOT) == path and path.stat().st_mtime_ns == written
    run_file = root / "runs" / "run_002.parquet"
    table = pq.read_table(run_file)
    pq.write_table(table.slice(0, 30), run_file)
    (root / "dataset.json").write_text((root / "dataset.json").read_text().replace(
        '"run_002": 68', '"run_002": 30'
    ))  # fmt: skip
    renewed = ensure_scan_cache(root, ROBOT)
    assert renewed != path and not path.exists()
    assert ScanStore(renewed).runs[2].n_steps == 30
    assert [p.name for p in renewed.parent.iterdir()] == [renewed.name]  # no temporary left


def test_the_cache_validates_the_runs_it_copies(tmp_path):
    runs = [make_run(ROBOT, f"run_{i}", 40, seed=i) for i in range(3)]
    runs[1].ranges[7, 3] = np.nan
    info = DatasetInfo.for_robot(ROBOT)
    root = write_dataset(tmp_path / "bad", info, runs)
    with pytest.raises(RunLogError, match=r"run_1\.parquet: row 7, field 'ranges': NaN"):
        ensure_scan_cache(root, ROBOT)
    assert sorted(p.name for p in root.iterdir()) == ["dataset.json", "runs"]  # no cache/ left


def test_a_run_file_that_is_a_symlink_loop_is_named_and_no_cache_is_left(tmp_path):
    """Not a raw `OSError` (ELOOP), and no empty `cache/` left in the dataset."""
    root = write_runs(tmp_path, n_runs=3)
    run_file = root / "runs" / "run_001.parquet"
    run_file.unlink()
    os.symlink(run_file.name, run_file)
    dm = FieldDataModule(ROBOT, root, storage="mmap")
    with pytest.raises(RunLogError) as error:
        dm.setup()
    assert str(error.value) == f"{run_file}: cannot be read (a loop of symlinks)"
    assert sorted(p.name for p in root.iterdir()) == ["dataset.json", "runs"]


def test_a_cache_that_is_not_arrow_is_named(tmp_path):
    """The scan cache is a file read too: a bad one is named like a bad run log."""
    root = write_runs(tmp_path, n_runs=3)
    path = ensure_scan_cache(root, ROBOT)
    path.write_bytes(b"ARROW1 cut short")
    with pytest.raises(RunLogError) as error:
        FieldDataModule(ROBOT, root, storage="mmap").setup()
    assert str(error.value).startswith(f"{path}: not a readable scan cache (")
    assert str(error.value).endswith("; delete it and it is written again from the run logs")


def test_a_full_disk_while_caching_names_the_cache_and_leaves_nothing(tmp_path, monkeypatch):
    """A full disk is simulated: the cache's lowest write, `pa.OSFile`, raises OSError(ENOSPC)."""
    import svae_lab.data.scan_cache as scan_cache

    root = write_runs(tmp_path, n_runs=3)

    def disk_full(path, mode):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(scan_cache.pa, "OSFile", disk_full)
    with pytest.raises(WriteError) as error:
        ensure_scan_cache(root, ROBOT)
    assert re.fullmatch(
        rf"{re.escape(str(root))}/cache/scans-\w+\.arrow: could not write the scan cache: No "
        r"space left on device; use data.storage=memory, or a copy of the dataset where there "
        r"is room",
        str(error.value),
    )
    assert sorted(p.name for p in root.iterdir()) == ["dataset.json", "runs"]


def test_auto_storage_maps_datasets_whose_scans_pass_the_threshold(tmp_path):
    root = write_runs(tmp_path)
    info = read_info(root)
    scans_gb = sum(info.runs.values()) * ROBOT.n_beams * 4 / 2**30
    assert storage_for(info, "auto", scans_gb * 1.01) == "memory"
    assert storage_for(info, "auto", scans_gb * 0.99) == "mmap"
    assert storage_for(info, "memory", scans_gb * 0.99) == "memory"
    dm = FieldDataModule(ROBOT, root, mmap_threshold_gb=scans_gb / 2)
    dm.setup()
    assert dm.storage_used == "mmap"
    assert os.path.isdir(root / "cache")


def test_bad_storage_config_names_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"data.storage: must be one of"):
        FieldDataModule(ROBOT, tmp_path, storage="disk")
    with pytest.raises(ConfigError, match=r"data.mmap_threshold_gb"):
        FieldDataModule(ROBOT, tmp_path, mmap_threshold_gb=0)
