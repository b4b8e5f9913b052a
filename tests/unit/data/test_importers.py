import errno
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from authors_factory import edit_line, write_authors_run
from svae_lab.core.provenance import process_tags
from svae_lab.core.robot import load_robot
from svae_lab.core.swap import OWNER_FILE
from svae_lab.data.importers.authors import import_authors_csv
from svae_lab.data.runlog import RunLogError, read_dataset


def test_import_pairs_lines_remaps_labels_and_converts_units(tmp_path):
    source = tmp_path / "authors"
    write_authors_run(source, "a_run", [0, 1, 2, 3, 0, 0])
    write_authors_run(source, "b_run", [0, 3, 3, 0], gap_at=2)
    robot = load_robot("terrasentia")
    dataset = read_dataset(import_authors_csv(source, tmp_path / "out", robot), robot)
    first, second = dataset.runs
    assert first.run_id == "a_run" and second.run_id == "b_run"
    # authors' 0 normal, 1 untraversable, 2 traversable, 3 crash → paper's 0, 2, 3, 1
    np.testing.assert_array_equal(first.label, [0, 2, 3, 1, 0, 0])
    # system line i pairs with LiDAR line 8·i; mm → m; r_1080 dropped; 0 → +inf
    assert first.ranges.shape == (6, 1080)
    assert first.ranges[2, 0] == pytest.approx((1000 + 16) / 1000)
    assert first.ranges[2, 1079] == pytest.approx((1000 + 16 + 1079) / 1000)
    assert np.isinf(first.ranges[:, 5]).all()
    np.testing.assert_allclose(first.t, 100.0 + 8 * np.arange(6) / 40, atol=1e-6)
    np.testing.assert_allclose(first.v_left, 0.1 * np.arange(6), atol=1e-6)
    np.testing.assert_allclose(first.v_right, -0.1 * np.arange(6), atol=1e-6)
    # a jump in time marks an operator reset
    np.testing.assert_array_equal(second.reset, [False, False, True, False])
    assert not first.reset.any()


def test_import_errors_name_file_and_line(tmp_path):
    source = tmp_path / "authors"
    write_authors_run(source, "run", [0, 1, 7])
    with pytest.raises(RunLogError, match=r"system/run.csv: line 3, last column \(label\): '7'"):
        import_authors_csv(source, tmp_path / "out")
    write_authors_run(source, "run", [0, 1])
    lidar = source / "lidar" / "run.csv"
    lines = lidar.read_text().splitlines()
    lines[8] = lines[8].replace(",1010,", ",oops,", 1)
    lidar.write_text("\n".join(lines) + "\n")
    with pytest.raises(RunLogError, match=r"lidar/run.csv: line 9, column \d+ \(range r_\d+\)"):
        import_authors_csv(source, tmp_path / "out")
    lidar.write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(RunLogError, match=r"3 LiDAR lines, but run.csv has 2 system lines"):
        import_authors_csv(source, tmp_path / "out")
    (source / "system" / "other.csv").write_text("0\n")
    with pytest.raises(RunLogError, match=r"1 LiDAR files in lidar/ but 2 system files"):
        import_authors_csv(source, tmp_path / "out")


def test_ranges_that_are_not_whole_millimetres_import_as_the_numbers_they_are(tmp_path):
    # Whole millimetres are parsed as integers; any other number makes the run's ranges float64.
    source = tmp_path / "authors"
    lidar, _ = write_authors_run(source, "run", [0, 1, 2])
    edit_line(lidar, 8, lambda line: line.replace(",1009,", ",1009.5,", 1))
    edit_line(lidar, 16, lambda line: line.replace(",1017,", ",3000000017,", 1))  # > int32
    edit_line(lidar, 0, lambda line: line.replace(",1001,", ",1.001e3,", 1))
    (run,) = read_dataset(import_authors_csv(source, tmp_path / "out")).runs
    assert run.ranges[1, 1] == np.float32(1009.5 / 1000)
    assert run.ranges[2, 1] == np.float32(3000000017 / 1000)
    assert run.ranges[0, 1] == np.float32(1.001)
    assert run.ranges[1, 2] == np.float32(1010 / 1000)


def test_a_header_of_column_names_is_skipped_and_nothing_else(tmp_path):
    source = tmp_path / "authors"
    header = ",".join(["timestamp"] + [f"r_{k}" for k in range(1081)])
    write_authors_run(source, "run", [0, 1, 2, 3], lidar_header=header)
    run = read_dataset(import_authors_csv(source, tmp_path / "out")).runs[0]
    np.testing.assert_array_equal(run.label, [0, 2, 3, 1])
    np.testing.assert_allclose(run.t, 100.0 + 8 * np.arange(4) / 40, atol=1e-6)


def test_overwrite_replaces_the_whole_dataset_and_a_failure_leaves_it_as_it_was(tmp_path):
    first, second = tmp_path / "first", tmp_path / "second"
    write_authors_run(first, "old_a", [0, 1, 0])
    write_authors_run(first, "old_b", [0, 0, 2])
    write_authors_run(second, "new", [0, 3, 0, 0])
    destination = tmp_path / "out"
    import_authors_csv(first, destination)
    import_authors_csv(second, destination, overwrite=True)
    assert [run.run_id for run in read_dataset(destination).runs] == ["new"]  # old runs gone
    write_authors_run(second, "z_bad", [0, 9])  # the second run fails, after the first is done
    with pytest.raises(RunLogError, match="z_bad.csv: line 2"):
        import_authors_csv(second, destination, overwrite=True)
    assert [run.run_id for run in read_dataset(destination).runs] == ["new"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["first", "out", "second"]


def test_cli_refuses_a_non_empty_destination_with_exit_status_2(tmp_path, capsys):
    from svae_lab.data.importers.__main__ import main

    source = tmp_path / "authors"
    write_authors_run(source, "run", [0, 1, 0])
    destination = tmp_path / "out"
    destination.mkdir()
    (destination / "notes.txt").write_text("mine")
    assert main(["authors", str(source), str(destination)]) == 2
    assert "not empty" in capsys.readouterr().err
    assert main(["authors", str(source), str(destination), "--overwrite"]) == 2
    assert (destination / "notes.txt").read_text() == "mine"
    assert main(["authors", str(source), str(tmp_path / "new")]) == 0
    assert read_dataset(tmp_path / "new").n_steps == 3


def tree(root):
    return sorted(str(path.relative_to(root)) for path in root.rglob("*"))


def test_cli_refuses_a_destination_inside_its_source(tmp_path, capsys):
    """DEST may not lie in what is imported."""
    from svae_lab.data.importers.__main__ import main

    source = tmp_path / "authors"
    write_authors_run(source, "run", [0, 1, 0])
    before = tree(tmp_path)
    assert main(["authors", str(source), str(source / "lidar" / "out")]) == 2
    assert capsys.readouterr().err == (
        f"svae_lab.data.importers: {source / 'lidar' / 'out'}: lies inside the input {source}; "
        "writing there would change what is read\n"
    )
    assert tree(tmp_path) == before


def test_cli_refuses_to_overwrite_a_dataset_that_holds_its_source(tmp_path, capsys):
    """Replacing DEST whole would delete the source folder inside it."""
    from svae_lab.data.importers.__main__ import main

    dataset = tmp_path / "out"
    write_authors_run(tmp_path / "first", "old", [0, 1, 0])
    import_authors_csv(tmp_path / "first", dataset)
    source = dataset / "raw"
    write_authors_run(source, "run", [0, 1, 0])
    before = tree(tmp_path)
    assert main(["authors", str(source), str(dataset), "--overwrite"]) == 2
    assert capsys.readouterr().err == (
        f"svae_lab.data.importers: {dataset}: holds the input {source}; replacing the folder "
        "would delete it\n"
    )
    assert tree(tmp_path) == before


def test_a_full_disk_is_one_line_naming_the_destination(tmp_path, capsys, monkeypatch):
    """Not a raw `OSError: [Errno 28]` traceback. A full disk is simulated: the lowest write of
    a run, `pq.write_table`, raises OSError(ENOSPC)."""
    import svae_lab.data.runlog as runlog
    from svae_lab.data.importers.__main__ import main

    source, destination = tmp_path / "authors", tmp_path / "out"
    write_authors_run(source, "run", [0, 1, 0])
    before = tree(tmp_path)

    def disk_full(table, path, **_):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(runlog.pq, "write_table", disk_full)
    assert main(["authors", str(source), str(destination)]) == 1
    assert capsys.readouterr().err == (
        f"svae_lab.data.importers: {destination}: could not write run 'run' of the dataset: "
        "No space left on device; what was there before is unchanged\n"
    )
    assert tree(tmp_path) == before


def test_pair_by_order_and_drop_trailing_lidar_import_what_they_say(tmp_path):
    from svae_lab.data.importers.authors import PairingWarning

    source = tmp_path / "authors"
    lidar, _ = write_authors_run(source, "run", [0, 1, 2])
    longer, _ = write_authors_run(tmp_path / "longer", "run", [0, 1, 2, 0, 0])
    lidar.write_text(longer.read_text())  # 16 LiDAR lines more than the system lines pair with
    lidar.rename(source / "lidar" / "run_lidar.csv")
    with pytest.warns(PairingWarning, match=r"run_lidar.csv ↔ run.csv"):
        path = import_authors_csv(
            source, tmp_path / "out", pair_by_order=True, drop_trailing_lidar=True
        )
    (run,) = read_dataset(path).runs
    assert run.run_id == "run_lidar"
    np.testing.assert_array_equal(run.label, [0, 2, 3])
    np.testing.assert_allclose(run.t, 100.0 + 8 * np.arange(3) / 40, atol=1e-6)


# An import that hangs once it has written a run, to be killed there (SIGKILL: no cleanup runs).
HANGING_IMPORT = """
import sys, time
from svae_lab.data.importers import dataset_writer as writer
from svae_lab.data.importers.__main__ import main
add = writer.DatasetWriter.add
def add_then_hang(self, run, locate=None):
    add(self, run, locate)
    time.sleep(600)
writer.DatasetWriter.add = add_then_hang
main(["authors", sys.argv[1], sys.argv[2]])
"""


def test_the_partial_sibling_of_a_killed_import_is_removed_by_the_next_import(tmp_path):
    source, destination = tmp_path / "authors", tmp_path / "dataset"
    for name in ("run_a", "run_b"):
        write_authors_run(source, name, [0, 0, 1, 1, 0, 0])
    hanging = subprocess.Popen([sys.executable, "-c", HANGING_IMPORT, source, destination])
    try:
        deadline = time.monotonic() + 300
        while not list(tmp_path.glob(".dataset.partial-*/dataset/runs/*.parquet")):
            assert hanging.poll() is None, "the import ended before it could be killed"
            assert time.monotonic() < deadline, "the import wrote no run in 300 s"
            time.sleep(0.05)
    finally:
        hanging.send_signal(signal.SIGKILL)
        hanging.wait()
    (killed,) = tmp_path.glob(".dataset.partial-*")
    assert json.loads((killed / OWNER_FILE).read_text())["svae_lab.pid"] == str(hanging.pid)
    assert not destination.exists()
    # Siblings of a writer that still runs (this process), or whose owner is unknown, stay.
    running = tmp_path / ".dataset.partial-running"
    (running / "dataset" / "runs").mkdir(parents=True)
    (running / OWNER_FILE).write_text(json.dumps(process_tags()))
    unknown = tmp_path / ".dataset.partial-unknown"
    unknown.mkdir()

    import_authors_csv(source, destination)
    assert not killed.exists()
    assert running.is_dir() and unknown.is_dir()
    assert list(read_dataset(destination).info.runs) == ["run_a", "run_b"]
    assert sorted(p.name for p in destination.iterdir()) == ["dataset.json", "runs"]
