import numpy as np
import pytest

from svae_lab.data.importers import import_authors_csv
from svae_lab.data.runlog import RunLogError, read_dataset
from svae_lab.robot import load_robot

N_RANGES = 1081  # the authors' files carry r_0 … r_1080


def write_authors_run(root, name, authors_labels, t0=100.0, gap_at=None):
    """One run in the authors' layout: LiDAR at 40 Hz in mm, system lines at 5 Hz."""
    (root / "lidar").mkdir(parents=True, exist_ok=True)
    (root / "system").mkdir(parents=True, exist_ok=True)
    n_system = len(authors_labels)
    lidar_lines = []
    for j in range(8 * n_system):
        t = t0 + j / 40 + (30.0 if gap_at is not None and j >= 8 * gap_at else 0.0)
        ranges = [1000 + j + k for k in range(N_RANGES)]
        ranges[5] = 0  # no return
        lidar_lines.append(",".join([f"{t:.3f}"] + [str(r) for r in ranges]))
    (root / "lidar" / f"{name}.csv").write_text("\n".join(lidar_lines) + "\n")
    system_lines = []
    for i, label in enumerate(authors_labels):
        columns = ["0"] * 45
        columns[40], columns[41] = f"{0.1 * i:.2f}", f"{-0.1 * i:.2f}"
        system_lines.append(",".join(columns + [str(label)]))
    (root / "system" / f"{name}.csv").write_text("\n".join(system_lines) + "\n")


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
