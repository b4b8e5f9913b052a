"""The rosbag importer: bags → a run-log dataset, through the importers' atomic writer."""

import numpy as np
import pytest

from svae_lab.core.paths import CONF_DIR
from svae_lab.core.robot import load_robot
from svae_lab.data.bag_writer import write_bag
from svae_lab.data.importers.__main__ import main
from svae_lab.data.importers.rosbag import import_bags
from svae_lab.data.runlog import RunLogError, read_dataset

ROBOT = load_robot("terrasentia")
ROBOT_FILE = CONF_DIR / "robot" / "terrasentia.yaml"
FIELDS = ("t", "ranges", "v_left", "v_right", "label", "reset")


@pytest.fixture(scope="module")
def bags(tiny_dataset, tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    runs = read_dataset(tiny_dataset, ROBOT).runs[:3]
    return runs, [write_bag(run, ROBOT, root / f"{run.run_id}.bag") for run in runs]


def test_cli_imports_bags_losslessly(bags, tmp_path, capsys):
    runs, paths = bags
    dest = tmp_path / "dataset"
    assert main(["rosbag", *map(str, paths), str(dest), "--robot", "terrasentia"]) == 0
    dataset = read_dataset(dest, ROBOT)
    assert [run.run_id for run in dataset.runs] == [run.run_id for run in runs]
    for expected, actual in zip(runs, dataset.runs):
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(expected, name), getattr(actual, name), name)
    source = dataset.info.source
    assert source["importer"] == "rosbag"
    assert source["bags"][runs[0].run_id]["file"] == paths[0].name
    assert source["bags"][runs[0].run_id]["start_stamp_ns"] == 1_577_836_800 * 10**9


def test_a_bad_bag_leaves_nothing_behind(bags, tmp_path, capsys):
    _, paths = bags
    broken = tmp_path / "broken.bag"
    broken.write_bytes(paths[0].read_bytes()[:5000])  # cut short in the middle of its scans
    dest = tmp_path / "dataset"
    assert main(["rosbag", str(paths[1]), str(broken), str(dest)]) == 1
    assert "broken.bag" in capsys.readouterr().err
    assert not dest.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["broken.bag"]  # no partial sibling either


def test_labels_csv(bags, tmp_path):
    runs, paths = bags
    run_id = runs[0].run_id
    labels = tmp_path / "spans.csv"
    labels.write_text(
        f"run,start_s,end_s,class\n{run_id},0.0,1.0,normal\n{run_id},1.2,2.0,row_collision\n"
    )
    run = read_dataset(import_bags(paths[:1], tmp_path / "d", ROBOT, labels), ROBOT).runs[0]
    expected = np.full(run.n_steps, -1)
    expected[run.t <= 1.0] = 0
    expected[(run.t >= 1.2) & (run.t <= 2.0)] = 1
    np.testing.assert_array_equal(run.label, expected)

    labels.write_text(f"run,start_s,end_s,class\n{run_id},0.0,1.0,normal\n{run_id},0.8,2.0,crash\n")
    with pytest.raises(RunLogError, match=r"spans.csv: line 3, column class: 'crash'"):
        import_bags(paths[:1], tmp_path / "e", ROBOT, labels)
    labels.write_text(
        f"run,start_s,end_s,class\n{run_id},0.0,1.0,normal\n{run_id},0.8,2.0,row_collision\n"
    )
    with pytest.raises(RunLogError, match=r"spans.csv: line 3 overlaps line 2"):
        import_bags(paths[:1], tmp_path / "e", ROBOT, labels)
    labels.write_text("run,start_s,end_s,class\nrun_9999,0,1,normal\n")
    with pytest.raises(RunLogError, match=r"line 2, column run: 'run_9999' is none of the bags"):
        import_bags(paths[:1], tmp_path / "e", ROBOT, labels)
    assert not (tmp_path / "e").exists()


def test_geometry_errors_cite_the_robot_config_file_given(bags, tmp_path, capsys):
    _, paths = bags
    config = tmp_path / "my_robot.yaml"
    text = (ROBOT_FILE.read_text()).replace("n_beams: 1080", "n_beams: 1000")
    config.write_text(text)
    assert main(["rosbag", str(paths[0]), str(tmp_path / "d"), "--robot", str(config)]) == 1
    error = capsys.readouterr().err
    assert f"robot 'terrasentia' ({config})" in error
    assert "conf/robot/terrasentia.yaml" not in error


@pytest.mark.parametrize("kind", ["empty file", "folder"])
def test_the_reindex_hint_only_for_a_bag_file_with_contents(kind, tmp_path, capsys):
    bag = tmp_path / "run.bag"
    if kind == "empty file":
        bag.write_bytes(b"")
    else:
        bag.mkdir()
    assert main(["rosbag", str(bag), str(tmp_path / "d")]) == 1
    error = capsys.readouterr().err
    assert f"{bag}: not a readable ROS bag" in error
    assert "`rosbag reindex`" not in error


def test_a_bag_cut_short_gets_the_reindex_hint(bags, tmp_path, capsys):
    _, paths = bags
    broken = tmp_path / "broken.bag"
    broken.write_bytes(paths[0].read_bytes()[:5000])
    assert main(["rosbag", str(broken), str(tmp_path / "d")]) == 1
    assert "rosbag reindex" in capsys.readouterr().err


def test_a_failed_import_leaves_no_parent_folders_it_made(bags, tmp_path, capsys):
    _, paths = bags
    broken = tmp_path / "broken.bag"
    broken.write_bytes(paths[0].read_bytes()[:5000])
    (tmp_path / "kept").mkdir()
    dest = tmp_path / "kept" / "new" / "deeper" / "dataset"
    assert main(["rosbag", str(paths[1]), str(broken), str(dest)]) == 1
    assert list((tmp_path / "kept").iterdir()) == []
