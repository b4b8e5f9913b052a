"""A writer killed while it swaps a new dataset in for an old one: the states it can
leave on disk, built by hand with a dead owner, and what the next reader or writer makes of them."""

import os

import pytest

from runlog_factory import make_dataset
from svae_lab.core.outputs import OutputError
from svae_lab.core.provenance import process_tags
from svae_lab.core.robot import load_robot
from svae_lab.core.swap import CONTENT, NEW_KEY, OWNER_FILE
from svae_lab.data.importers.dataset_writer import DatasetWriter
from svae_lab.data.runlog import DatasetInfo, RunLogError, read_dataset
from swap_factory import KILL_POINTS, age, interrupted, sibling

ROBOT = load_robot("terrasentia")
INFO = DatasetInfo.for_robot(ROBOT, source={"factory": "tests"})


@pytest.mark.parametrize(("state", "runs"), KILL_POINTS)
def test_a_swap_killed_at_any_point_leaves_one_whole_dataset_and_no_siblings(tmp_path, state, runs):
    destination = interrupted(tmp_path, state)
    # Opening it restores a missing dataset; a dataset in place is read as it is.
    assert len(read_dataset(destination, ROBOT).runs) == runs
    assert sorted(p.name for p in destination.iterdir()) == ["dataset.json", "runs"]
    # The next writer of it removes what is left, before it checks the destination.
    DatasetWriter(destination, INFO, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset"]
    assert len(read_dataset(destination, ROBOT).runs) == runs


@pytest.mark.parametrize(("state", "runs"), [("before the swap", 2), ("after the swap", 3)])
def test_a_reader_clears_a_dead_writers_siblings_beside_a_complete_dataset(tmp_path, state, runs):
    destination = interrupted(tmp_path, state)
    live = {**process_tags(), NEW_KEY: ".dataset.partial-live"}
    sibling(tmp_path, ".dataset.old-live", 2, live)  # a writer that may still be swapping
    sibling(tmp_path, ".dataset.partial-live", 3, live)
    assert len(read_dataset(destination, ROBOT).runs) == runs
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".dataset.old-live",
        ".dataset.partial-live",
        "dataset",
    ]
    assert len(read_dataset(tmp_path / ".dataset.old-live" / CONTENT).runs) == 2


def test_the_next_writer_recovers_before_it_checks_the_destination(tmp_path):
    destination = interrupted(tmp_path, "between the renames, no new dataset")
    with pytest.raises(OutputError, match="not empty.*pass --overwrite"):
        DatasetWriter(destination, INFO)  # the old dataset is back, so it is not written over
    assert len(read_dataset(destination).runs) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset"]


def test_a_swap_whose_owner_may_still_run_is_left_alone(tmp_path):
    live = {**process_tags(), NEW_KEY: ".dataset.partial-k1"}
    destination = interrupted(tmp_path, "between the renames", owner=live)
    unknown = tmp_path / ".dataset.old-unknown"  # no owner recorded yet
    os.mkdir(unknown)
    with pytest.raises(RunLogError, match="dataset.json"):
        read_dataset(destination)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        ".dataset.old-k1",
        ".dataset.old-unknown",
        ".dataset.partial-k1",
    ]


def ownerless(parent, name, dataset_runs=0, layout=CONTENT):
    """A sibling without an owner file, as a writer killed before it recorded itself leaves one:
    `layout` `CONTENT` puts its dataset in a subfolder, `""` in the sibling itself."""
    folder = parent / name
    folder.mkdir()
    if dataset_runs:
        make_dataset(folder / layout if layout else folder, ROBOT, n_runs=dataset_runs, n_steps=12)
    return folder


def test_ownerless_siblings_are_recovered_once_abandoned(tmp_path):
    destination = tmp_path / "dataset"
    # An import killed between its renames, no owner recorded: the old dataset aside, no DEST.
    age(ownerless(tmp_path, ".dataset.old-k1", 2))
    age(ownerless(tmp_path, ".dataset.partial-k1", 3, layout=""))  # runs/ and dataset.json in it
    # A writer killed before it recorded itself, and one killed while it wrote its owner file.
    age(ownerless(tmp_path, ".dataset.partial-empty"))
    cut = ownerless(tmp_path, ".dataset.partial-cut")
    (cut / OWNER_FILE).write_text('{"svae_lab.host": "')
    age(cut)
    # Not abandoned: changed within the hour, so its writer may still run.
    recent = ownerless(tmp_path, ".dataset.partial-recent", 2, layout="")
    assert len(read_dataset(destination, ROBOT).runs) == 2  # the old dataset is back
    assert sorted(p.name for p in tmp_path.iterdir()) == [".dataset.partial-recent", "dataset"]
    age(recent / "runs" / "run_000.parquet")  # its folders are still recent
    DatasetWriter(destination, INFO, overwrite=True)
    assert recent.is_dir()
    age(recent)
    DatasetWriter(destination, INFO, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dataset"]


def test_an_abandoned_ownerless_old_sibling_beside_a_dataset_is_removed_and_the_dataset_kept(
    tmp_path,
):
    destination, _ = make_dataset(tmp_path / "dataset", ROBOT, n_runs=3, n_steps=12)
    age(ownerless(tmp_path, ".dataset.old-k1", 2))
    other = age(ownerless(tmp_path, ".datasets.old-k1", 2))  # another dataset's (`datasets`)
    assert len(read_dataset(destination, ROBOT).runs) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == [other.name, "dataset"]
