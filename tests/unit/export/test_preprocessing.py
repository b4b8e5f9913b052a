"""The exported preprocessing equals the platform's own on simulated runs, for both robots."""

import numpy as np
import pytest
import torch

from svae_lab.core.feature_layout import FeatureStats
from svae_lab.core.robot import load_robot
from svae_lab.data.datamodule import FieldDataModule
from svae_lab.data.features import run_features
from svae_lab.data.runlog import read_dataset
from svae_lab.export.preprocessing import Preprocessing, sector_matrix


def module_features(pre: Preprocessing, run) -> tuple[np.ndarray, np.ndarray]:
    speeds = np.stack([run.v_left, run.v_right], axis=1).astype(np.float32)
    with torch.no_grad():
        x_h, x_l = pre(torch.from_numpy(run.ranges), torch.from_numpy(speeds))
    return x_h.numpy(), x_l.numpy()


@pytest.mark.parametrize(
    ("robot_name", "dataset", "sector_features"),
    [
        ("terrasentia", "tiny_dataset", "mean"),
        ("terrasentia", "tiny_dataset", "authors_flags"),
        ("orchard_scout", "tiny_dataset_orchard", "mean"),
    ],
)
def test_equals_the_data_module(robot_name, dataset, sector_features, request):
    robot = load_robot(robot_name)
    path = request.getfixturevalue(dataset)
    dm = FieldDataModule(robot, path=path, sector_features=sector_features)
    dm.setup()
    pre = Preprocessing.for_robot(robot, dm.stats, sector_features)
    runs = {run.run_id: run for run in read_dataset(path, robot).runs}
    for run_id in dm.test_split.run_ids:
        expected = dm.test_run(run_id)  # labelled steps, as the platform tests them
        run = runs[run_id]
        x_h, x_l = module_features(pre, run)
        labelled = run.label >= 0
        np.testing.assert_array_equal(x_h[labelled], expected["x_h"])
        np.testing.assert_allclose(x_l[labelled], expected["x_l"], rtol=4e-6, atol=2e-6)
    seen = set()
    for run in runs.values():  # every run, unlabelled steps and no-return beams included
        assert np.isinf(run.ranges).any()
        x_h, x_l = module_features(pre, run)
        want_h, want_l = run_features(run, robot, sector_features)
        np.testing.assert_array_equal(x_h, want_h)
        np.testing.assert_allclose(x_l, dm.stats.apply(want_l), rtol=4e-6, atol=2e-6)
        seen |= set(np.unique(want_l[:, : len(robot.sectors_deg)]).tolist())
    if sector_features == "authors_flags":
        assert seen == {0.0, 1.0}  # sectors both clear and blocked within 25 cm


def test_rep_117_values():
    robot = load_robot("terrasentia")
    stats = FeatureStats(mean=[0.0] * 6, std=[1.0] * 6)
    pre = Preprocessing.for_robot(robot, stats)
    ranges = torch.full((1, robot.n_beams), 0.9)
    ranges[0, :3] = torch.tensor([float("inf"), float("-inf"), float("nan")])
    x_h, _ = pre(ranges, torch.zeros(1, 2))
    assert x_h[0, 0] == 1.0  # no return: nothing within the clip distance
    assert x_h[0, 1] == 0.0  # too close to measure
    assert torch.isnan(x_h[0, 2])  # invalid stays invalid: the bundle refuses it before
    assert x_h[0, 3] == pytest.approx(0.5)


def test_sector_matrix_averages_each_sector():
    matrix = sector_matrix(6, [(0, 2), (2, 5)])
    x = torch.arange(6.0)[None]
    assert (x @ matrix).tolist() == [[0.5, 3.0]]
    with pytest.raises(ValueError, match="sector 1"):
        sector_matrix(6, [(0, 2), (4, 7)])


def test_bad_statistics():
    robot = load_robot("terrasentia")
    with pytest.raises(ValueError, match="expected 6 values"):
        Preprocessing.for_robot(robot, FeatureStats(mean=[0.0] * 5, std=[1.0] * 5))
    with pytest.raises(ValueError, match="std must be > 0"):
        Preprocessing.for_robot(robot, FeatureStats(mean=[0.0] * 6, std=[1.0] * 5 + [0.0]))
